"""check_domain over every registered domain, and proof that it catches broken ones."""

from __future__ import annotations

import pytest

import learnheur
from learnheur.domain import Problem
from learnheur.testing import DomainCheckError, check_domain
from learnheur_gridworld import GridWorld


@pytest.mark.parametrize("domain_id", learnheur.list_domains())
def test_every_registered_domain_conforms(domain_id):
    report = check_domain(learnheur.make(domain_id))
    assert report["problems"] == 5 and report["transitions"] > 0


@pytest.mark.parametrize(
    "overrides",
    [dict(connectivity=8), dict(connectivity=8, diagonal_cost=1.0, corner_cutting=True), dict(size=(7, 40))],
)
def test_grid_variants_conform(overrides):
    check_domain(learnheur.make("GridWorld-v0", **overrides))


class Inadmissible(GridWorld):
    def lower_bound(self, problem, state, target):
        return 3.0 * super().lower_bound(problem, state, target)


class FastBoundDisagrees(GridWorld):
    def lower_bound_to(self, problem, target):
        return lambda s: 0.0


class OneWay(GridWorld):
    def predecessors(self, problem, state):
        return [(s, c) for s, c in super().successors(problem, state) if s[0] >= state[0]]


class ZeroCost(GridWorld):
    def successors(self, problem, state):
        return [(s, 0.0) for s, _ in super().successors(problem, state)]

    predecessors = successors


class Unseeded(GridWorld):
    def sample_problem(self, rng):
        import numpy as np

        return super().sample_problem(np.random.default_rng())


class Unreachable(GridWorld):
    def sample_problem(self, rng):
        import numpy as np

        occ = np.zeros((4, 4), bool)
        occ[:, 1] = True
        return Problem((0, 0), (0, 3), {"occupancy": occ})


class FieldBoundDisagrees(GridWorld):
    def lower_bound_fields(self, context, goal):
        return 0.5 * super().lower_bound_fields(context, goal)


class BaseOverestimates(GridWorld):
    def base_fields(self, context, goal):
        return 3.0 * super().base_fields(context, goal) + 1.0


class BaseBelowBound(GridWorld):
    def base_fields(self, context, goal):
        return 0.5 * super().base_fields(context, goal)


class FieldPositionsDisagree(GridWorld):
    def field_positions(self, states, shape):
        return super().field_positions(states, shape)[::-1].copy()


class FieldInputsDisagree(GridWorld):
    def field_inputs(self, context, goal):
        x, base = super().field_inputs(context, goal)
        return 2 * x + 1, base


@pytest.mark.parametrize(
    "cls, message",
    [
        (FieldBoundDisagrees, "lower_bound_fields gives"),
        (FieldInputsDisagree, "field_inputs differs from"),
        (FieldPositionsDisagree, "field_positions gives"),
        (BaseOverestimates, "base_fields exceeds the exact cost-to-go"),
        (BaseBelowBound, "base_fields is below lower_bound_fields"),
        (Inadmissible, "exceeds the exact cost-to-go"),
        (OneWay, "has no match in"),
        (FastBoundDisagrees, "lower_bound_to/from give"),
        (ZeroCost, "costs must be finite and > 0"),
        (Unseeded, "not deterministic"),
        (Unreachable, "is not reachable"),
    ],
)
def test_check_domain_catches_broken_domains(cls, message):
    with pytest.raises(DomainCheckError, match=message):
        check_domain(cls(size=10), problems=3)

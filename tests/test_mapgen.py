"""Procedural map families: deterministic, the requested shape, and the structure each promises."""

from __future__ import annotations

import numpy as np
import pytest

import learnheur
from learnheur import mapgen
from learnheur.testing import check_domain


@pytest.mark.parametrize("family", mapgen.NAMES)
@pytest.mark.parametrize("shape", [(30, 30), (17, 41), (64, 64)])
def test_families_are_deterministic_bool_maps_of_the_shape(family, shape):
    a = mapgen.generate(family, np.random.default_rng([3, 1]), shape)
    b = mapgen.generate(family, np.random.default_rng([3, 1]), shape)
    assert a.shape == shape and a.dtype == bool and np.array_equal(a, b)
    assert 0.0 < a.mean() < 0.8  # neither empty nor solid


def test_random_is_the_paper_sampler():
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    assert np.array_equal(mapgen.generate("random", rng_a, (30, 30), 0.33), rng_b.random((30, 30)) < 0.33)


@pytest.mark.parametrize("seed", range(5))
def test_corridors_are_one_connected_maze(seed):
    from oracles import bfs_distances

    occ = mapgen.corridors(np.random.default_rng(seed), (40, 40))
    free = np.argwhere(~occ)
    reached = bfs_distances(occ, tuple(free[0]))
    assert len(reached) == len(free)  # a perfect maze (plus loops) leaves no cell cut off


def test_unknown_family_names_the_choices():
    with pytest.raises(ValueError, match="unknown map family 'volcano'.*rooms.*multiscale"):
        mapgen.generate("volcano", np.random.default_rng(0), (8, 8))
    with pytest.raises(ValueError, match="unknown map family"):
        learnheur.make("DoubleIntegrator-v0", family="volcano")
    with pytest.raises(ValueError, match="unknown map family"):
        learnheur.make("GridWorld-v0", family="volcano")
    with pytest.raises(ValueError, match="scale"):
        mapgen.generate("rooms", np.random.default_rng(0), (8, 8), scale=0)


@pytest.mark.parametrize("scale", [2, 4])
def test_scale_repeats_each_cell_of_a_smaller_map(scale):
    big = mapgen.generate("caves", np.random.default_rng(7), (33, 30), scale=scale)
    small = mapgen.generate("caves", np.random.default_rng(7), (-(-33 // scale), -(-30 // scale)))
    assert big.shape == (33, 30)
    assert np.array_equal(big, np.kron(small, np.ones((scale, scale), bool))[:33, :30])


def test_multiscale_draws_wider_features():
    """Averaged over maps, multiscale corridors are wider: fewer free/blocked boundaries per cell."""

    def edges(occ):
        return (occ[1:] != occ[:-1]).mean() + (occ[:, 1:] != occ[:, :-1]).mean()

    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    plain = np.mean([edges(mapgen.generate("mixed", rng_a, (64, 64))) for _ in range(30)])
    multi = np.mean([edges(mapgen.generate("multiscale", rng_b, (64, 64))) for _ in range(30)])
    assert multi < 0.8 * plain


@pytest.mark.parametrize("family", ["caves", "city", "open", "multiscale"])
def test_gridworld_families_meet_the_domain_contracts(family):
    grid = learnheur.make("GridWorld-v0", size=32, family=family)
    assert grid.params()["family"] == family
    check_domain(grid, problems=3)


def test_gridworld_random_family_keeps_the_paper_sampler():
    a = learnheur.make("GridWorld-v0").sample_problem(np.random.default_rng(3))
    b = learnheur.make("GridWorld-v0", family="random").sample_problem(np.random.default_rng(3))
    assert "family" not in learnheur.make("GridWorld-v0").params()
    assert np.array_equal(a.context["occupancy"], b.context["occupancy"]) and a.start == b.start


@pytest.mark.parametrize("family", ["rooms", "corridors", "bugtraps", "mixed"])
def test_double_integrator_families_meet_the_domain_contracts(family):
    di = learnheur.make("DoubleIntegrator-v0", size=24, family=family)
    assert di.params()["family"] == family
    check_domain(di, problems=2, max_states=4000)


def test_default_family_keeps_params_unchanged():
    assert "family" not in learnheur.make("DoubleIntegrator-v0").params()

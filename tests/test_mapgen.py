"""Procedural map families: deterministic, the requested shape, and the structure each promises."""

from __future__ import annotations

import numpy as np
import pytest

import learnheur
from learnheur import mapgen
from learnheur.testing import check_domain


@pytest.mark.parametrize("family", [*mapgen.FAMILIES, "mixed"])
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
    with pytest.raises(ValueError, match="unknown map family 'caves'.*rooms"):
        mapgen.generate("caves", np.random.default_rng(0), (8, 8))
    with pytest.raises(ValueError, match="unknown map family"):
        learnheur.make("DoubleIntegrator-v0", family="caves")


@pytest.mark.parametrize("family", ["rooms", "corridors", "bugtraps", "mixed"])
def test_double_integrator_families_meet_the_domain_contracts(family):
    di = learnheur.make("DoubleIntegrator-v0", size=24, family=family)
    assert di.params()["family"] == family
    check_domain(di, problems=2, max_states=4000)


def test_default_family_keeps_params_unchanged():
    assert "family" not in learnheur.make("DoubleIntegrator-v0").params()

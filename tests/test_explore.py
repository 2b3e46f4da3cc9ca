"""Explorers against exact backward distances."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import bfs_distances, grid_graph

import learnheur
from learnheur.explore import BackwardDijkstra, BackwardPHS, OptimalPath, make_explorer


def exact_to_goal(problem, connectivity=4):
    if connectivity == 4:
        return bfs_distances(problem.context["occupancy"], problem.goal)
    return nx.single_source_dijkstra_path_length(grid_graph(problem.context["occupancy"], 8), problem.goal)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), k_expl=st.floats(1.0, 10.0), connectivity=st.sampled_from([4, 8]))
def test_phs_closed_labels_equal_exact_backward_distances(seed, k_expl, connectivity):
    domain = learnheur.make("GridWorld-v0", size=20, connectivity=connectivity)
    p = domain.sample_problem(np.random.default_rng(seed))
    exact = exact_to_goal(p, connectivity)
    x = BackwardPHS(k_expl=k_expl).explore(domain, p)
    assert x.reached_start
    for sample in x:
        truth = exact[sample.state]
        if sample.exact:
            assert sample.cost_to_go == pytest.approx(truth, abs=1e-9)
        else:
            assert sample.cost_to_go >= truth - 1e-9  # OPEN labels are upper bounds
    assert len({s.state for s in x}) == len(x)  # each node once


def test_phs_stopping_rule_is_k_expl_times_closed_at_start():
    domain = learnheur.make("GridWorld-v0")
    reach = BackwardPHS(1.0)
    for i in range(50):
        p = domain.sample_problem(np.random.default_rng([5, i]))
        n0 = reach.explore(domain, p).search.closed_at_target
        for k in (1.0, 2.0, 4.25):
            x = BackwardPHS(k).explore(domain, p)
            n_closed = int(x.exact.sum())
            component = len(exact_to_goal(p))
            assert x.search.closed_at_target == n0
            assert n_closed == min(math.ceil(k * n0), component)


def test_phs_without_open_keeps_only_exact_samples(grid):
    p = grid.sample_problem(np.random.default_rng(3))
    with_open = BackwardPHS(2.0).explore(grid, p)
    without = BackwardPHS(2.0, include_open=False).explore(grid, p)
    assert without.exact.all() and len(without) == int(with_open.exact.sum()) < len(with_open)


def test_optimal_path_labels_the_path_exactly(grid):
    for i in range(30):
        p = grid.sample_problem(np.random.default_rng([9, i]))
        exact = exact_to_goal(p)
        x = OptimalPath().explore(grid, p)
        assert x.states[0] == p.start and x.states[-1] == p.goal
        assert len(x) == exact[p.start] + 1
        assert [s.cost_to_go for s in x] == [exact[s.state] for s in x]
        assert x.exact.all()


def test_backward_dijkstra_labels_everything_that_reaches_the_goal(grid):
    for i in range(10):
        p = grid.sample_problem(np.random.default_rng([4, i]))
        exact = exact_to_goal(p)
        x = BackwardDijkstra().explore(grid, p)
        assert {s.state: s.cost_to_go for s in x} == {k: float(v) for k, v in exact.items()}


def test_phs_from_an_unreachable_start_labels_the_goal_component(grid):
    occ = np.zeros((4, 6), bool)
    occ[:, 3] = True
    p = grid.problem(occ, (0, 0), (0, 5))
    x = BackwardPHS(4.0).explore(grid, p)
    assert not x.reached_start and len(x) == 8 and x.exact.all()


def test_make_explorer_and_params():
    assert make_explorer("phs", k_expl=2) == BackwardPHS(2.0)
    assert BackwardPHS(3).params() == {"k_expl": 3.0, "include_open": True}
    with pytest.raises(ValueError, match="unknown explorer"):
        make_explorer("bfs")
    with pytest.raises(ValueError, match="k_expl"):
        BackwardPHS(0.5)
    with pytest.raises(ValueError, match="explorer .dijkstra.*takes no arguments"):
        make_explorer("dijkstra", k_expl=2)


def test_paper_setting_phs_is_about_ten_times_the_optimal_path_dataset():
    """531 scenarios, 30x30, 33 %: the paper reports 122,449 PHS vs 12,007 optimal-path samples."""
    domain = learnheur.make("GridWorld-v0")
    phs = van = 0
    for i in range(531):
        p = domain.sample_problem(np.random.default_rng([1, i]))
        phs += len(BackwardPHS(4.25).explore(domain, p))
        van += len(OptimalPath().explore(domain, p))
    assert 8.0 < phs / van < 12.5

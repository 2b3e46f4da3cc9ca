"""The double integrator's obstacle-aware bound and weighted A*: admissible, consistent, exact where claimed."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import learnheur
from learnheur.heuristics import AdmissibleHeuristic, WeightedHeuristic, ZeroHeuristic
from learnheur.search.astar import best_first
from learnheur_kinodynamic import DoubleIntegrator
from learnheur_kinodynamic.bounds import (
    ObstacleAwareBound,
    _value_iteration,
    king_distance,
    stopping_time_table,
)


def _king_reference(occ: np.ndarray, goal: tuple[int, int]) -> dict:
    """Plain BFS over the 8 neighbours (corner cutting allowed), independent of the module's code."""
    h, w = occ.shape
    dist = {goal: 0}
    q = deque([goal])
    while q:
        r, c = q.popleft()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                n = (r + dr, c + dc)
                if 0 <= n[0] < h and 0 <= n[1] < w and not occ[n] and n not in dist:
                    dist[n] = dist[(r, c)] + 1
                    q.append(n)
    return dist


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 12), st.integers(2, 12), st.floats(0.0, 0.5))
def test_king_distance_matches_a_reference_bfs(seed, h, w, density):
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < density
    occ[0, 0] = False
    ref = _king_reference(occ, (0, 0))
    got = king_distance(occ, (0, 0))
    want = np.full((h, w), -1)
    for cell, d in ref.items():
        want[cell] = d
    assert np.array_equal(got, want)


def test_king_distance_refuses_a_blocked_goal():
    occ = np.zeros((3, 3), bool)
    occ[1, 1] = True
    with pytest.raises(ValueError, match="blocked"):
        king_distance(occ, (1, 1))


@pytest.mark.parametrize("max_speed,max_accel", [(1, 1), (2, 1), (3, 1), (4, 1), (4, 2), (5, 3)])
def test_stopping_table_extension_equals_value_iteration(max_speed, max_accel):
    for end in range(max_speed + 1):
        assert np.array_equal(
            stopping_time_table(max_speed, max_accel, 2000, end),
            _value_iteration(max_speed, max_accel, 2000, end),
        )


def test_stopping_table_refuses_an_end_speed_out_of_range():
    with pytest.raises(ValueError, match="end_speed"):
        stopping_time_table(2, 1, 10, 3)


@pytest.mark.parametrize("end", [0, 1, 2, 3])
def test_stopping_table_is_the_exact_1d_minimum_time(end):
    # Independent reference: BFS over the 1-D states (remaining distance, speed) with exact moves.
    vm, am, reach = 3, 1, 40
    t = stopping_time_table(vm, am, reach, end)
    best = {(0, end): 0}
    q = deque([(0, end)])
    while q:  # backwards from (0, 0): predecessors (d, s) of (d2, s2) have d2 = max(0, d - s2)
        d2, s2 = q.popleft()
        for s in range(max(0, s2 - am), min(vm, s2 + am) + 1):
            for d in [d2 + s2] if d2 > 0 else range(0, s2 + 1):
                if d <= reach and (d, s) not in best:
                    best[(d, s)] = best[(d2, s2)] + 1
                    q.append((d, s))
    for (d, s), v in best.items():
        assert t[d, s] == v


def _exact(di, p):
    back = best_first(di, p, ZeroHeuristic(), direction="backward", prolong=math.inf)
    return {k: back.g[k] for k in back.closed}, back


def _moving(di, p, rng):
    """``p`` with its goal given a random velocity (a goal the trajectory must arrive at moving)."""
    vm = di.max_speed
    v = rng.integers(-vm, vm + 1, size=2)
    return p.with_endpoints(p.start, (p.goal[0], p.goal[1], int(v[0]), int(v[1])))


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(5, 10),
    st.floats(0.0, 0.4),
    st.sampled_from([(1, 1), (2, 1), (3, 1), (2, 2)]),
    st.booleans(),
)
def test_obstacle_aware_bound_is_admissible_and_consistent(seed, size, density, limits, moving):
    di = DoubleIntegrator(size=size, density=density, max_speed=limits[0], max_accel=limits[1])
    rng = np.random.default_rng(seed)
    p = di.sample_problem(rng)
    if moving:  # the bound counts the steps to arrive at the goal's own speed, not to stop
        p = _moving(di, p, rng)
    bound = ObstacleAwareBound().bind(di, p)
    exact, back = _exact(di, p)
    states = [back.states[k] for k in exact]
    values = bound(states)
    adm = AdmissibleHeuristic().bind(di, p)(states)
    for s, v, a in zip(states, values, adm):
        assert a <= v <= exact[di.key(s)] + 1e-9, (s, v, exact[di.key(s)])
        for t, c in di.successors(p, s):
            assert v <= c + bound([t])[0] + 1e-9
    # and the compiled table agrees with the Python values on every node
    graph = di.array_graph(p)
    table = ObstacleAwareBound().array_form(di, p, graph).values(graph.coords)
    nodes = [graph.node_of(s) for s in states]
    np.testing.assert_array_equal(table[nodes], values)


def test_obstacle_aware_bound_is_strictly_stronger_behind_a_wall():
    di = DoubleIntegrator(size=7, max_speed=2)
    occ = np.zeros((7, 7), bool)
    occ[:6, 3] = True
    p = di.problem(occ, (0, 0), (0, 6))
    exact, _ = _exact(di, p)
    h_adm = di.lower_bound(p, p.start, p.goal)
    h_obs = ObstacleAwareBound().bind(di, p)([p.start])[0]
    assert h_adm < h_obs <= exact[di.key(p.start)]
    # A* with it stays optimal and expands no more than with h_adm
    a = learnheur.astar(di, p)
    b = learnheur.astar(di, p, ObstacleAwareBound())
    assert b.cost == a.cost and b.expanded <= a.expanded


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1.0, 3.0))
def test_weighted_heuristic_keeps_the_eps_bound_and_matches_the_weight(seed, eps):
    di = DoubleIntegrator(size=9, density=0.25)
    p = di.sample_problem(np.random.default_rng(seed))
    opt = learnheur.astar(di, p).cost
    for engine in ("python", "compiled"):
        r = learnheur.astar(di, p, WeightedHeuristic(eps), engine=engine)
        assert r.cost <= eps * opt + 1e-9
    same = learnheur.astar(di, p, WeightedHeuristic(eps), engine="python")
    other = learnheur.astar(di, p, None, weight=eps, engine="python")
    assert (same.cost, same.expanded) == (other.cost, other.expanded)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1.0, 1.1, 2.0]), st.sampled_from(["rooms", "bugtraps"]))
def test_the_obstacle_aware_bound_and_its_weighted_form_agree_in_both_engines(seed, eps, family):
    # the compiled engine reads both in the field's layout (INDEXED): the same searches as Python's
    di = DoubleIntegrator(size=20, family=family, density=0.25)
    p = di.sample_problem(np.random.default_rng(seed))
    opt = learnheur.astar(di, p).cost
    for h in (ObstacleAwareBound(), WeightedHeuristic(eps, ObstacleAwareBound())):
        a = learnheur.astar(di, p, h, engine="compiled")
        b = learnheur.astar(di, p, h, engine="python")
        assert a.engine == "compiled"
        assert (a.cost, a.expanded, a.path) == (b.cost, b.expanded, b.path)
        assert a.cost <= eps * opt + 1e-9


def test_weighted_heuristic_refuses_eps_below_one():
    with pytest.raises(ValueError, match="eps"):
        WeightedHeuristic(0.5)


def test_base_fields_are_the_obstacle_aware_bound_and_check_domain_checks_them():
    di = DoubleIntegrator(size=8, density=0.3)
    p = di.sample_problem(np.random.default_rng(3))
    ctx = {"occupancy": p.context["occupancy"][None]}
    goal = di.states_to_array([p.goal])
    base = di.base_fields(ctx, goal)[0]
    exact, back = _exact(di, p)
    states = [back.states[k] for k in exact]
    slot, r, c = di.field_index(di.states_to_array(states))
    want = ObstacleAwareBound().bind(di, p)(states)
    assert np.allclose(base[slot, r, c], want)
    assert np.all(np.isfinite(base))


def test_a_goal_in_motion_is_not_over_estimated():
    """Found by a per-map trial that drew goals in motion: the at-rest table counted the steps to
    stop (5 here) where the trajectory arrives moving in 3."""
    di = DoubleIntegrator(size=16)
    p = di.problem(np.zeros((16, 16), bool), (2, 2, 0, 2), (2, 8, 0, 2))
    exact, _ = _exact(di, p)
    assert exact[di.key(p.start)] == 3.0 == learnheur.astar(di, p).cost
    assert ObstacleAwareBound().bind(di, p)([p.start])[0] == 3.0
    ctx = {"occupancy": p.context["occupancy"][None]}
    base = di.base_fields(ctx, di.states_to_array([p.goal]))[0]
    slot, r, c = di.field_index(di.states_to_array([p.start]))
    assert base[slot, r, c][0] == 3.0


def test_check_domain_catches_a_base_that_over_estimates_goals_in_motion(monkeypatch):
    """check_domain also takes a state near the sampled endpoints as the goal: the at-rest table's
    error (the bug fixed above) is a contract violation it reports."""
    from learnheur.testing import DomainCheckError, check_domain

    di = DoubleIntegrator(size=12, density=0.1)
    check_domain(di, problems=4, max_states=1500)  # the fixed domain passes
    real = DoubleIntegrator.stopping_table
    monkeypatch.setattr(DoubleIntegrator, "stopping_table", lambda self, reach, end_speed=0: real(self, reach))
    with pytest.raises(DomainCheckError, match="base_fields exceeds the exact cost-to-go"):
        check_domain(DoubleIntegrator(size=12, density=0.1), problems=4, max_states=1500)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    family=st.sampled_from(["random", "rooms", "bugtraps", "corridors"]),
    size=st.sampled_from([12, 33, 64]),
    max_speed=st.sampled_from([1, 2, 3]),
    moving=st.booleans(),
)
def test_the_compiled_base_is_the_numpy_base(seed, family, size, max_speed, moving):
    # field_inputs' one-pass kernel against its numpy path: the same float32 inputs and base, goals in
    # motion and cells the goal cannot be reached from included
    import learnheur_kinodynamic.bounds as bounds

    if bounds._base_numba is None:
        pytest.skip("numba is not installed")
    di = DoubleIntegrator(size=size, family=family, density=0.3, max_speed=max_speed)
    p = di.sample_problem(np.random.default_rng(seed))
    goal = (*p.goal[:2], max_speed, -1) if moving else p.goal
    ctx = {"occupancy": np.asarray(p.context["occupancy"])[None]}
    g = di.states_to_array([goal])
    x, base = di.field_inputs(ctx, g)
    q = p.with_endpoints(p.start, goal)
    slots = di.obstacle_bound_slots(q)
    kernel = bounds._base_numba
    try:
        bounds._base_numba = None
        x_np, base_np = di.field_inputs(ctx, g)
        q.cache.clear()
        slots_np = di.obstacle_bound_slots(q)
    finally:
        bounds._base_numba = kernel
    np.testing.assert_array_equal(slots, slots_np)
    assert base.dtype == base_np.dtype == np.float32
    np.testing.assert_array_equal(base, base_np)
    np.testing.assert_array_equal(x, x_np)

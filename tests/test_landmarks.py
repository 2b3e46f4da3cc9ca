"""The differential (landmark) heuristic: admissible and consistent against exact distances, the
same answers in both engines, a lower bound the clip and the safeguard can build on."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import bfs_distances, grid_graph, shared_file
from test_many import agree

import learnheur
from learnheur.heuristics import (
    AdmissibleHeuristic,
    BoundedHeuristic,
    DifferentialHeuristic,
    Safeguarded,
    WeightedHeuristic,
    ZeroHeuristic,
)
from learnheur.search import compiled
from learnheur.search.astar import best_first
from learnheur_gridworld import GridWorld
from learnheur_kinodynamic import DoubleIntegrator


def _random_grid(seed, size, density, connectivity):
    rng = np.random.default_rng(seed)
    occ = rng.random((size, size)) < density
    free = np.argwhere(~occ)
    if len(free) < 2:
        occ[:] = False
        free = np.argwhere(~occ)
    i, j = rng.choice(len(free), size=2, replace=False)
    grid = GridWorld(size=size, connectivity=connectivity)
    return grid, grid.problem(occ, tuple(map(int, free[i])), tuple(map(int, free[j]))), rng


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(2, 14),
    st.floats(0.0, 0.45),
    st.sampled_from([4, 8]),
    st.integers(1, 6),
)
def test_on_grids_admissible_consistent_and_optimal(seed, size, density, connectivity, k):
    """Against networkx's exact distances on random maps (several components, unreachable goals
    included): never above the exact cost, consistent along every edge, 0 at the goal, at least
    h_adm, and A* with it optimal and the same in both engines."""
    grid, p, _ = _random_grid(seed, size, density, connectivity)
    occ = p.context["occupancy"]
    g = grid_graph(occ, connectivity)
    exact = nx.single_source_dijkstra_path_length(g, p.goal)
    dh = DifferentialHeuristic(k, seed=seed % 7)
    h = dh.bind(grid, p)
    cells = list(g.nodes)
    values = dict(zip(cells, h(cells)))
    lower = dict(zip(cells, AdmissibleHeuristic().bind(grid, p)(cells)))
    assert values[p.goal] == 0
    for s in cells:
        if s in exact:
            assert lower[s] <= values[s] <= exact[s] + 1e-9, (s, values[s], exact[s])
            for t in g.neighbors(s):
                assert values[s] <= g.edges[s, t]["weight"] + values[t] + 1e-9
        else:  # cannot reach the goal: anything is admissible, and no value is NaN
            assert not math.isnan(values[s])
    a = learnheur.astar(grid, p, dh, engine="python")
    b = learnheur.astar(grid, p, dh, engine="compiled")
    assert (a.status, a.path, a.expanded, a.cost) == (b.status, b.path, b.expanded, b.cost)
    if p.start in exact:
        assert a.status == "found" and abs(a.cost - exact[p.start]) < 1e-9
        # consistent and at least h_adm: A* with it closes only states h_adm's A* may close, those
        # with g*(s) + h_adm(s) <= C* (ties in f may still make it close a few more than h_adm's)
        from_start = nx.single_source_dijkstra_path_length(g, p.start)
        for key in a.closed:
            s = a.states[key]
            assert from_start[s] + lower[s] <= a.cost + 1e-9
    else:
        assert a.status == "unreachable"


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(5, 9), st.floats(0.0, 0.35), st.booleans(), st.integers(1, 4))
def test_on_a_directed_domain_both_directions_are_admissible(seed, size, density, moving, k):
    """DoubleIntegrator-v0 is not reversible: the bound needs the distances to and from each
    landmark. Forward it must stay below the exact cost to the goal (by backward Dijkstra), backward
    below the exact cost from the start (by forward Dijkstra), goals in motion included."""
    di = DoubleIntegrator(size=size, density=density, max_speed=2)
    rng = np.random.default_rng(seed)
    p = di.sample_problem(rng)
    if moving:
        v = rng.integers(-2, 3, size=2)
        p = p.with_endpoints(p.start, (p.goal[0], p.goal[1], int(v[0]), int(v[1])))
    dh = DifferentialHeuristic(k, seed=seed % 5)
    to_goal = best_first(di, p, ZeroHeuristic(), direction="backward", prolong=math.inf)
    states = [to_goal.states[key] for key in to_goal.closed]
    values = dh.bind(di, p)(states)
    for s, v in zip(states, values):
        exact = to_goal.g[di.key(s)]
        assert v <= exact + 1e-9, (s, v, exact)
        for t, c in di.successors(p, s):
            if di.key(t) in to_goal.g:
                assert v <= c + dh.bind(di, p)([t])[0] + 1e-9
    from_start = best_first(di, p, ZeroHeuristic(), direction="forward", prolong=math.inf)
    back = dh.bind(di, p, direction="backward")
    sts = [from_start.states[key] for key in from_start.closed]
    for s, v in zip(sts, back(sts)):
        assert v <= from_start.g[di.key(s)] + 1e-9
    a = learnheur.astar(di, p, dh, engine="python")
    b = learnheur.astar(di, p, dh, engine="compiled")
    assert (a.path, a.expanded, a.cost) == (b.path, b.expanded, b.cost)
    assert a.cost == learnheur.astar(di, p).cost
    assert not dh.prepare(di, p).reversible
    # on the obstacle-aware bound: at least that bound, still below the exact cost, both engines alike
    from learnheur_kinodynamic.bounds import ObstacleAwareBound

    oa = ObstacleAwareBound()
    both = DifferentialHeuristic(k, seed=seed % 5, lower=oa)
    assert both.consistent and repr(oa) in repr(both)
    on_oa, plain = both.bind(di, p)(states), oa.bind(di, p)(states)
    for s, v, lo, mine in zip(states, on_oa, plain, values):
        assert max(lo, mine) - 1e-9 <= v <= to_goal.g[di.key(s)] + 1e-9
    a = learnheur.astar(di, p, both, engine="python")
    b = learnheur.astar(di, p, both, engine="compiled")
    assert (a.path, a.expanded, a.cost) == (b.path, b.expanded, b.cost) and a.cost == learnheur.astar(
        di, p
    ).cost


def test_the_compiled_and_the_numpy_bound_agree(monkeypatch):
    """The per-goal pass and the Dijkstra that fills the tables each have a numba and a plain path."""
    di = DoubleIntegrator(size=10, density=0.2)
    p = di.sample_problem(np.random.default_rng(4))
    grid, q, _ = _random_grid(3, 12, 0.3, 8)
    made = {}
    for numba_on in (True, False):
        monkeypatch.setattr(compiled, "_NUMBA", numba_on)
        for name, dom, prob in (("di", di, p), ("grid", grid, q)):
            fresh = prob.with_endpoints(prob.start, prob.goal)
            fresh.cache.clear()
            dh = DifferentialHeuristic(3)
            made[name, numba_on] = (
                dh.table(dom, fresh, fresh.goal),
                dh.table(dom, fresh, fresh.start, "backward"),
                dh.prepare(dom, fresh).landmarks,
            )
    for name in ("di", "grid"):
        for x, y in zip(made[name, True], made[name, False]):
            np.testing.assert_allclose(x, y, rtol=1e-12)
    # and the scaled bound (weighted A* on it), both paths
    t = DifferentialHeuristic(3).prepare(di, p)
    scaled = {}
    for numba_on in (True, False):
        monkeypatch.setattr(compiled, "_NUMBA", numba_on)
        scaled[numba_on] = compiled.landmark_bound(t.to_, t.from_, 5, False, np.zeros(len(t.to_)), 1.7)
    np.testing.assert_allclose(scaled[True], scaled[False], rtol=1e-12)


def test_landmarks_are_placed_farthest_first_in_the_largest_component():
    occ = np.zeros((9, 9), bool)
    occ[:, 2] = True  # a 9x2 strip on the left, a 9x6 area on the right
    grid = GridWorld(size=9)
    p = grid.problem(occ, (0, 3), (8, 8))
    dh = DifferentialHeuristic(2)
    marks = dh.landmark_states(grid, p)
    assert all(c >= 3 for _, c in marks)
    assert set(marks) == {(0, 3), (8, 8)} or set(marks) == {(8, 3), (0, 8)}  # opposite corners
    # fewer free states than landmarks: one landmark per state, no more
    tiny = np.ones((4, 4), bool)
    tiny[0, :3] = False
    small = GridWorld(size=4).problem(tiny, (0, 0), (0, 2))
    assert len(DifferentialHeuristic(10).prepare(GridWorld(size=4), small).landmarks) == 3
    # a reversible map's table is packed for the compiled loops; a directed one's whole-number
    # distances are kept in float32 (exact)
    t = dh.prepare(grid, p)
    assert t.packed is not None and t.to_ is t.from_ and t.to_.base is t.packed
    di = DoubleIntegrator(size=8, density=0.1)
    assert dh.prepare(di, di.sample_problem(np.random.default_rng(0))).to_.dtype == np.float32


def test_tables_are_made_once_per_map_and_shared_by_its_queries():
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(5))
    dh = DifferentialHeuristic(4)
    t = dh.prepare(grid, p)
    q = p.with_endpoints(p.goal, p.start)
    assert dh.prepare(grid, q) is t and t.nbytes == t.packed.nbytes and t.seconds >= 0
    assert learnheur.astar(grid, q, dh).cost == bfs_distances(p.context["occupancy"], p.goal)[p.start]


def test_bad_arguments_name_the_problem():
    for bad in (0, -1, 2.5, True, "8"):
        with pytest.raises(ValueError, match="landmarks"):
            DifferentialHeuristic(bad)
    with pytest.raises(ValueError, match="lower must be an admissible"):
        DifferentialHeuristic(4, lower=WeightedHeuristic(2.0))
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(0))

    class NoArrays(GridWorld):
        def array_graph(self, problem, *, direction="forward"):
            return None

    with pytest.raises(ValueError, match="array_graph"):
        learnheur.astar(NoArrays(size=30), p, DifferentialHeuristic(2))
    occ = p.context["occupancy"]
    blocked = tuple(map(int, np.argwhere(occ)[0]))
    with pytest.raises(ValueError, match="not a state"):
        DifferentialHeuristic(2).table(grid, p, blocked)


def test_on_a_real_map_it_bounds_the_clip_and_the_safeguard():
    """A MovingAI maze: the landmark bound expands fewer states than Manhattan, optimally; a field
    clipped to it and weighted A* on it keep the eps bound; the safeguard offers it as its base."""
    pytest.importorskip("torch")
    grid = learnheur.make("GridWorld-v0")
    rel = "mapf/maze-32-32-2"
    every = grid.problems_from_scen(
        shared_file(f"movingai/{rel}-random-1.scen"), shared_file(f"movingai/{rel}.map")
    )
    problems = every[:: len(every) // 8][:8]
    g = grid_graph(problems[0].context["occupancy"])
    dh = DifferentialHeuristic(8)
    field = learnheur.pretrained.load("gridworld-4")
    clipped = BoundedHeuristic(field, 2.0, lower=dh)
    total = {"dh": 0, "h_adm": 0}
    for q in problems:
        exact = nx.shortest_path_length(g, q.start, q.goal)
        a = learnheur.astar(grid, q, dh)
        total["dh"] += a.expanded
        total["h_adm"] += learnheur.astar(grid, q).expanded
        assert a.cost == exact
        for h in (clipped, WeightedHeuristic(2.0, dh)):
            assert exact <= learnheur.astar(grid, q, h).cost <= 2.0 * exact
    assert total["dh"] < total["h_adm"]
    sg = Safeguarded(field, 2.0, bound=dh, goals=4, starts=2)
    d = sg.decision(grid, problems[0])
    assert "base" in d["tried"] and d["tried"]["base"]["mean_cost"] == 1.0
    assert sg.settings()["bound"] == repr(dh)
    for q in problems:
        exact = nx.shortest_path_length(g, q.start, q.goal)
        assert exact <= learnheur.astar(grid, q, sg).cost <= 2.0 * exact


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(3, 16),
    st.floats(0.0, 0.4),
    st.sampled_from([4, 8]),
    st.sampled_from([1.0, 1.0, 1.5, 2.7]),
)
def test_the_loops_own_bound_equals_the_table(seed, size, density, connectivity, weight):
    """On grids the compiled loops compute the bound where they generate a node (LANDMARK). The
    lattice loops and the CSR loop must give the searches the per-node table gives, weighted or not,
    and a search to another target must not read it as if it were its own."""
    import dataclasses

    grid, p, rng = _random_grid(seed, size, density, connectivity)
    dh = DifferentialHeuristic(3)
    graph = grid.array_graph(p)
    form = dh.array_form(grid, p, graph)
    assert form.kind == compiled.LANDMARK and form.node == graph.node_of(p.goal)
    table = compiled.ArrayHeuristic(compiled.TABLE, table=dh.table(grid, p, p.goal))
    np.testing.assert_array_equal(form.values(graph.coords), table.table)
    csr = dataclasses.replace(graph, lattice=None)
    others = np.flatnonzero(np.isfinite(table.table))
    target = int(rng.choice(others)) if len(others) else graph.node_of(p.goal)
    for g in (graph, csr):
        for tgt in (graph.node_of(p.goal), target):
            runs = [
                compiled.run(
                    g,
                    h,
                    graph.node_of(p.start),
                    tgt,
                    weight=weight,
                    prolong=1.0,
                    max_expansions=None,
                    reopen=True,
                    rel_tol=1e-9,
                )
                for h in (form, table if tgt == form.node else form.as_table(graph.coords))
            ]
            a, b = runs
            assert (a.status, a.expanded, a.cost) == (b.status, b.expanded, b.cost)
            np.testing.assert_array_equal(a.path, b.path)
    with pytest.raises(ValueError, match="LANDMARK"):
        compiled.ArrayHeuristic(compiled.LANDMARK, table=form.table)
    assert form.as_table() is form  # the loops evaluate it: no table unless asked with coords
    # a directed domain: the base per node (h_adm's table, or the obstacle-aware bound's field
    # layout) raised to both landmark terms in the CSR loop, forward and backward
    from learnheur_kinodynamic.bounds import ObstacleAwareBound

    di = DoubleIntegrator(size=8, density=0.1)
    q = di.sample_problem(np.random.default_rng(seed))
    for marks, directions in (
        (dh, ("forward", "backward")),
        (DifferentialHeuristic(3, lower=ObstacleAwareBound()), ("forward",)),
    ):
        for direction in directions:  # (the obstacle-aware bound is forward only)
            dg = di.array_graph(q, direction=direction)
            form = marks.array_form(di, q, dg, direction=direction)
            assert form.kind == compiled.LANDMARK_DIRECTED
            end = q.goal if direction == "forward" else q.start
            np.testing.assert_array_equal(form.values(dg.coords), marks.table(di, q, end, direction))
            root = dg.node_of(q.start if direction == "forward" else q.goal)
            a, b = (
                compiled.run(
                    dg,
                    h,
                    root,
                    dg.node_of(end),
                    weight=weight,
                    prolong=1.0,
                    max_expansions=None,
                    reopen=True,
                    rel_tol=1e-9,
                )
                for h in (form, form.as_table(dg.coords))
            )
            assert (a.status, a.expanded, a.cost) == (b.status, b.expanded, b.cost)
            np.testing.assert_array_equal(a.path, b.path)
    # weighted A* on it keeps the loop's form: w * max(base, terms), the same as w times the table
    w = 1.0 + weight / 2
    wform = WeightedHeuristic(w, dh).array_form(di, q, di.array_graph(q))
    assert wform.kind == compiled.LANDMARK_DIRECTED
    np.testing.assert_array_equal(wform.values(di.array_graph(q).coords), w * dh.table(di, q, q.goal))
    a = learnheur.astar(di, q, WeightedHeuristic(w, dh), engine="python")
    b = learnheur.astar(di, q, WeightedHeuristic(w, dh), engine="compiled")
    assert (a.path, a.expanded, a.cost) == (b.path, b.expanded, b.cost)
    assert a.cost <= w * learnheur.astar(di, q).cost + 1e-9


@settings(max_examples=20, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(3, 14),
    st.floats(0.0, 0.4),
    st.sampled_from([4, 8]),
    st.sampled_from([1.0, 1.5]),
    st.sampled_from(["forward", "backward"]),
    st.integers(1, 3),
)
def test_many_queries_run_in_one_call_with_the_answers_of_astar(
    seed, size, density, conn, weight, direction, threads
):
    """astar_many takes a landmark bound into its compiled batch call (one per map); every query
    gets astar's answer, in both directions, weighted or not, unreachable goals included."""
    grid, p, rng = _random_grid(seed, size, density, conn)
    cells = [tuple(map(int, c)) for c in np.argwhere(~p.context["occupancy"])]
    queries = [p] + [p.with_endpoints(cells[i], cells[j]) for i, j in rng.integers(len(cells), size=(7, 2))]
    dh = DifferentialHeuristic(3)
    many = learnheur.astar_many(grid, queries, dh, weight=weight, direction=direction, threads=threads)
    assert many.engine == "batch"
    agree(many, [learnheur.astar(grid, q, dh, weight=weight, direction=direction) for q in queries])

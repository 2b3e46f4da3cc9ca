"""The compiled engine gives exactly the Python engine's results."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import shared_file

import learnheur
from learnheur.explore import BackwardDijkstra, BackwardPHS, OptimalPath
from learnheur.heuristics import BoundedHeuristic, FunctionHeuristic, ZeroHeuristic
from learnheur.search import best_first, compiled

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")


def same(a, b):
    assert (a.path, a.cost, a.status, a.expanded, a.generated, a.reopened, a.closed_at_target) == (
        b.path,
        b.cost,
        b.status,
        b.expanded,
        b.generated,
        b.reopened,
        b.closed_at_target,
    )
    assert list(a.closed) == list(b.closed)
    assert list(a.g) == list(b.g) and [a.g[k] for k in a.g] == [b.g[k] for k in b.g]
    assert a.open_keys == b.open_keys


VARIANTS = [dict(), dict(connectivity=8), dict(connectivity=8, diagonal_cost=1.0, corner_cutting=True)]


@pytest.fixture
def csr_only(monkeypatch):
    """GridWorld graphs without their lattice form: the engine runs the general CSR loops."""
    from learnheur_gridworld import GridWorld

    monkeypatch.setattr(GridWorld, "_lattice", lambda self, padded, ids: None)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    variant=st.sampled_from(VARIANTS),
    direction=st.sampled_from(["forward", "backward"]),
    weight=st.sampled_from([1.0, 1.7]),
    size=st.integers(3, 25),
    density=st.floats(0.0, 0.5),
    lattice=st.booleans(),
    limit=st.sampled_from([None, None, 0, 5, 40]),
)
def test_compiled_equals_python_on_random_maps(
    seed, variant, direction, weight, size, density, lattice, limit
):
    grid = learnheur.make("GridWorld-v0", size=size, density=density, **variant)
    p = grid.sample_problem(np.random.default_rng(seed))
    if not lattice:
        p.cache[grid.cache_key("gridworld.graph")] = dataclasses.replace(grid.array_graph(p), lattice=None)
    kw = dict(direction=direction, weight=weight, max_expansions=limit)
    a = learnheur.astar(grid, p, engine="python", **kw)
    b = learnheur.astar(grid, p, engine="compiled", **kw)
    assert b.engine == "compiled" and (grid.array_graph(p).lattice is not None) == lattice
    same(a, b)


@pytest.mark.parametrize("rel", ["dao/den312d.map", "mapf/maze-32-32-2.map", "da2/ht_chantry.map"])
@pytest.mark.parametrize("connectivity", [4, 8])
def test_compiled_equals_python_on_movingai_maps(rel, connectivity):
    grid = learnheur.make("GridWorld-v0", connectivity=connectivity)
    scen = shared_file(
        "movingai/" + (rel[:-4] + "-random-1.scen" if rel.startswith("mapf/") else rel + ".scen")
    )
    problems = grid.problems_from_scen(scen, shared_file("movingai/" + rel))
    for p in problems[:: max(1, len(problems) // 12)]:
        same(learnheur.astar(grid, p, engine="python"), learnheur.astar(grid, p, engine="compiled"))


def test_compiled_handles_unreachable_limits_and_reopening(grid):
    occ = np.zeros((5, 5), bool)
    occ[:, 2] = True
    p = grid.problem(occ, (0, 0), (4, 4))
    same(learnheur.astar(grid, p, engine="python"), learnheur.astar(grid, p, engine="compiled"))
    q = grid.problem(np.zeros((20, 20), bool), (0, 0), (19, 19))
    for kw in (dict(max_expansions=7), dict(heuristic=ZeroHeuristic()), dict(reopen=False)):
        same(
            learnheur.astar(grid, q, engine="python", **kw), learnheur.astar(grid, q, engine="compiled", **kw)
        )

    # An inconsistent table heuristic forces re-openings on both paths.
    rng = np.random.default_rng(0)
    table = {(r, c): float(rng.uniform(0, 40)) for r in range(20) for c in range(20)}

    class Table(FunctionHeuristic):
        def array_form(self, domain, problem, graph, *, direction="forward"):
            return compiled.ArrayHeuristic(
                compiled.TABLE, table=np.array([table[graph.state_of(v)] for v in range(400)])
            )

    h = BoundedHeuristic(Table(table.__getitem__), eps=3.0)
    a, b = (
        learnheur.astar(grid, q, heuristic=h, engine="python"),
        learnheur.astar(grid, q, heuristic=h, engine="compiled"),
    )
    assert a.reopened > 0
    same(a, b)


def test_explorers_agree_across_engines(grid, monkeypatch):
    for i in range(10):
        p = grid.sample_problem(np.random.default_rng([8, i]))
        for ex in (
            BackwardPHS(4.25),
            BackwardPHS(2.0, include_open=False),
            OptimalPath(),
            BackwardDijkstra(),
        ):
            fast = ex.explore(grid, p)
            with monkeypatch.context() as m:
                m.setattr(compiled, "_NUMBA", False)
                slow = ex.explore(grid, p.with_endpoints(p.start, p.goal))
            assert fast.search.engine == "compiled" and slow.search.engine == "python"
            assert fast.states == slow.states
            np.testing.assert_array_equal(fast.cost_to_go, slow.cost_to_go)
            np.testing.assert_array_equal(fast.exact, slow.exact)


def test_engine_compiled_refuses_what_it_cannot_run(grid):
    p = grid.problem(np.zeros((4, 4), bool), (0, 0), (3, 3))
    with pytest.raises(ValueError, match="no array form"):
        learnheur.astar(grid, p, heuristic=lambda s: 0.0, engine="compiled")
    with pytest.raises(ValueError, match="engine must be"):
        learnheur.astar(grid, p, engine="fortran")


class _GoalTable(learnheur.heuristics.Heuristic):
    """A table heuristic cached per goal on the problem (as a learned field is): random values >= 0."""

    def _table(self, domain, problem, n):
        key = ("test.goal-table", problem.goal)
        if key not in problem.cache:
            rng = np.random.default_rng(list(problem.goal))
            problem.cache[key] = rng.uniform(0, 60, n)
        return problem.cache[key]

    def bind(self, domain, problem, *, direction="forward"):
        raise NotImplementedError("this test heuristic exists for the compiled engine only")

    def array_form(self, domain, problem, graph, *, direction="forward"):
        return compiled.ArrayHeuristic(
            compiled.TABLE, table=self._table(domain, problem, len(graph.indptr) - 1)
        )


def test_the_clipped_table_is_reused_per_goal_and_eps_and_never_served_stale(grid):
    """BoundedHeuristic keeps its clipped table on the problem; problems sharing a cache (with_endpoints)
    with other goals, other eps and fresh problems all get exactly what an uncached search gives."""
    p = grid.sample_problem(np.random.default_rng(3))
    q = p.with_endpoints(p.goal, p.start)  # the same map and cache, another goal
    inner = _GoalTable()
    for _ in range(2):
        for prob in (p, q):
            for eps in (1.5, 3.0):
                fresh = grid.problem(prob.context["occupancy"], prob.start, prob.goal)
                got = best_first(grid, prob, BoundedHeuristic(inner, eps), engine="compiled")
                same(got, best_first(grid, fresh, BoundedHeuristic(inner, eps), engine="compiled"))
    # one clipped table per (eps, goal), made once and then served from the cache
    goals = p.cache[("learnheur.bounded", "per-goal")]
    assert p.cache is q.cache and len(goals) == 2 and all(len(slot) == 2 for slot in goals.values())
    before = {(g, k): made[2] for g, slot in goals.items() for k, made in slot.items()}
    best_first(grid, p, BoundedHeuristic(inner, 1.5), engine="compiled")
    assert all(goals[g][k][2] is form for (g, k), form in before.items())
    # a new inner table for the goal (another model, say) is not answered from the old clip
    p.cache[("test.goal-table", p.goal)] = np.full_like(p.cache[("test.goal-table", p.goal)], 1e9)
    fresh = grid.problem(p.context["occupancy"], p.start, p.goal)
    fresh.cache[("test.goal-table", p.goal)] = p.cache[("test.goal-table", p.goal)]
    same(
        best_first(grid, p, BoundedHeuristic(inner, 1.5), engine="compiled"),
        best_first(grid, fresh, BoundedHeuristic(inner, 1.5), engine="compiled"),
    )


def test_clipped_tables_are_kept_for_the_latest_goals_only(grid):
    from learnheur._cache import CACHED_GOALS

    p = grid.problem(np.zeros((12, 12), bool), (0, 0), (11, 11))
    goals = [(r, c) for r in range(12) for c in range(12)][1 : CACHED_GOALS + 5]
    for g in goals:
        best_first(grid, p.with_endpoints((0, 0), g), BoundedHeuristic(_GoalTable(), 2.0), engine="compiled")
    kept = p.cache[("learnheur.bounded", "per-goal")]
    assert len(kept) == CACHED_GOALS and list(kept) == [("forward", g) for g in goals[-CACHED_GOALS:]]


def test_compiled_reruns_with_more_room_when_reopening_overflows(grid, monkeypatch, csr_only):
    # Force a tiny first capacity: the loop must report it and be run again, with the same result.
    q = grid.problem(np.zeros((15, 15), bool), (0, 0), (14, 14))
    real = compiled._loop
    caps = []

    def spy(*args):
        at = 18  # the scratch arrays' position (closing list, heap rows), before the workspace's five
        caps.append(len(args[at]))
        small = (np.empty(8, np.int32), np.empty((8, 4)))
        return real(*args[:at], *(small if len(caps) == 1 else args[at : at + 2]), *args[at + 2 :])

    monkeypatch.setattr(compiled, "_loop", spy)
    # Weight 1.5 keeps the bucket queue out (it serves weight 1 only): this exercises the heap loop.
    a = best_first(grid, q, weight=1.5, engine="compiled")
    monkeypatch.setattr(compiled, "_loop", real)
    same(a, best_first(grid, q, weight=1.5, engine="python"))
    assert len(caps) == 2 and caps[1] >= caps[0]


def _random_int_graph(rng, n, zero_costs):
    """A random directed graph with whole-number costs and integer 2-D coordinates."""
    deg = rng.integers(0, 5, n)
    indptr = np.concatenate([[0], np.cumsum(deg)]).astype(np.int64)
    indices = rng.integers(0, n, indptr[-1]).astype(np.int64)
    costs = rng.integers(0 if zero_costs else 1, 4, indptr[-1]).astype(np.float64)
    coords = rng.integers(0, 4, (n, 2)).astype(np.float64)
    return compiled.ArrayGraph(indptr, indices, costs, coords, node_of=None, state_of=None)


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 40),
    zero_costs=st.booleans(),
    manhattan=st.booleans(),
    prolong=st.sampled_from([1.0, 2.0, 4.25, float("inf")]),
    limit=st.sampled_from([np.inf, 3.0]),
)
def test_bucket_queue_equals_heap_loop(seed, n, zero_costs, manhattan, prolong, limit):
    # Random graphs make Manhattan inconsistent (and zero costs make it worse): the bucket loop must
    # then hand over to the heap loop; where it finishes itself, every array must be the heap loop's.
    # Several searches share one workspace and one scratch; the workspace must come out of each
    # search as clean as a fresh one, the scratch's buckets all -1.
    rng = np.random.default_rng(seed)
    graph = _random_int_graph(rng, n, zero_costs)
    ws, sc = compiled.CSRWorkspace(n), compiled.Scratch()
    for _ in range(3):
        root, target = (int(x) for x in rng.integers(0, n, 2))
        tx, ty = (float(x) for x in rng.integers(0, 4, 2))
        h = (
            compiled.ArrayHeuristic(compiled.OCTILE, 0.0, (tx, ty))
            if manhattan
            else compiled.ArrayHeuristic(compiled.ZERO)
        )
        kw = dict(weight=1.0, prolong=prolong, limit=limit, reopen=True, rel_tol=0.0)
        out = compiled.run_csr(graph, h, root, target, workspace=ws, scratch=sc, **kw)
        fast = [np.asarray(a).copy() for a in out]
        ws.reset(fast[4])
        fresh = compiled.CSRWorkspace(n)
        for name in ("g", "parent", "closed", "last_close"):
            np.testing.assert_array_equal(getattr(ws, name), getattr(fresh, name))
        assert np.all(sc.head == -1)  # the buckets: clean after every search, whatever its status
        ref = compiled._loop(
            graph.indptr,
            graph.indices,
            graph.costs,
            graph.coords,
            h.kind,
            0.0,
            tx,
            ty,
            np.zeros(1),
            compiled._NO_INDEX,
            compiled._NO_LM,
            root,
            target,
            1.0,
            prolong,
            limit,
            True,
            0.0,
            np.empty(len(graph.indices) + n + 1, np.int32),
            np.empty((len(graph.indices) + n + 1, 4)),
            *(lambda w: (w.g, w.parent, w.closed, w.last_close, w.reach))(fresh),
        )
        for a, b in zip(fast, ref):
            np.testing.assert_array_equal(a, np.asarray(b))


def test_the_bucket_queues_scratch_is_kept_and_shared_by_every_graph(grid, monkeypatch, csr_only):
    # the bucket loop's entry arrays (room for a push per edge) are made once, then serve every
    # search, on this graph or another
    monkeypatch.setattr(compiled, "_SCRATCH", [])
    q = grid.problem(np.zeros((15, 15), bool), (0, 0), (14, 14))
    seen = []
    real = compiled._bucket_loop
    monkeypatch.setattr(compiled, "_bucket_loop", lambda *a: seen.append(a[-5]) or real(*a))
    same(learnheur.astar(grid, q, engine="compiled"), learnheur.astar(grid, q, engine="python"))
    (sc,) = compiled._SCRATCH
    graph = grid.array_graph(q)
    assert len(seen) == 1 and len(seen[0]) >= len(graph.indices) + len(graph.indptr)
    assert 0 < sc.used <= len(seen[0]) and sc.resident_bytes >= 60 * sc.used
    walled = np.zeros((15, 15), bool)
    walled[3:12, 7] = True
    for problem in (q, grid.problem(walled, (0, 0), (14, 14))):  # this graph, then another
        same(
            learnheur.astar(grid, problem, engine="compiled"), learnheur.astar(grid, problem, engine="python")
        )
    assert len(seen) == 3 and all(a is seen[0] for a in seen)
    assert len(compiled._SCRATCH) == 1 and compiled._SCRATCH[0] is sc


def test_the_heap_loops_scratch_is_kept_and_shared_by_every_graph(grid, monkeypatch, csr_only):
    # the heap loop's closing list and heap rows are made once, not per search or per graph
    monkeypatch.setattr(compiled, "_SCRATCH", [])
    q = grid.problem(np.zeros((15, 15), bool), (0, 0), (14, 14))
    first = learnheur.astar(grid, q, weight=1.5, engine="compiled")
    (sc,) = compiled._SCRATCH
    kept = sc.hp
    graph = grid.array_graph(q)
    assert len(kept) >= len(graph.indices) + len(graph.indptr)
    walled = np.zeros((15, 15), bool)
    walled[3:12, 7] = True
    for problem in (q.with_endpoints((0, 0), (14, 0)), grid.problem(walled, (0, 0), (14, 14))):
        r = learnheur.astar(grid, problem, weight=1.5, engine="compiled")
        same(r, learnheur.astar(grid, problem, weight=1.5, engine="python"))
    assert len(compiled._SCRATCH) == 1 and compiled._SCRATCH[0] is sc and sc.hp is kept
    same(learnheur.astar(grid, q, weight=1.5, engine="compiled"), first)
    monkeypatch.setattr(compiled, "MAX_SCRATCH_BYTES", 0)  # a scratch past the limit is dropped
    learnheur.astar(grid, q, weight=1.5, engine="compiled")
    assert not compiled._SCRATCH


def test_lattice_reruns_with_more_room_when_reopening_overflows(grid, monkeypatch):
    from learnheur.search import lattice

    q = grid.problem(np.zeros((15, 15), bool), (0, 0), (14, 14))
    ws = lattice.workspace(grid.array_graph(q))
    ws.lock.release()
    ws._entries(8)  # far too small: the heap loop must report it, the workspace grow, the loop rerun
    same(best_first(grid, q, weight=1.5, engine="compiled"), best_first(grid, q, weight=1.5, engine="python"))
    assert ws.cap > 8


def test_single_query_entry_point_regrows_its_address_table(grid):
    """``astar`` (path only) reads the workspace through an address table; a workspace that grows
    reallocates its arrays, and the table must follow them, or the kernel would write freed memory."""
    from learnheur.search import lattice

    q = grid.problem(np.zeros((15, 15), bool), (0, 0), (14, 14))
    ws = lattice.workspace(grid.array_graph(q))
    ws.lock.release()
    ws._entries(8)
    old_table = ws.table.copy()
    for weight in (1.5, 1.0):
        fast = learnheur.astar(grid, q, weight=weight, engine="compiled")
        ref = learnheur.astar(grid, q, weight=weight, engine="python")
        assert (fast.path, fast.cost, fast.expanded, fast.generated) == (
            ref.path,
            ref.cost,
            ref.expanded,
            ref.generated,
        )
    assert ws.cap > 8 and not np.array_equal(ws.table, old_table)
    assert ws.table[2 * 12] == ws.close.ctypes.data  # the table names the arrays the workspace holds now


def test_lattice_workspace_is_reset_between_searches_and_busy_ones_are_not_shared(grid):
    from learnheur.search import lattice

    occ = np.zeros((12, 12), bool)
    occ[3:9, 6] = True
    p = grid.problem(occ, (0, 0), (11, 11))
    first = learnheur.astar(grid, p, engine="compiled")
    for goal in [(5, 5), (11, 0), (0, 11)]:
        learnheur.astar(grid, p.with_endpoints((0, 0), goal), engine="compiled", weight=1.3)
    same(first, learnheur.astar(grid, p, engine="compiled"))
    graph = grid.array_graph(p)
    ws = lattice.workspace(graph)
    assert graph._workspaces == [ws]
    other = lattice.workspace(graph)  # held: a second caller gets its own, which the graph keeps
    assert other is not ws and graph._workspaces == [ws, other]
    other.lock.release()
    same(first, learnheur.astar(grid, p, engine="compiled"))  # runs on the second meanwhile
    ws.lock.release()
    assert lattice.workspace(graph) is ws  # the first free one
    ws.lock.release()
    held = [lattice.workspace(graph) for _ in range(lattice.MAX_KEPT_WORKSPACES + 2)]
    assert len(graph._workspaces) == lattice.MAX_KEPT_WORKSPACES  # the extra ones are dropped after
    for w in held:
        w.lock.release()
    assert np.all(ws.gi == 2**31 - 1) and np.all(ws.parent == -1) and np.all(ws.last_close == -1)
    assert np.all(np.isinf(ws.g)) and np.all(ws.head == -1) and np.all(ws.pos == -1)


def test_bucket_queue_serves_integer_manhattan_searches(grid, monkeypatch, csr_only):
    q = grid.problem(np.zeros((15, 15), bool), (0, 0), (14, 14))
    calls = []
    real = compiled._bucket_loop
    monkeypatch.setattr(compiled, "_bucket_loop", lambda *a: calls.append(1) or real(*a))
    same(learnheur.astar(grid, q, engine="compiled"), learnheur.astar(grid, q, engine="python"))
    assert calls, "a 4-connected Manhattan search should take the bucket queue"


def test_lattice_bucket_queue_serves_integer_manhattan_searches(grid, monkeypatch):
    from learnheur.search import lattice

    q = grid.problem(np.zeros((15, 15), bool), (0, 0), (14, 14))
    calls = []
    real = lattice._bucket
    monkeypatch.setattr(lattice, "_bucket", lambda *a: calls.append(1) or real(*a))
    same(learnheur.astar(grid, q, engine="compiled"), learnheur.astar(grid, q, engine="python"))
    assert calls, "a 4-connected Manhattan search on a grid should take the lattice bucket queue"


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**31), m=st.integers(0, 60), spread=st.sampled_from([3, 50, 100_000]))
def test_lattice_bucket_sort_orders_by_g_then_latest_push(seed, m, spread):
    """Both branches (counting sort for dense g, comparison sort for sparse g) give the heap's order."""
    from learnheur.search import lattice

    rng = np.random.default_rng(seed)
    eg = rng.integers(0, spread, m + 5).astype(np.int32)
    ids = rng.permutation(m + 5)[:m].astype(np.int32)  # the bucket's entries, list order = push order
    ids.sort()
    nxt = np.full(m + 5, -1, np.int32)
    head = np.full(2, -1, np.int32)
    for e in ids:  # pushed in id order, each prepended: the list runs latest push first
        nxt[e] = head[1]
        head[1] = e
    keys = np.empty(m + 5, np.int64)
    order = np.empty(m + 5, np.int32)
    count = np.zeros(200, np.int32)
    lattice._bucket_sort(head, 1, eg, nxt, keys, order, count)
    got, e = [], head[1]
    while e >= 0:
        got.append(int(e))
        e = nxt[e]
    assert got == sorted(ids.tolist(), key=lambda i: (-int(eg[i]), -int(i)))


@settings(max_examples=120, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    variant=st.sampled_from(VARIANTS + [dict(connectivity=4)]),
    size=st.integers(2, 30),
    density=st.floats(0.0, 0.5),
    h=st.sampled_from(["h_adm", "zero", "manhattan", "off-grid"]),
    prolong=st.sampled_from([1.0, 1.0, 3.0, float("inf")]),
    limit=st.sampled_from([np.inf, np.inf, 0.0, 7.0]),
)
def test_float_bucket_queue_equals_heap_loop(seed, variant, size, density, h, prolong, limit):
    """The float bucket loop pops exactly the heap's sequence: every output the same to the bit (closing
    order, g, path, counters), or a hand-over where the heuristic is inconsistent (Manhattan on an
    8-connected grid); the workspace goes out reset either way."""
    from learnheur.search import lattice

    grid = learnheur.make("GridWorld-v0", size=size, density=density, **variant)
    rng = np.random.default_rng(seed)
    p = grid.sample_problem(rng)
    graph = grid.array_graph(p)
    lat = graph.lattice
    ws = lattice.workspace(graph)
    ws.lock.release()
    kind, k, xy = grid.lower_bound_batch(p, np.array([p.goal]))
    tx, ty = (float(x) for x in xy[0])
    if h == "zero":
        kind = compiled.ZERO
    elif h == "manhattan":
        kind, k = compiled.OCTILE, 0.0
    elif h == "off-grid":  # a target between cells: the integer bucket loop cannot run it
        tx, ty = tx + 0.5, ty - 0.25
    root, target = (int(lat.cell_of_node[graph.node_of(s)]) for s in (p.start, p.goal))
    par = (int(lat.width), int(kind), root, target, 1, tx, ty, float(k), 1.0, prolong, limit, 1e-9, 1)
    ref = lattice._heap(ws.lat_args, ws.args, par, np.zeros(1))
    got = lattice._fbucket(ws.lat_args, ws.args, par, np.zeros(1), ws.ring)
    if got[0] == compiled.HAND_OVER:
        assert h == "manhattan" and variant.get("connectivity") == 8
    else:
        for a, b in zip(got, ref):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert np.all(np.isinf(ws.g)) and np.all(ws.parent == -1) and np.all(ws.last_close == -1)
    assert np.all(ws.ring == -1) and np.all(ws.pos == -1)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**31), m=st.integers(1, 90), distinct=st.sampled_from([1, 3, 1000]))
def test_float_bucket_sort_orders_by_the_heap_key(seed, m, distinct):
    """The long lists' merge sort gives the heap's order: f ascending, then g descending, then the
    later push; f values one rounding error apart stay apart. (``_fbucket`` sorts lists of up to 32
    entries in its own body, which the searches' equality with the heap loop checks.)"""
    from learnheur.search import lattice

    rng = np.random.default_rng(seed)
    base = rng.integers(0, distinct, m + 5) * np.sqrt(2)
    f = base + rng.choice([0.0, 0.0, 2e-16 * max(base.max(initial=1), 1)], m + 5)
    g = rng.integers(0, 4, m + 5).astype(float)
    ids = np.sort(rng.permutation(m + 5)[:m]).astype(np.int32)
    nxt = np.full(m + 5, -1, np.int32)
    ring = np.full(2, -1, np.int32)
    for e in ids:  # pushed in id order, each prepended
        nxt[e] = ring[1]
        ring[1] = e
    order, scratch = np.empty(m + 5, np.int32), np.empty(m + 5, np.int32)
    order[:m] = ids[::-1]  # the list gathered, latest push first, as the loop gathers it
    lattice._fsort_long(ring, 1, f, g, nxt, order, scratch, m)
    got, e = [], ring[1]
    while e >= 0:
        got.append(int(e))
        e = nxt[e]
    assert got == sorted(ids.tolist(), key=lambda i: (f[i], -g[i], -int(i)))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), density=st.sampled_from([0.0, 0.2, 0.35]), size=st.integers(2, 24))
def test_octile_searches_take_the_heaps_order_with_every_bucket_size(seed, density, size):
    """Open 8-connected maps put many entries in one bucket (equal f up to a rounding error): the
    float bucket loop must expand exactly the heap loop's sequence, path, counters and all."""
    from learnheur.search import lattice

    grid8 = learnheur.make("GridWorld-v0", connectivity=8)
    rng = np.random.default_rng(seed)
    occ = rng.random((size, size)) < density
    free = np.argwhere(~occ)
    if len(free) < 2:
        return
    a, b = (tuple(int(x) for x in free[i]) for i in rng.choice(len(free), 2, replace=False))
    q = grid8.problem(occ, a, b)
    graph = grid8.array_graph(q)
    h = grid8.lower_bound_array(q, b)
    kw = dict(weight=1.0, prolong=2.0, limit=np.inf, reopen=True, rel_tol=1e-9)
    fast = lattice.run(graph, h, graph.node_of(a), graph.node_of(b), **kw)
    assert lattice._fbucket_serves(h.kind, 1.0)
    ws = lattice.workspace(graph)
    try:  # the heap loop on the same workspace, by hand
        cells = graph.lattice.cell_of_node
        par = (graph.lattice.width, h.kind, int(cells[graph.node_of(a)]), int(cells[graph.node_of(b)]), 1)
        par += (float(h.target[0]), float(h.target[1]), float(h.k), 1.0, 2.0, np.inf, 1e-9, 1)
        ref = lattice._heap(ws.lat_args, ws.args, par, np.zeros(1))
    finally:
        ws.lock.release()
    for x, y in zip(fast, ref):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_lattice_float_bucket_queue_serves_octile_searches(monkeypatch):
    from learnheur.search import lattice

    grid8 = learnheur.make("GridWorld-v0", connectivity=8)
    occ = np.zeros((15, 15), bool)
    occ[2:12, 7] = True
    q = grid8.problem(occ, (0, 0), (14, 14))
    calls = []
    real = lattice._fbucket
    monkeypatch.setattr(lattice, "_fbucket", lambda *a: calls.append(1) or real(*a))
    same(learnheur.astar(grid8, q, engine="compiled"), learnheur.astar(grid8, q, engine="python"))
    assert calls, "an 8-connected octile search on a grid should take the float bucket queue"
    calls.clear()
    same(
        learnheur.astar(grid8, q, weight=1.5, engine="compiled"),
        learnheur.astar(grid8, q, weight=1.5, engine="python"),
    )
    assert not calls, "weighted searches run the heap loop"


def test_a_compiled_result_and_its_views_are_freed_without_the_cycle_collector(grid):
    """Reading ``g``, ``closed``, ``states`` or ``arrays`` makes no reference cycle: a cycle keeps
    the graph and the heuristic's table alive until the collector runs (which piled up gigabytes
    in a dataset generation worker)."""
    import gc
    import weakref

    p = grid.sample_problem(np.random.default_rng(4))
    gc.collect()
    gc.disable()
    try:
        for search in (  # the per-node outputs kept, and made on first read by running again
            lambda: best_first(grid, p, ZeroHeuristic(), direction="backward", engine="compiled"),
            lambda: learnheur.astar(grid, p, engine="compiled"),
        ):
            r = search()
            assert r.engine == "compiled"
            _ = (r.g[p.start], r.closed[p.start], len(r.states), r.arrays["g"], r.arrays["closed_order"]())
            ref = weakref.ref(r)
            del r
            assert ref() is None
    finally:
        gc.enable()


@pytest.mark.parametrize("connectivity", [4, 8])
def test_a_lattice_with_more_moves_than_a_byte_of_masks_searches_the_same(connectivity):
    """Each cell's valid moves are a bit mask in the narrowest unsigned type with a bit a move; a
    ninth move (here dearer copies of the first ones, never better) takes 16-bit masks and the loops
    without the one-byte entry point, and must find what the lattice without it finds."""
    from learnheur.search import lattice

    grid = learnheur.make("GridWorld-v0", connectivity=connectivity)
    rng = np.random.default_rng(connectivity)
    for _ in range(5):
        p = grid.sample_problem(rng)
        graph = grid.array_graph(p)
        lat = graph.lattice
        extra = np.arange(9 - len(lat.dr)) % len(lat.dr)  # nine moves in all
        more = dataclasses.replace(
            lat,
            dr=np.append(lat.dr, lat.dr[extra]),
            dc=np.append(lat.dc, lat.dc[extra]),
            costs=np.append(lat.costs, lat.costs[extra] + 1.0),
            guard=np.append(lat.guard, lat.guard[extra]),
        )
        wide = dataclasses.replace(graph, lattice=more)
        h = learnheur.heuristics.AdmissibleHeuristic().array_form(grid, p, graph, direction="forward")
        root, target = graph.node_of(p.start), graph.node_of(p.goal)
        kw = dict(weight=1.0, prolong=1.0, limit=np.inf, reopen=True, rel_tol=1e-9)
        for full in (False, True):
            a = lattice.run(graph, h, root, target, full=full, **kw)
            b = lattice.run(wide, h, root, target, full=full, **kw)
            assert a[:9] == b[:9] and np.array_equal(a[9], b[9]) and np.array_equal(a[10], b[10])
        ws = lattice.workspace(wide)
        ws.lock.release()
        assert ws.lat_args[0].dtype == np.uint16 and not ws.one_ok


def test_a_lattice_of_more_than_64_moves_is_refused(grid):
    from learnheur.search import lattice

    p = grid.sample_problem(np.random.default_rng(0))
    lat = grid.array_graph(p).lattice
    many = dataclasses.replace(
        lat,
        dr=np.zeros(65, np.int64),
        dc=np.ones(65, np.int64),
        costs=np.ones(65),
        guard=np.zeros(65, np.uint8),
    )
    with pytest.raises(ValueError, match="at most 64 moves"):
        lattice.Workspace(many, 10)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    connectivity=st.sampled_from([4, 8]),
    density=st.sampled_from([0.0, 0.2, 0.4]),
    size=st.integers(2, 24),
)
def test_the_lean_default_query_is_the_general_path(seed, connectivity, density, size):
    """``astar(domain, problem)`` with every default skips the general path's layers; the search,
    its result and its lazy per-node views are the same as through the general path (which an
    explicit heuristic object takes), unreachable goals included."""
    from learnheur.heuristics import AdmissibleHeuristic

    grid = learnheur.make("GridWorld-v0", size=size, density=density, connectivity=connectivity)
    rng = np.random.default_rng(seed)
    occ = rng.random((size, size)) < density
    free = np.argwhere(~occ)
    if len(free) == 0:
        return
    a, b = (tuple(int(v) for v in free[rng.integers(len(free))]) for _ in range(2))
    p = grid.problem(occ, a, b)
    lean = learnheur.astar(grid, p)
    general = learnheur.astar(grid, p.with_endpoints(a, b), AdmissibleHeuristic())
    for attr in ("status", "path", "cost", "expanded", "generated", "reopened", "closed_at_target"):
        assert getattr(lean, attr) == getattr(general, attr), attr
    assert dict(lean.g) == dict(general.g)
    assert list(lean.closed) == list(general.closed)


def test_the_lean_query_refuses_bad_states_as_the_general_path_does():
    grid = learnheur.make("GridWorld-v0", size=5)
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    good = grid.problem(occ, (0, 0), (4, 4))
    for start, message in (
        ((2, 2), "start \\(2, 2\\) is a blocked cell"),
        ((5, 0), "outside the 5x5 map"),
        ([0, 0], "must be a \\(row, col\\) pair of ints"),
        ((0.0, 1.0), "must be a \\(row, col\\) pair of ints"),
        ((0, 0, 0), "must be a \\(row, col\\) pair of ints"),
    ):
        bad = dataclasses.replace(good, start=start)
        with pytest.raises(ValueError, match=message):
            learnheur.astar(grid, bad)
    assert learnheur.astar(grid, dataclasses.replace(good, start=(np.int64(0), np.int64(1)))).cost == 7.0


@pytest.mark.parametrize("numba_on", [True, False])
def test_max_of_takes_is_the_maximum_of_two_gathers(numba_on, monkeypatch):
    from learnheur.search import compiled

    monkeypatch.setattr(compiled, "_NUMBA", compiled._NUMBA and numba_on)
    rng = np.random.default_rng(3)
    a, b = rng.random((7, 5)), rng.random(11) * 2
    ia = rng.integers(0, a.size, 1000).astype(np.int32)
    ib = rng.integers(0, b.size, 1000).astype(np.int32)
    got = compiled.max_of_takes(a, ia, b, ib)
    np.testing.assert_array_equal(got, np.maximum(a.ravel().take(ia), b.take(ib)))
    assert got.dtype == np.float64


@settings(max_examples=100, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 40),
    m=st.integers(1, 12),
    weight=st.sampled_from([1.0, 1.5]),
    reopen=st.booleans(),
)
def test_an_indexed_table_searches_as_its_gathered_table(seed, n, m, weight, reopen):
    # INDEXED reads table[index[node]] where the loop generates a node; it must equal TABLE over the
    # gathered values in every array, shared positions (several nodes, one value) included
    rng = np.random.default_rng(seed)
    graph = _random_int_graph(rng, n, zero_costs=False)
    values = rng.integers(0, 6, m).astype(np.float64) * rng.choice([0.5, 1.0])
    index = rng.integers(0, m, n).astype(np.int64)
    indexed = compiled.ArrayHeuristic(compiled.INDEXED, table=values, index=index)
    gathered = indexed.as_table()
    assert gathered.kind == compiled.TABLE
    np.testing.assert_array_equal(gathered.table, values[index])
    np.testing.assert_array_equal(indexed.values(graph.coords), values[index])
    root, target = (int(x) for x in rng.integers(0, n, 2))
    kw = dict(weight=weight, prolong=1.0, limit=np.inf, reopen=reopen, rel_tol=0.0)
    a = compiled.run_csr(graph, indexed, root, target, **kw)
    b = compiled.run_csr(graph, gathered, root, target, **kw)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_an_indexed_heuristic_needs_its_index():
    with pytest.raises(ValueError, match="INDEXED"):
        compiled.ArrayHeuristic(compiled.INDEXED, table=np.zeros(3))
    with pytest.raises(ValueError, match="INDEXED"):
        compiled.ArrayHeuristic(compiled.TABLE, table=np.zeros(3), index=np.zeros(3, np.int64))


def test_the_csr_workspace_is_clean_after_every_search(grid, csr_only, monkeypatch):
    # the heap loop's per-node arrays are kept with the graph: every search must leave them as a new
    # workspace is, whatever it did (found, unreachable, node limit, re-opening, a rerun with more room)
    q = grid.problem(np.zeros((20, 20), bool), (0, 0), (19, 19))
    walled = np.zeros((20, 20), bool)
    walled[:, 10] = True
    cut = grid.problem(walled, (0, 0), (19, 19))
    rng = np.random.default_rng(0)
    table = {(r, c): float(rng.uniform(0, 40)) for r in range(20) for c in range(20)}

    class Table(FunctionHeuristic):  # inconsistent: re-opens
        def array_form(self, domain, problem, graph, *, direction="forward"):
            return compiled.ArrayHeuristic(
                compiled.TABLE,
                table=np.array([table[graph.state_of(v)] for v in range(len(graph.indptr) - 1)]),
            )

    noisy = BoundedHeuristic(Table(table.__getitem__), eps=3.0)
    real = compiled._loop
    calls = []

    def small_first(*args):  # the first search of the reopening case runs out of room once
        calls.append(1)
        small = (np.empty(8, np.int32), np.empty((8, 4)))
        return real(*args[:18], *(small if len(calls) == 1 else args[18:20]), *args[20:])

    cases = [(q, noisy, {}, True), (q, None, {"weight": 1.5}, False), (cut, None, {"weight": 1.5}, False)]
    cases += [(q, noisy, {"max_expansions": 5}, False)]
    for problem, h, kw, rerun in cases:
        calls.clear()
        monkeypatch.setattr(compiled, "_loop", small_first if rerun else real)
        r = learnheur.astar(grid, problem, h, engine="compiled", **kw)
        assert r.engine == "compiled" and (not rerun or len(calls) == 2)
        graph = grid.array_graph(problem)
        fresh = compiled.CSRWorkspace(len(graph.indptr) - 1)
        (ws,) = graph.__dict__["_csr_workspaces"]
        for name in ("g", "parent", "closed", "last_close"):
            np.testing.assert_array_equal(getattr(ws, name), getattr(fresh, name))
        ref = learnheur.astar(grid, problem, h, engine="python", **kw)
        assert (r.cost, r.expanded, r.path, r.reopened) == (ref.cost, ref.expanded, ref.path, ref.reopened)


def test_the_csr_search_benchmark_reports_every_domain(tmp_path):
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_csr_search

    bench_csr_search.main(
        ["--domains", "di30,highway30", "--problems", "1", "--repeat", "1", "--out", str(tmp_path)]
    )
    rows = json.loads((tmp_path / "csr_search.json").read_text())["rows"]
    assert [r["domain"] for r in rows] == ["di30", "highway30"]
    for r in rows:
        # the exhaustive search closes at least what A* closes, and every time is positive
        assert r["dijkstra_expanded_mean"] >= r["astar_h_adm_expanded_mean"] > 0
        assert min(r["dijkstra_fastest_ms"], r["astar_h_adm_fastest_ms"]) > 0
    assert "| highway30 |" in (tmp_path / "csr_search.md").read_text()
    with pytest.raises(SystemExit):
        bench_csr_search.main(["--domains", "di31", "--out", str(tmp_path)])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(0, 60), outside=st.floats(0.0, 1.0))
def test_field_positions_are_the_flat_index_of_each_nodes_slot(seed, n, outside):
    # the compiled pass and numpy's arithmetic agree; nodes outside the field (slot -1) read the
    # outside slot, one past the field
    import learnheur.domain

    rng = np.random.default_rng(seed)
    v, h, w = (int(x) for x in rng.integers(1, 6, 3))
    slot = np.where(rng.random(n) < outside, -1, rng.integers(0, v, n))
    r, c = rng.integers(0, h, n), rng.integers(0, w, n)

    class Fake:
        field_positions = learnheur.domain.Domain.field_positions  # the default, on field_index

        def field_index(self, coords):
            return slot, r, c

    graph = compiled.ArrayGraph(
        np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros((n, 2)), None, None
    )
    pos = compiled.field_positions(Fake(), graph, (v, h, w))
    expect = np.where(slot < 0, v * h * w, (slot * h + r) * w + c)
    np.testing.assert_array_equal(pos, expect)
    assert compiled.field_positions(Fake(), graph, (v, h, w)) is pos  # kept with the graph
    saved = compiled._NUMBA
    try:  # the numpy fallback gives the same positions
        compiled._NUMBA = False
        np.testing.assert_array_equal(compiled.flat_positions(slot, r, c, (v, h, w)), expect)
    finally:
        compiled._NUMBA = saved


@pytest.mark.parametrize("numba", [True, False])
def test_the_field_clip_says_whether_its_base_is_whole(numba, monkeypatch):
    # whole: float32 holds the bound exactly, so the h_adm clip may run in the field's layout
    monkeypatch.setattr(compiled, "_NUMBA", numba and compiled.available())
    rng = np.random.default_rng(3)
    base = rng.integers(0, 40, (3, 5, 7)).astype(np.float32)
    out = (base[:, 1:4, 2:6] * rng.uniform(0.5, 3, (3, 3, 4))).astype(np.float32)
    table, bad, whole = compiled.clipped_field(out, (1, 4, 2, 6), base, 1.3, 2.0)
    assert bad == -1 and whole and table[-1] == 0.0 and len(table) == base.size + 1
    lo = base.astype(np.float64)
    val = lo * 1.3
    val[:, 1:4, 2:6] = out.astype(np.float64) * 1.3
    np.testing.assert_array_equal(table[:-1], np.minimum(np.maximum(val, lo), 2 * lo).ravel())
    for odd in (0.5, 2.0**24, 1 + np.sqrt(2)):
        b = base.copy()
        b[2, 4, 6] = odd
        assert not compiled.clipped_field(out, (1, 4, 2, 6), b, 1.3, 2.0)[2]

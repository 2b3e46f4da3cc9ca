"""astar_many gives, for every query, exactly what astar gives it."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import bfs_distances, shared_file

import learnheur
from learnheur.heuristics import BoundedHeuristic, ZeroHeuristic
from learnheur.search import compiled

VARIANTS = [dict(), dict(connectivity=8), dict(connectivity=8, diagonal_cost=1.0, corner_cutting=True)]


def agree(batch, singles):
    assert len(batch) == len(singles)
    for i, r in enumerate(singles):
        q = batch[i]
        assert (q.path, q.cost, q.status, q.expanded, q.generated, q.reopened) == (
            r.path,
            r.cost,
            r.status,
            r.expanded,
            r.generated,
            r.reopened,
        ), i
    np.testing.assert_array_equal(batch.cost, [r.cost for r in singles])
    np.testing.assert_array_equal(batch.found, [r.found for r in singles])


def queries(grid, occ, rng, n):
    """``n`` queries on one map (shared cache), free endpoints, some of them unreachable."""
    free = np.argwhere(~occ)
    base = grid.problem(occ, tuple(map(int, free[0])), tuple(map(int, free[-1])))
    picks = rng.integers(len(free), size=(n, 2))
    return [base.with_endpoints(tuple(map(int, free[a])), tuple(map(int, free[b]))) for a, b in picks]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    variant=st.sampled_from(VARIANTS),
    direction=st.sampled_from(["forward", "backward"]),
    weight=st.sampled_from([1.0, 1.7]),
    size=st.integers(2, 20),
    density=st.floats(0.0, 0.5),
    limit=st.sampled_from([None, None, 0, 3, 30]),
    zero=st.booleans(),
    threads=st.sampled_from([1, 1, 2, 3]),
    arrays=st.booleans(),
)
def test_batch_equals_one_query_at_a_time(
    seed, variant, direction, weight, size, density, limit, zero, threads, arrays
):
    grid = learnheur.make("GridWorld-v0", **variant)
    rng = np.random.default_rng(seed)
    occ = rng.random((size, size + 1)) < density
    if occ.all() or (~occ).sum() < 1:
        occ[0, 0] = False
    probs = queries(grid, occ, rng, 12)
    kw = dict(
        direction=direction, weight=weight, max_expansions=limit, heuristic=ZeroHeuristic() if zero else None
    )
    # as problems, or as one scenario's arrays of starts and goals (Queries)
    given_as = probs[0].queries([p.start for p in probs], [p.goal for p in probs]) if arrays else probs
    batch = learnheur.astar_many(grid, given_as, threads=threads, **kw)
    if compiled.available():
        assert batch.engine == "batch"
    agree(batch, [learnheur.astar(grid, p, engine="python", **kw) for p in probs])


@pytest.mark.skipif(not compiled.available(), reason="the threads split the compiled batch call")
def test_threads_split_the_batch_and_keep_one_workspace_each(monkeypatch):
    from learnheur.search import lattice

    grid = learnheur.make("GridWorld-v0", connectivity=8)
    scen = shared_file("movingai/mapf/maze-32-32-2-random-1.scen")
    problems = grid.problems_from_scen(scen, shared_file("movingai/mapf/maze-32-32-2.map"))[::7]
    one = learnheur.astar_many(grid, problems)
    parts = []
    run, kernel = lattice._batch_in_workspace, lattice._batch
    together, waited = [threading.Barrier(1)], set()

    def spy(graph, par, roots, *rest):
        parts.append(len(roots))
        return run(graph, par, roots, *rest)

    def held(*args):  # every part waits, its workspace held, until all parts hold one
        if threading.get_ident() not in waited:  # once: a part that grows its workspace runs again
            waited.add(threading.get_ident())
            together[0].wait(timeout=30)
        return kernel(*args)

    monkeypatch.setattr(lattice, "_batch_in_workspace", spy)
    monkeypatch.setattr(lattice, "_batch", held)
    monkeypatch.setattr(lattice, "CORES", 4)  # at most one thread a core
    monkeypatch.setattr(lattice, "_POOL", [])  # a pool of 4 workers, made for this test
    for threads, n in ((2, 2), (3, 3), (9, 4), (-1, 4)):  # -1: every core
        parts.clear()
        waited.clear()
        together[0] = threading.Barrier(n)
        many = learnheur.astar_many(grid, problems, threads=threads)
        assert sorted(parts) == sorted(len(range(i, len(problems), n)) for i in range(n))
        agree(many, list(one))
    graph = grid.array_graph(problems[0])
    assert 2 <= len(graph._workspaces) <= lattice.MAX_KEPT_WORKSPACES
    # a batch too small to share: one call, no thread
    parts.clear()
    waited.clear()
    together[0] = threading.Barrier(1)
    learnheur.astar_many(grid, problems[:5], threads=2)
    assert parts == [5]
    lattice._POOL[0].shutdown()


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "2", None])
def test_threads_must_be_a_count(bad):
    grid = learnheur.make("GridWorld-v0")
    p = grid.problem(np.zeros((3, 3), bool), (0, 0), (2, 2))
    with pytest.raises(ValueError, match="threads must be a positive int or -1"):
        learnheur.astar_many(grid, [p], threads=bad)


def test_states_become_rows_only_when_they_are_integers():
    from learnheur.search.many import _as_rows

    np.testing.assert_array_equal(_as_rows([(1, 2), (3, 4)]), [[1, 2], [3, 4]])
    np.testing.assert_array_equal(_as_rows([(np.int32(1), 2)]), [[1, 2]])
    for bad in ([(1.5, 2)], [(2**70, 1)], [(1, 2), (3,)], [("1", 2)]):
        assert _as_rows(bad) is None, bad
    grid = learnheur.make("GridWorld-v0")
    p = grid.problem(np.zeros((3, 3), bool), (0, 0), (2, 2))
    with pytest.raises(ValueError, match="query 0"):
        learnheur.astar_many(grid, [p.with_endpoints((0.5, 0), (2, 2))])


def test_batch_costs_are_exact_on_a_movingai_map():
    grid = learnheur.make("GridWorld-v0")
    problems = grid.problems_from_scen(
        shared_file("movingai/mapf/room-32-32-4-random-1.scen"), shared_file("movingai/mapf/room-32-32-4.map")
    )[:200]
    batch = learnheur.astar_many(grid, problems)
    occ = problems[0].context["occupancy"]
    for p, c in zip(problems, batch.cost):
        assert c == bfs_distances(occ, p.start)[p.goal]
    agree(batch, [learnheur.astar(grid, p) for p in problems])


@pytest.mark.parametrize("rel", ["mapf/maze-32-32-2.map", "dao/den312d.map"])
def test_8_connected_batch_single_and_python_agree_on_movingai_maps(rel):
    """The float bucket queue (8-connected octile) in the batch and single-query paths gives the
    Python engine's answers, and the .scen files' optimal lengths."""
    from learnheur_gridworld import load_movingai_scen

    grid = learnheur.make("GridWorld-v0", connectivity=8)
    scen = shared_file("movingai/" + (rel[:-4] + "-random-1.scen" if rel.startswith("mapf/") else rel + ".scen"))
    problems = grid.problems_from_scen(scen, shared_file("movingai/" + rel))
    optimal = [q.optimal_length for q in load_movingai_scen(scen)]
    pick = list(range(0, len(problems), max(1, len(problems) // 40)))
    problems = [problems[i] for i in pick]
    batch = learnheur.astar_many(grid, problems)
    assert batch.engine == "batch"
    np.testing.assert_allclose(batch.cost, [optimal[i] for i in pick], rtol=1e-5, atol=1e-3)
    agree(batch, [learnheur.astar(grid, p, engine="python") for p in problems])
    agree(batch, [learnheur.astar(grid, p) for p in problems])


def test_batch_serves_unreachable_goals_and_several_maps():
    grid = learnheur.make("GridWorld-v0")
    occ = np.zeros((6, 6), bool)
    occ[:, 3] = True
    a = grid.problem(occ, (0, 0), (5, 5))  # cut off
    b = grid.problem(np.zeros((4, 4), bool), (0, 0), (3, 3))  # another map, another graph
    probs = [a, b, a.with_endpoints((0, 0), (5, 2)), b.with_endpoints((3, 3), (0, 0))]
    batch = learnheur.astar_many(grid, probs)
    assert batch.status.tolist() == ["unreachable", "found", "found", "found"]
    assert batch[0].path is None and batch.cost[0] == np.inf
    agree(batch, [learnheur.astar(grid, p) for p in probs])


def test_batch_falls_back_for_table_heuristics_and_other_domains():
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(4))
    probs = [p, p.with_endpoints(p.goal, p.start)]

    def h(state):  # inconsistent, no array form: the Python engine one query at a time
        return float((state[0] * 7 + state[1] * 3) % 11)

    got = learnheur.astar_many(grid, probs, BoundedHeuristic(h, 3.0))
    assert got.engine == "python"
    agree(got, [learnheur.astar(grid, q, BoundedHeuristic(h, 3.0)) for q in probs])
    di = learnheur.make("DoubleIntegrator-v0", size=10)
    dp = [di.sample_problem(np.random.default_rng(i)) for i in range(3)]
    agree(learnheur.astar_many(di, dp), [learnheur.astar(di, q) for q in dp])


def test_batch_names_the_bad_query():
    grid = learnheur.make("GridWorld-v0")
    occ = np.zeros((4, 4), bool)
    occ[2, 2] = True
    p = grid.problem(occ, (0, 0), (3, 3))
    with pytest.raises(ValueError, match=r"query 1: goal \(2, 2\) is a blocked cell"):
        learnheur.astar_many(grid, [p, p.with_endpoints((0, 0), (2, 2))])
    with pytest.raises(ValueError, match="query 0: start"):
        learnheur.astar_many(grid, [p.with_endpoints((9, 9), (0, 0))])
    assert len(learnheur.astar_many(grid, [])) == 0
    with pytest.raises(IndexError):
        learnheur.astar_many(grid, [p])[1]
    with pytest.raises(ValueError, match="weight"):
        learnheur.astar_many(grid, [p], weight=0.5)


def test_queries_are_a_sequence_of_problems_on_one_scenario():
    grid = learnheur.make("GridWorld-v0")
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    base = grid.problem(occ, (0, 0), (4, 4))
    starts = np.array([[0, 0], [4, 0], [1, 1]])
    q = base.queries(starts, [[4, 4], [0, 4], [3, 3]])
    starts[0] = (3, 3)  # the caller's array changing later changes nothing
    assert isinstance(q, learnheur.Queries) and len(q) == 3
    assert q[0].start == (0, 0) and type(q[0].start[0]) is int and q[-1].goal == (3, 3)
    assert q[0].cache is base.cache and q[0].context is base.context
    assert [p.goal for p in q] == [(4, 4), (0, 4), (3, 3)]
    part = q[1:]
    assert isinstance(part, learnheur.Queries) and [p.start for p in part] == [(4, 0), (1, 1)]
    with pytest.raises(ValueError):
        q.starts[0, 0] = 1  # read-only
    batch = learnheur.astar_many(grid, q)
    agree(batch, [learnheur.astar(grid, p, engine="python") for p in q])
    with pytest.raises(IndexError):
        q[3]
    for starts, goals, match in [
        ([[0, 0]], [[1, 1], [2, 2]], "differ in shape"),
        ([[0.5, 0]], [[1, 1]], "integer array"),
        ([0, 0], [1, 1], r"\(m, d\) integer array"),
    ]:
        with pytest.raises(ValueError, match=match):
            base.queries(starts, goals)
    empty = base.queries(np.zeros((0, 2), int), np.zeros((0, 2), int))
    assert len(learnheur.astar_many(grid, empty)) == 0
    with pytest.raises(ValueError, match=r"query 1: goal \(2, 2\) is a blocked cell"):
        learnheur.astar_many(grid, base.queries([[0, 0], [0, 0]], [[4, 4], [2, 2]]))
    with pytest.raises(ValueError, match="query 0: start"):
        learnheur.astar_many(grid, base.queries([[9, 9]], [[0, 0]]))


def test_queries_on_a_domain_without_a_grid_lattice_run_one_by_one():
    # DoubleIntegrator-v0's states are 4-tuples on a CSR graph: Queries still plan, query by query
    di = learnheur.make("DoubleIntegrator-v0", size=(12, 12), density=0.1)
    rng = np.random.default_rng(0)
    made = [di.sample_problem(rng) for _ in range(3)]
    base = made[0]
    others = [base.with_endpoints(base.start, base.goal), base.with_endpoints(base.goal, base.start)]
    q = base.queries([p.start for p in others], [p.goal for p in others])
    batch = learnheur.astar_many(di, q)
    agree(batch, [learnheur.astar(di, p, engine="python") for p in others])

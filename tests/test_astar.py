"""The engine against exact shortest paths (networkx and BFS), and its documented behaviour."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from oracles import bfs_distances, grid_graph

import learnheur
from learnheur.heuristics import (
    BoundedHeuristic,
    FunctionHeuristic,
    Heuristic,
    NonFiniteHeuristicError,
    ZeroHeuristic,
)


def path_is_valid(domain, problem, path, cost):
    assert path[0] == problem.start and path[-1] == problem.goal
    total = 0.0
    for a, b in zip(path, path[1:]):
        steps = dict(domain.successors(problem, a))
        assert b in steps, f"{a} -> {b} is not a move"
        total += steps[b]
    assert total == pytest.approx(cost)


CONFIGS = [
    dict(size=(12, 12), density=0.2, connectivity=4),
    dict(size=(30, 30), density=0.33, connectivity=4),
    dict(size=(17, 40), density=0.4, connectivity=4),
    dict(size=(25, 25), density=0.25, connectivity=8),
    dict(size=(20, 31), density=0.35, connectivity=8),
    dict(size=(20, 20), density=0.3, connectivity=8, diagonal_cost=1.0),
    dict(size=(20, 20), density=0.3, connectivity=8, diagonal_cost=1.0, corner_cutting=True),
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: "-".join(f"{v}" for v in c.values()))
@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_astar_cost_equals_networkx_on_random_maps(config, direction):
    domain = learnheur.make("GridWorld-v0", **config)
    diag = config.get("diagonal_cost", 2**0.5)
    for i in range(40):  # 7 configs x 2 directions x 40 = 560 maps
        p = domain.sample_problem(np.random.default_rng([7, i]))
        occ = p.context["occupancy"]
        graph = grid_graph(occ, config["connectivity"], diag, config.get("corner_cutting", False))
        exact = nx.dijkstra_path_length(graph, p.start, p.goal)
        res = learnheur.astar(domain, p, direction=direction)
        assert res.status == "found"
        assert res.cost == pytest.approx(exact, abs=1e-9)
        path_is_valid(domain, p, res.path, res.cost)
        assert res.reopened == 0  # h_adm is consistent: nothing is ever re-opened


@settings(max_examples=150, deadline=None)
@given(
    occ=arrays(bool, st.tuples(st.integers(1, 12), st.integers(1, 12)), elements=st.booleans()),
    data=st.data(),
)
def test_astar_matches_bfs_property(occ, data):
    free = list(zip(*np.nonzero(~occ)))
    if not free:
        return
    start = tuple(int(v) for v in data.draw(st.sampled_from(free)))
    goal = tuple(int(v) for v in data.draw(st.sampled_from(free)))
    grid = learnheur.make("GridWorld-v0")
    res = learnheur.astar(grid, grid.problem(occ, start, goal))
    dist = bfs_distances(occ, start)
    if goal in dist:
        assert res.cost == dist[goal] and len(res.path) == dist[goal] + 1
    else:
        assert res.path is None and res.status == "unreachable" and math.isinf(res.cost)


def test_unreachable_goal_is_a_result_not_an_exception(grid):
    occ = np.zeros((5, 5), bool)
    occ[:, 2] = True
    res = learnheur.astar(grid, grid.problem(occ, (0, 0), (4, 4)))
    assert res.path is None and res.status == "unreachable" and not res.found
    assert res.expanded == 10  # the whole left component, then OPEN ran dry


@pytest.mark.parametrize(
    "start, goal, message",
    [
        ((0, 1), (4, 4), "start (0, 1) is a blocked cell"),
        ((0, 0), (9, 0), "goal (9, 0) is outside the 5x5 map"),
    ],
)
def test_blocked_or_out_of_range_endpoints_are_clear_errors(grid, start, goal, message):
    occ = np.zeros((5, 5), bool)
    occ[0, 1] = True
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        grid.problem(occ, start, goal)
    problem = grid.problem(occ, (0, 0), (4, 4))
    with pytest.raises(ValueError, match="blocked|outside"):
        learnheur.astar(grid, problem.with_endpoints(start, goal))


def test_tie_breaking_towards_larger_g_expands_only_the_path_on_an_empty_grid(grid):
    p = grid.problem(np.zeros((30, 30), bool), (0, 0), (29, 29))
    res = learnheur.astar(grid, p)
    assert res.cost == 58
    assert res.expanded == 59  # exactly the path's nodes: every tie went to the deeper node


def test_node_limit(grid):
    p = grid.problem(np.zeros((30, 30), bool), (0, 0), (29, 29))
    res = learnheur.astar(grid, p, heuristic=ZeroHeuristic(), max_expansions=10)
    assert res.status == "node_limit" and res.path is None and res.expanded == 10


def test_start_equals_goal(grid):
    p = grid.problem(np.zeros((3, 3), bool), (1, 1), (1, 1))
    res = learnheur.astar(grid, p)
    assert res.path == [(1, 1)] and res.cost == 0


@pytest.mark.parametrize("weight", [1.5, 3.0])
def test_weighted_astar_stays_within_its_weight(weight):
    domain = learnheur.make("GridWorld-v0")
    for i in range(30):
        p = domain.sample_problem(np.random.default_rng([3, i]))
        opt = learnheur.astar(domain, p).cost
        res = learnheur.astar(domain, p, weight=weight)
        assert opt <= res.cost <= weight * opt + 1e-9


class RandomHeuristic(Heuristic):
    """Arbitrary finite values: a stand-in for a badly trained network."""

    def __init__(self, seed, scale):
        self.seed, self.scale = seed, scale

    def bind(self, domain, problem, *, direction="forward"):
        rng = np.random.default_rng(self.seed)
        table = {}

        def fn(states):
            return [table.setdefault(s, float(rng.uniform(0, self.scale))) for s in states]

        return fn


@settings(max_examples=120, deadline=None)
@given(
    map_seed=st.integers(0, 2**31),
    h_seed=st.integers(0, 2**31),
    eps=st.floats(1.0, 5.0),
    scale=st.sampled_from([1.0, 30.0, 1000.0]),
    connectivity=st.sampled_from([4, 8]),
)
def test_bounded_heuristic_keeps_the_eps_bound(map_seed, h_seed, eps, scale, connectivity):
    domain = learnheur.make("GridWorld-v0", size=15, density=0.3, connectivity=connectivity)
    p = domain.sample_problem(np.random.default_rng(map_seed))
    opt = learnheur.astar(domain, p).cost
    res = learnheur.astar(domain, p, heuristic=BoundedHeuristic(RandomHeuristic(h_seed, scale), eps))
    assert res.found
    assert res.cost <= eps * opt + 1e-9
    path_is_valid(domain, p, res.path, res.cost)


def test_bounded_heuristic_at_eps_1_equals_h_adm(grid):
    for i in range(20):
        p = grid.sample_problem(np.random.default_rng([11, i]))
        a = learnheur.astar(grid, p)
        b = learnheur.astar(grid, p, heuristic=BoundedHeuristic(RandomHeuristic(i, 100.0), 1.0))
        assert (a.path, a.expanded, a.generated) == (b.path, b.expanded, b.generated)


def test_bounded_heuristic_clips_between_h_adm_and_eps_h_adm(grid):
    p = grid.problem(np.zeros((10, 10), bool), (0, 0), (9, 9))
    states = [(0, 0), (5, 5), (9, 8), (9, 9)]
    for value, expected in [(0.0, [18, 8, 1, 0]), (1e9, [36, 16, 2, 0]), (10.0, [18, 10, 2, 0])]:
        h = BoundedHeuristic(FunctionHeuristic(lambda s, v=value: v), eps=2.0).bind(grid, p)
        assert list(h(states)) == expected


@pytest.mark.parametrize("bad", [math.nan, -math.inf])
def test_non_finite_heuristic_is_an_error_naming_the_state(grid, bad):
    p = grid.problem(np.zeros((5, 5), bool), (0, 0), (4, 4))
    h = BoundedHeuristic(FunctionHeuristic(lambda s: bad if s == (0, 1) else 0.0), eps=2.0)
    with pytest.raises(NonFiniteHeuristicError, match=r"\(0, 1\)"):
        learnheur.astar(grid, p, heuristic=h)


def test_inconsistent_heuristic_reopens_and_stays_optimal_when_admissible():
    # A classic graph where an admissible, inconsistent heuristic forces a re-opening.
    from learnheur.domain import Domain, DomainSpecs, Problem

    edges = {"s": [("a", 1.0), ("b", 4.0)], "a": [("b", 1.0)], "b": [("g", 5.0)], "g": []}
    h = {"s": 0.0, "a": 5.0, "b": 0.0, "g": 0.0}  # admissible (h*(a) = 6), inconsistent across a -> b

    class Tiny(Domain):
        specs = DomainSpecs()

        def sample_problem(self, rng):
            return Problem("s", "g")

        def successors(self, problem, state):
            return edges[state]

        def predecessors(self, problem, state):
            return [(u, c) for u, out in edges.items() for v, c in out if v == state]

        def lower_bound(self, problem, state, target):
            return h[state] if target == "g" else 0.0

    res = learnheur.astar(Tiny(), Problem("s", "g"))
    assert res.cost == 7.0 and res.path == ["s", "a", "b", "g"] and res.reopened == 1
    no = learnheur.astar(Tiny(), Problem("s", "g"), reopen=False)
    assert no.cost == 9.0  # without re-opening, the guarantee is lost: why re-opening is the default


def test_bad_arguments(grid):
    p = grid.problem(np.zeros((3, 3), bool), (0, 0), (2, 2))
    with pytest.raises(ValueError, match="direction"):
        learnheur.astar(grid, p, direction="sideways")
    with pytest.raises(ValueError, match="weight"):
        learnheur.astar(grid, p, weight=0.5)
    with pytest.raises(ValueError, match="eps"):
        BoundedHeuristic(ZeroHeuristic(), eps=0.9)
    with pytest.raises(TypeError, match="heuristic"):
        learnheur.astar(grid, p, heuristic=3)


@pytest.mark.parametrize("connectivity", [4, 8])
def test_batched_and_inline_heuristic_paths_search_identically(connectivity):
    domain = learnheur.make("GridWorld-v0", connectivity=connectivity)
    for i in range(30):
        p = domain.sample_problem(np.random.default_rng([21, i]))
        inline = learnheur.astar(domain, p)
        batched = learnheur.astar(domain, p, heuristic=lambda s, p=p: domain.lower_bound(p, s, p.goal))
        assert (inline.path, inline.expanded, inline.generated) == (
            batched.path,
            batched.expanded,
            batched.generated,
        )
        assert list(inline.closed) == list(batched.closed)


def test_one_problem_planned_by_two_domains_gets_each_domains_answer():
    """A problem's cache outlives the domain that made it: the same map planned by a 4- and an
    8-connected grid, or by two double integrators of different speeds, must each get their own
    graph (the compiled engine once returned the 4-connected cost to the 8-connected grid)."""
    import networkx as nx
    from oracles import grid_graph

    from learnheur.heuristics import DifferentialHeuristic
    from learnheur_kinodynamic import DoubleIntegrator

    g4, g8 = learnheur.make("GridWorld-v0"), learnheur.make("GridWorld-v0", connectivity=8)
    p = g4.sample_problem(np.random.default_rng(3))
    occ = p.context["occupancy"]
    for dom, conn in ((g4, 4), (g8, 8), (g4, 4)):
        exact = nx.shortest_path_length(grid_graph(occ, conn), p.start, p.goal, weight="weight")
        for h in (None, DifferentialHeuristic(4)):
            for engine in ("compiled", "python"):
                assert abs(learnheur.astar(dom, p, h, engine=engine).cost - exact) < 1e-9, (conn, h, engine)
    slow, fast = DoubleIntegrator(size=12, max_speed=1), DoubleIntegrator(size=12, max_speed=3)
    q = slow.sample_problem(np.random.default_rng(1))
    costs = {}
    for dom in (slow, fast, slow):
        a = learnheur.astar(dom, q, engine="compiled")
        assert a.cost == learnheur.astar(dom, q, engine="python").cost
        costs.setdefault(dom.max_speed, a.cost)
        assert costs[dom.max_speed] == a.cost
    assert slow.cache_key("x") != fast.cache_key("x") and slow.cache_key("x") == slow.cache_key("x")

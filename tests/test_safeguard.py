"""The per-map safeguard: a decision per map, made once, applied automatically, never over the bound."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from oracles import bfs_distances, shared_file  # noqa: E402

import learnheur  # noqa: E402
from learnheur import pretrained  # noqa: E402
from learnheur.heuristics import Safeguarded, map_sha256  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return pretrained.load("gridworld-4")


def movingai(rel: str, n: int = 40):
    grid = learnheur.make("GridWorld-v0")
    scen = rel[:-4] + "-random-1.scen" if rel.startswith("mapf/") else rel + ".scen"
    problems = grid.problems_from_scen(shared_file("movingai/" + scen), shared_file("movingai/" + rel))
    return grid, problems[:: max(1, len(problems) // n)]


def test_a_map_like_the_training_maps_keeps_the_field(model, tmp_path):
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(77))  # a random 30x30 map, the model's own kind
    sg = model.safeguarded(2, store=tmp_path / "sg.json", bound=None)  # on Manhattan, as first built
    d = sg.decision(grid, p)
    assert d["factor"] is not None and d["expansion_ratio"] < 0.95 and d["mean_cost"] <= 1.01
    assert d["choice"] == f"{d['factor']:g}" and d["tried"][d["choice"]]["expansion_ratio"] == d["expansion_ratio"]
    assert d["map_sha256"] == map_sha256(grid, p) and d["queries"] == 48
    assert json.loads((tmp_path / "sg.json").read_text())["maps"][d["map_sha256"]]["factor"] == d["factor"]


def test_a_map_where_the_field_misleads_falls_back_to_h_adm(model):
    """A learned field that says 'far' everywhere near the goal misleads: the trial must refuse it."""
    grid = learnheur.make("GridWorld-v0")
    p = grid.problem(np.zeros((30, 30), bool), (0, 0), (29, 29))  # open ground: Manhattan is exact

    sg = Safeguarded(model, 2.0, bound=None)
    d = sg.decision(grid, p)
    assert d["factor"] is None and "h_adm" in d["why"] and d["choice"] == "h_adm"
    # planning with the safeguard is then planning with h_adm, node for node
    q = p.with_endpoints((3, 4), (25, 9))
    a, b = learnheur.astar(grid, q, sg), learnheur.astar(grid, q)
    assert (a.path, a.expanded) == (b.path, b.expanded)


def test_decisions_are_made_once_per_map_and_reused_from_the_store(model, tmp_path, monkeypatch):
    grid, problems = movingai("mapf/room-32-32-4.map", n=10)
    store = tmp_path / "decisions.json"
    first = Safeguarded(model, 2.0, store=store)
    d = first.decision(grid, problems[0])
    calls = []
    real = Safeguarded._trial
    monkeypatch.setattr(Safeguarded, "_trial", lambda self, *a: calls.append(1) or real(self, *a))
    for p in problems:  # the same map: no new trial in this process
        assert first.decision(grid, p) == d
    again = Safeguarded(model, 2.0, store=store)  # a new process, say: read from the store
    fresh = grid.problem(problems[0].context["occupancy"], problems[0].start, problems[0].goal)
    assert again.decision(grid, fresh) == d and not calls
    other = Safeguarded(model, 3.0, store=store)  # another eps: its own trial
    other.decision(grid, fresh.with_endpoints(fresh.start, fresh.goal))
    assert calls == [1]


def test_every_safeguarded_path_is_within_eps_on_real_maps(model):
    for rel in ["mapf/maze-32-32-2.map", "dao/den312d.map"]:
        grid, problems = movingai(rel, n=25)
        sg = model.safeguarded(2)
        occ = problems[0].context["occupancy"]
        for p in problems:
            exact = bfs_distances(occ, p.start)[p.goal]
            r = learnheur.astar(grid, p, sg)
            assert exact <= r.cost <= 2 * exact


def test_bad_arguments_name_the_problem(model, tmp_path):
    with pytest.raises(ValueError, match="eps"):
        Safeguarded(model, 0.5)
    with pytest.raises(ValueError, match="factors"):
        Safeguarded(model, 2, factors=[1.2, 0])
    with pytest.raises(TypeError, match="LearnedHeuristic"):
        Safeguarded(learnheur.heuristics.AdmissibleHeuristic(), 2)
    for weights in ([1.0], [float("nan")], [0.9]):
        with pytest.raises(ValueError, match="weights"):
            Safeguarded(model, 2, weights=weights)
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    grid = learnheur.make("GridWorld-v0")
    with pytest.raises(ValueError, match="not a safeguard store"):
        Safeguarded(model, 2, store=bad).decision(grid, grid.sample_problem(np.random.default_rng(0)))


def test_with_inflation_shares_the_field(model):
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(5))
    b = model.with_inflation(1.4)
    a = model.field(grid, p)
    before = b.forward_passes
    assert np.array_equal(a, b.field(grid, p)) and b.inflation == 1.4
    assert b.forward_passes == before  # served from the field the first one computed
    with pytest.raises(ValueError, match="inflation"):
        model.with_inflation(0.0)


def test_a_field_on_its_base_falls_back_to_the_base_where_no_factor_pays():
    """A model clipped to its base (the obstacle-aware bound on the double integrator) offers that
    admissible bound as a candidate: where no factor keeps the cost budget, the map gets the base,
    not the weaker h_adm."""
    from learnheur.heuristics import LearnedHeuristic

    di = learnheur.make("DoubleIntegrator-v0", size=48, family="rooms", density=0.2)
    p = di.sample_problem(np.random.default_rng(0))
    h = LearnedHeuristic(pretrained.path("double-integrator-30"), inflation=1.0, clip="base")
    sg = Safeguarded(h, 2.0, factors=(4.0,), weights=(), goals=6, starts=3)
    d = sg.decision(di, p)
    assert d["tried"]["base"]["mean_cost"] == 1.0 and d["tried"]["4"]["mean_cost"] > 1.01
    assert d["factor"] is None and d["bound"] == "base" and d["expansion_ratio"] < 0.95
    assert d["choice"] == "base"
    assert sg.settings()["base_bound"] is True
    q = p
    a, b = learnheur.astar(di, q, sg), learnheur.astar(di, q, h.base_bound())
    assert (a.path, a.expanded, a.cost) == (b.path, b.expanded, b.cost)
    assert a.cost == learnheur.astar(di, q).cost  # admissible: optimal
    # a grid model clipped to h_adm offers no base: its stored decisions keep their settings
    assert "base_bound" not in Safeguarded(pretrained.load("gridworld-4"), 2.0, bound=None).settings()


class _Blind:
    """A stand-in for a learned model that knows nothing: 0 everywhere, which the clip raises to
    h_adm, so no factor can save a state."""

    name = "blind"

    def with_inflation(self, factor):
        return learnheur.heuristics.FunctionHeuristic(lambda state: 0.0)


def test_where_no_factor_pays_a_weighted_bound_can():
    """The trial also tries weighted A* on the admissible bound: on a map where the field saves
    nothing, a slightly weighted Manhattan still does, within its own weight of the optimum."""
    from learnheur.heuristics import WeightedHeuristic

    grid, problems = movingai("mapf/room-32-32-4.map", n=12)
    sg = Safeguarded(_Blind(), 2.0, weights=(1.05, 1.1, 1.2), bound=None)
    d = sg.decision(grid, problems[0])
    assert all(d["tried"][f"{f:g}"]["expansion_ratio"] == 1.0 for f in sg.factors)
    assert d["factor"] is None and d["bound"] == "h_adm" and d["weight"] in sg.weights
    assert d["choice"] == f"w{d['weight']:g}"
    assert d["expansion_ratio"] < 0.95 and d["mean_cost"] <= 1.01
    assert d["expansion_ratio"] == min(d["tried"][f"w{w:g}"]["expansion_ratio"] for w in sg.weights
                                       if d["tried"][f"w{w:g}"]["mean_cost"] <= 1.01)
    occ = problems[0].context["occupancy"]
    for q in problems:
        a, b = learnheur.astar(grid, q, sg), learnheur.astar(grid, q, WeightedHeuristic(d["weight"]))
        assert (a.path, a.expanded) == (b.path, b.expanded)
        exact = bfs_distances(occ, q.start)[q.goal]
        assert exact <= a.cost <= d["weight"] * exact
    assert sg.settings()["weights"] == list(sg.weights)
    # no weights: the old candidates only, and h_adm here; weights above eps are left out
    plain = Safeguarded(_Blind(), 2.0, weights=(), bound=None)
    assert plain.decision(grid, problems[0])["weight"] is None and "weights" not in plain.settings()
    assert Safeguarded(_Blind(), 1.08).weights == (1.05,)
    assert Safeguarded(_Blind(), 2.0, weights=(1.1, 3.0)).weights == (1.1,)


def test_trial_queries_are_drawn_as_the_domain_draws_its_endpoints():
    """The trial draws its queries with ``Domain.sample_state``: on a grid, uniformly over the free
    cells (the same draws as listing them and indexing); on the double integrator, free cells at
    rest, as ``sample_problem`` draws them, and connected."""
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(3))
    states = grid.enumerate_states(p)
    a, b = np.random.default_rng(9), np.random.default_rng(9)
    assert [grid.sample_state(p, a) for _ in range(20)] == [states[int(b.integers(len(states)))] for _ in range(20)]
    di = learnheur.make("DoubleIntegrator-v0", size=24, family="rooms", density=0.2)
    dp = di.sample_problem(np.random.default_rng(1))
    sg = Safeguarded(_Blind(), 2.0, goals=3, starts=2)
    queries = sg._queries(di, dp, map_sha256(di, dp))
    assert len(queries) == 6
    for q in queries:
        assert q.start[2:] == (0, 0) and q.goal[2:] == (0, 0) and di.connected(dp, q.start, q.goal)


def test_by_default_a_grid_map_gets_landmarks_to_build_on(model):
    """``bound="auto"``: on a reversible domain the trial builds on a landmark bound (a table per map),
    which is then the fallback where the field does not help; a directed domain keeps the model's
    own base. Every path stays within eps."""
    from learnheur.heuristics import DifferentialHeuristic
    from learnheur.heuristics.safeguard import DEFAULT_LANDMARKS

    grid, problems = movingai("mapf/maze-32-32-2.map", n=8)
    sg = Safeguarded(model, 2.0, goals=4, starts=2)
    assert sg.bound == "auto" and "auto" in sg.settings()["bound"]
    d = sg.decision(grid, problems[0])
    assert "base" in d["tried"] and d["tried"]["base"]["mean_cost"] == 1.0
    assert d["choice"] == "base" and d["expansion_ratio"] < 0.5  # a maze: landmarks see its corridors
    marks = DifferentialHeuristic(DEFAULT_LANDMARKS)
    occ = problems[0].context["occupancy"]
    for q in problems:
        a, b = learnheur.astar(grid, q, sg), learnheur.astar(grid, q, marks)
        assert (a.path, a.expanded) == (b.path, b.expanded)
        assert a.cost == bfs_distances(occ, q.start)[q.goal]
    di = learnheur.make("DoubleIntegrator-v0", size=16)
    assert sg._given(di) is None and sg._given(grid) is sg._given(grid)
    with pytest.raises(ValueError, match="bound must be"):
        Safeguarded(model, 2.0, bound="landmarks")

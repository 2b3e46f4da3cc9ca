"""Highway-v0: the driving lattice meets the domain contracts, its bound is admissible and consistent
against exact backward search, and every planned trajectory keeps clear of the traffic."""

from __future__ import annotations

import contextlib
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from learnheur_driving.highway import GOAL, min_steps

import learnheur
from learnheur.heuristics import ZeroHeuristic
from learnheur.search import best_first
from learnheur.testing import check_domain

SMALL = dict(goal_distance=30, horizon=12, max_speed=5, lanes=2)


def test_highway_meets_the_domain_contracts():
    check_domain(learnheur.make("Highway-v0", **SMALL), problems=3, max_states=20000)
    check_domain(learnheur.make("Highway-v0", comfort=0.5, density=1.5), problems=2, max_states=4000)


@pytest.mark.parametrize("v", range(0, 7))
def test_min_steps_is_the_relaxed_optimum(v):
    """Breadth-first search over (distance, speed) of the traffic-free 1-D problem."""
    vmax, amax, brake = 6, 2, 2
    for d in range(0, 40):
        frontier, n, best = {(0, v)}, 0, None
        while best is None:
            if any(x >= d for x, _ in frontier):
                best = n
                break
            frontier = {
                (x + w, w)
                for x, u in frontier
                for a in range(-brake, amax + 1)
                if 0 <= (w := u + a) <= vmax and w > 0
            }
            n += 1
            assert n < 100
        assert min_steps(d, v, vmax, amax) == best, (d, v)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    lanes=st.integers(1, 3),
    density=st.floats(0.0, 2.0),
    comfort=st.sampled_from([0.0, 0.3]),
)
def test_h_adm_is_admissible_and_consistent_against_exact_backward_search(seed, lanes, density, comfort):
    hw = learnheur.make(
        "Highway-v0", goal_distance=25, horizon=10, max_speed=5, lanes=lanes, density=density, comfort=comfort
    )
    p = hw.sample_problem(np.random.default_rng(seed))
    exact = best_first(hw, p, ZeroHeuristic(), direction="backward", prolong=math.inf).g  # cost-to-go of all
    for s in list(exact)[:3000]:
        h = hw.lower_bound(p, s, GOAL)
        assert h <= exact[s] + 1e-9, (s, h, exact[s])
        for s2, c in hw.successors(p, s):
            assert h <= c + hw.lower_bound(p, s2, GOAL) + 1e-9
    a = learnheur.astar(hw, p)
    assert a.cost == pytest.approx(exact[p.start])
    assert a.cost == pytest.approx(learnheur.astar(hw, p, ZeroHeuristic()).cost)


def test_a_planned_trajectory_keeps_clear_of_every_vehicle():
    hw = learnheur.make("Highway-v0", density=1.5)
    for seed in range(5):
        p = hw.sample_problem(np.random.default_rng(seed))
        occ = p.context["occupancy"]
        path = learnheur.astar(hw, p).path
        assert path[0] == p.start and path[-1] == GOAL
        for (t, s, lane, _v), nxt in zip(path[:-1], path[1:]):
            rear = max(0, s - hw.ego_length + 1)
            s2 = nxt[1] if nxt != GOAL else hw.goal_distance  # the last move reaches at least the region
            lanes = {lane} if nxt == GOAL else {lane, nxt[2]}
            for ln in lanes:  # an independent check: the swept cells at both ends of every move
                assert (
                    not occ[t, ln, rear : s2 + 1].any()
                    and not occ[min(t + 1, hw.horizon - 1), ln, rear : s2 + 1].any()
                )


def test_cost_is_arrival_time_and_astar_beats_dijkstra():
    hw = learnheur.make("Highway-v0")
    p = hw.sample_problem(np.random.default_rng(11))
    a, d = learnheur.astar(hw, p), learnheur.astar(hw, p, ZeroHeuristic())
    assert a.cost == len(a.path) - 1 == d.cost and a.expanded < d.expanded


def test_bad_inputs_name_the_problem():
    hw = learnheur.make("Highway-v0", **SMALL)
    with pytest.raises(ValueError, match="3-D bool array"):
        hw.problem(np.zeros((12, 2)), (0, 0, 0, 0))
    with pytest.raises(ValueError, match="needs \\(12, 2, >= 36\\)"):
        hw.problem(np.zeros((12, 3, 36), bool), (0, 0, 0, 0))
    occ = np.zeros((12, 2, 36), bool)
    occ[0, 1, 3:6] = True
    with pytest.raises(ValueError, match="overlaps traffic"):
        hw.problem(occ, (0, 4, 1, 2))
    with pytest.raises(ValueError, match="outside the lattice"):
        hw.problem(occ, (0, 4, 2, 2))
    with pytest.raises(ValueError, match="max_speed"):
        learnheur.make("Highway-v0", max_speed=0)
    with pytest.raises(ValueError, match="traffic_speed"):
        learnheur.make("Highway-v0", traffic_speed=(5, 2))
    with pytest.raises(ValueError, match="too dense"):
        learnheur.make("Highway-v0", density=40.0, margin=3, max_resample=3).sample_problem(
            np.random.default_rng(0)
        )


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    lanes=st.integers(1, 3),
    direction=st.sampled_from(["forward", "backward"]),
    weight=st.sampled_from([1.0, 1.5]),
    comfort=st.sampled_from([0.0, 0.4]),
)
def test_compiled_engine_equals_python_on_the_lattice(seed, lanes, direction, weight, comfort):
    from learnheur.search import compiled

    if not compiled.available():
        pytest.skip("numba is not installed")
    hw = learnheur.make("Highway-v0", goal_distance=40, horizon=15, max_speed=6, lanes=lanes, comfort=comfort)
    p = hw.sample_problem(np.random.default_rng(seed))
    a = best_first(hw, p, direction=direction, weight=weight, engine="python")
    b = best_first(hw, p, direction=direction, weight=weight, engine="compiled")
    assert b.engine == "compiled"
    assert (a.path, a.cost, a.expanded, a.generated, a.reopened) == (
        b.path,
        b.cost,
        b.expanded,
        b.generated,
        b.reopened,
    )
    assert list(a.closed) == list(b.closed) and [a.g[k] for k in a.closed] == [b.g[k] for k in b.closed]


def _region_problem(hw, seed: int):
    """A sampled problem's traffic with a random goal region: a stretch of some lanes, an arrival
    window in time and in speed (as a CommonRoad planning problem gives)."""
    rng = np.random.default_rng(seed)
    base = hw.sample_problem(rng)
    cells = np.zeros((hw.lanes, hw.road), dtype=bool)
    lo = int(rng.integers(hw.goal_distance // 2, hw.road - 2))
    hi = int(rng.integers(lo, hw.road))
    lanes = rng.random(hw.lanes) < 0.6
    lanes[rng.integers(hw.lanes)] = True
    cells[np.ix_(lanes, np.arange(lo, hi + 1))] = True
    t_lo = int(rng.integers(1, hw.horizon))
    t_hi = int(rng.integers(t_lo, hw.horizon))
    v_lo = int(rng.integers(0, hw.max_speed + 1))
    v_hi = int(rng.integers(v_lo, hw.max_speed + 1))
    window = np.array([t_lo, t_hi, v_lo, v_hi])
    return hw.problem(base.context["occupancy"], base.start, goal_cells=cells, goal_window=window)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), lanes=st.integers(1, 3), engine=st.sampled_from(["python", "compiled"]))
def test_a_goal_region_with_windows_keeps_the_bound_admissible_and_consistent(seed, lanes, engine):
    """Against exact backward Dijkstra from the region; every arrival lies in the region's cells,
    time window and speed window; A* finds the exact optimum or proves there is none."""
    hw = learnheur.make("Highway-v0", goal_distance=25, horizon=12, max_speed=5, lanes=lanes, density=1.0)
    p = _region_problem(hw, seed)
    exact = best_first(hw, p, ZeroHeuristic(), direction="backward", prolong=math.inf, engine=engine).g
    cells = p.context["goal_cells"]
    t_lo, t_hi, v_lo, v_hi = p.context["goal_window"]
    for s in list(exact)[:3000]:
        h = hw.lower_bound(p, s, GOAL)
        assert h <= exact[s] + 1e-9, (s, h, exact[s])
        for s2, c in hw.successors(p, s):
            assert h <= c + hw.lower_bound(p, s2, GOAL) + 1e-9
    a = learnheur.astar(hw, p, engine=engine)
    assert a.found == (p.start in exact)
    if a.found:
        assert a.cost == pytest.approx(exact[p.start])
        assert t_lo <= a.cost <= t_hi  # the cost is the arrival time step
        (t, s, lane, v) = a.path[-2]
        arrivals = [
            (t + 1, s + v + acc, lane + dl, v + acc)
            for acc in range(-hw.max_brake, hw.max_accel + 1)
            for dl in (-1, 0, 1)
            if 0 <= v + acc <= hw.max_speed and 0 <= lane + dl < lanes
        ]
        assert any(cells[l2, s2] and t_lo <= t2 <= t_hi and v_lo <= v2 <= v_hi for t2, s2, l2, v2 in arrivals)


def test_bad_goal_regions_name_the_problem():
    hw = learnheur.make("Highway-v0", **SMALL)
    occ = np.zeros((12, 2, 36), bool)
    with pytest.raises(ValueError, match="goal_cells must be a bool array"):
        hw.problem(occ, (0, 0, 0, 0), goal_cells=np.ones((3, 36), bool))
    with pytest.raises(ValueError, match="the goal region is empty"):
        hw.problem(occ, (0, 0, 0, 0), goal_cells=np.zeros((2, 36), bool))
    with pytest.raises(ValueError, match="goal_window .* is empty"):
        hw.problem(occ, (0, 0, 0, 0), goal_window=[5, 3, 0, 1])
    with pytest.raises(ValueError, match="four ints"):
        hw.problem(occ, (0, 0, 0, 0), goal_window=[1.5, 3])


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31), lanes=st.integers(2, 3))
def test_the_mirror_symmetry_holds_for_the_exact_cost_to_go(seed, lanes):
    """Reversing the lanes of a problem mirrors its exact cost-to-go field, and mirror_fields maps
    the field of labels (and the bound) of one onto the other's: what mirror augmentation trains on."""
    hw = learnheur.make("Highway-v0", goal_distance=25, horizon=10, max_speed=5, lanes=lanes)
    p = _region_problem(hw, seed)
    ctx = {k: np.asarray(v)[None] for k, v in p.context.items()}
    m = {k: v[0] for k, v in hw.mirror_context(ctx).items()}
    t, s, lane, v = p.start
    q = hw.problem(
        m["occupancy"], (t, s, lanes - 1 - lane, v), goal_cells=m["goal_cells"], goal_window=m["goal_window"]
    )

    def field(problem):
        g = best_first(hw, problem, ZeroHeuristic(), direction="backward", prolong=math.inf).g
        out = np.full((1, lanes * (hw.max_speed + 1), hw.horizon, hw.goal_distance), -1.0)
        states = [x for x in g if x != GOAL]
        if states:
            slot, r, c = hw.field_index(hw.states_to_array(states))
            out[0, slot, r, c] = [g[x] for x in states]
        return out

    assert np.array_equal(field(q), hw.mirror_fields(field(p), "field"))
    x = hw.encode_fields(ctx, hw.states_to_array([GOAL]))
    assert np.array_equal(hw.mirror_fields(hw.mirror_fields(x, "input"), "input"), x)


def test_check_domain_catches_a_false_mirror_claim():
    from learnheur_driving.highway import Highway

    from learnheur.testing import DomainCheckError

    class Broken(Highway):
        def mirror_fields(self, images, kind):
            return images  # claims the symmetry, maps nothing

    with pytest.raises(DomainCheckError, match="mirror"):
        check_domain(Broken(goal_distance=25, horizon=10, max_speed=5, lanes=3, density=1.5), problems=2)


def test_random_goal_regions_meet_the_domain_contracts():
    hw = learnheur.make("Highway-v0", goal_distance=30, horizon=12, max_speed=5, lanes=2, goals="random")
    check_domain(hw, problems=3, max_states=20000)
    windows = {tuple(hw.sample_problem(np.random.default_rng(s)).context["goal_window"]) for s in range(6)}
    assert len(windows) > 1  # drawn, not fixed
    with pytest.raises(ValueError, match="goals must be"):
        learnheur.make("Highway-v0", goals="somewhere")
    with pytest.raises(ValueError, match="vehicle_length"):
        learnheur.make("Highway-v0", vehicle_length=(3, 2))


def test_a_learned_field_trains_and_stays_within_eps(tmp_path):
    """The whole pipeline on the lattice: PHS data (with the absorbing GOAL outside the field), the
    default map-shaped model with mirror augmentation, and the clipped heuristic's eps bound."""
    pytest.importorskip("torch")
    from learnheur.data.generation import generate
    from learnheur.explore import BackwardPHS
    from learnheur.heuristics import BoundedHeuristic, LearnedHeuristic
    from learnheur.models.training import TrainConfig, train

    hw = learnheur.make("Highway-v0", goal_distance=30, horizon=12, max_speed=5, lanes=2, density=1.5)
    generate(hw, BackwardPHS(4.25), scenarios=12, seed=1, out=tmp_path / "d", workers=1, progress=False)
    summary = train(
        tmp_path / "d", tmp_path / "r", TrainConfig(steps=4, batch_size=4, calibrate=False), progress=False
    )
    assert summary["model"] == "field-unet"
    assert summary["config"]["augment"] is True  # the mirror, by default
    h = BoundedHeuristic(LearnedHeuristic(str(tmp_path / "r")), 2.0)
    for seed in range(5):
        p = hw.sample_problem(np.random.default_rng(100 + seed))
        opt = learnheur.astar(hw, p).cost
        got = learnheur.astar(hw, p, h)
        assert opt <= got.cost <= 2.0 * opt + 1e-9
    # the compiled engine's table (positions made once per graph) is the field at every node, GOAL 0
    learned = LearnedHeuristic(str(tmp_path / "r"))
    graph = hw.array_graph(p)
    states = [graph.state_of(v) for v in range(len(graph.indptr) - 1)]
    table = learned.array_form(hw, p, graph).values(graph.coords)
    np.testing.assert_array_equal(table, learned.predict(hw, p, states))
    assert table[graph.node_of(GOAL)] == 0.0
    # the field's base is h_adm in whole steps: the h_adm clip runs in the field's layout (one pass,
    # read at node positions) and equals the clip node by node, GOAL included
    from learnheur.heuristics import AdmissibleHeuristic
    from learnheur.search.compiled import INDEXED

    lo = AdmissibleHeuristic().array_form(hw, p, graph).values(graph.coords)
    np.testing.assert_array_equal(learned.base_bound().array_form(hw, p, graph).values(graph.coords), lo)
    for factor in (1.0, 1.5):
        inflated = learned.with_inflation(factor)
        form = BoundedHeuristic(inflated, 2.0).array_form(hw, p, graph)
        assert form.kind == INDEXED
        expect = np.minimum(np.maximum(table * factor, lo), 2.0 * lo)
        np.testing.assert_array_equal(form.values(graph.coords), expect)
        np.testing.assert_array_equal(BoundedHeuristic(inflated, 2.0).bind(hw, p)(states), expect)


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    lanes=st.integers(1, 3),
    substeps=st.sampled_from([None, 2]),
    goals=st.sampled_from(["end", "random"]),
)
def test_the_any_lane_bound_is_admissible_and_consistent(seed, lanes, substeps, goals):
    """Against exact backward Dijkstra; never below h_adm; both engines agree with it."""
    from learnheur_driving.bounds import AnyLaneBound

    hw = learnheur.make(
        "Highway-v0",
        goal_distance=25,
        horizon=12,
        max_speed=5,
        lanes=lanes,
        density=1.5,
        substeps=substeps,
        goals=goals,
    )
    p = hw.sample_problem(np.random.default_rng(seed))
    exact = best_first(hw, p, ZeroHeuristic(), direction="backward", prolong=math.inf).g
    bound = AnyLaneBound().bind(hw, p)
    for s in list(exact)[:2000]:
        h = bound([s])[0]
        assert hw.lower_bound(p, s, GOAL) - 1e-9 <= h <= exact[s] + 1e-9, (s, h, exact[s])
        for s2, c in hw.successors(p, s):
            assert h <= c + bound([s2])[0] + 1e-9
    a = learnheur.astar(hw, p, AnyLaneBound(), engine="python")
    b = learnheur.astar(hw, p, AnyLaneBound(), engine="compiled")
    assert (a.cost, a.expanded) == (b.cost, b.expanded) and a.cost == pytest.approx(exact[p.start])


@contextlib.contextmanager
def numpy_only(module, *kernels):
    """``module``'s compiled ``kernels`` set to ``None`` (its numpy paths) inside the block."""
    kept = [getattr(module, k) for k in kernels]
    try:
        for k in kernels:
            setattr(module, k, None)
        yield
    finally:
        for k, v in zip(kernels, kept):
            setattr(module, k, v)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    lanes=st.integers(1, 4),
    goals=st.sampled_from(["end", "random"]),
    density=st.sampled_from([0.5, 1.5, 3.0]),
    max_brake=st.integers(1, 3),
    substeps=st.sampled_from([None, None, 1, 3]),
    min_lc=st.integers(1, 3),
    comfort=st.sampled_from([0.0, 0.25]),
)
def test_the_compiled_lattice_and_any_lane_table_are_the_numpy_ones(
    seed, lanes, goals, density, max_brake, substeps, min_lc, comfort
):
    """Every node, move, target and cost of both directions' graphs, and the any-lane table,
    compiled and in numpy."""
    import learnheur_driving.bounds as bounds
    import learnheur_driving.highway as highway

    if highway._edges_numba is None or bounds._any_lane_numba is None:
        pytest.skip("numba is not installed")
    hw = learnheur.make(
        "Highway-v0", goal_distance=30, horizon=14, max_speed=6, lanes=lanes, density=density,
        goals=goals, max_brake=max_brake, substeps=substeps, min_lane_change_speed=min_lc, comfort=comfort,
    )  # fmt: skip
    p = hw.sample_problem(np.random.default_rng(seed))

    def made():
        p.cache.clear()
        edges = [np.asarray(x) for x in hw._edges(p)]
        graphs = [hw.array_graph(p, direction=d) for d in ("forward", "backward")]
        return edges, graphs, bounds.any_lane_table(hw, p)

    fast, graphs, table = made()
    index = hw.field_index(graphs[0].coords)
    with (
        numpy_only(highway, "_edges_numba", "_csr_numba", "_field_index_numba"),
        numpy_only(bounds, "_any_lane_numba"),
    ):
        slow, slow_graphs, slow_table = made()
        slow_index = hw.field_index(graphs[0].coords)
    for a, b in zip(index, slow_index):
        np.testing.assert_array_equal(a, b)
    # the per-node tables read at each node's state
    nodes = np.random.default_rng(seed).choice(len(graphs[0].indptr) - 1, size=40)
    states = [graphs[0].state_of(int(i)) for i in nodes]
    forward = hw.lower_bound_array(p, GOAL).table
    backward = hw.lower_bound_array(p, p.start, direction="backward").table
    for i, x in zip(nodes, states):
        assert forward[i] == hw.lower_bound(p, x, GOAL) and backward[i] == hw.lower_bound(p, p.start, x)
    assert forward[-1] == 0.0 and backward[-1] == hw.lower_bound(p, p.start, GOAL)
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a, b)
    assert (fast[3][fast[2]] >= 0).all()  # every valid move ends at a node (or GOAL)
    for g, h in zip(graphs, slow_graphs):
        for name in ("indptr", "indices", "costs", "coords"):
            np.testing.assert_array_equal(getattr(g, name), getattr(h, name))
    np.testing.assert_array_equal(table, slow_table)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    lanes=st.integers(1, 3),
    goals=st.sampled_from(["end", "random"]),
    density=st.sampled_from([1.0, 3.0]),
    substeps=st.sampled_from([None, 2]),
)
def test_the_compiled_reachability_test_is_a_stars_answer(seed, lanes, goals, density, substeps):
    """The sampler's test (without the lattice) answers as A* does, from starts that reach the region
    and starts that do not (dense traffic, late starts)."""
    import learnheur_driving.highway as highway

    if highway._reaches_numba is None:
        pytest.skip("numba is not installed")
    hw = learnheur.make(
        "Highway-v0", goal_distance=30, horizon=12, max_speed=6, lanes=lanes, density=density, goals=goals,
        substeps=substeps,
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    p = hw.sample_problem(rng)
    starts = [p.start, (hw.horizon - 1, 0, 0, 0)]
    while len(starts) < 12:
        x = (
            int(rng.integers(hw.horizon)),
            int(rng.integers(hw.goal_distance)),
            int(rng.integers(lanes)),
            int(rng.integers(7)),
        )
        if hw._footprint_free(p, x):
            starts.append(x)
    answers = []
    for x in starts:
        q = p.with_endpoints(x, GOAL)
        answers.append(hw._reaches(q))
        assert answers[-1] == learnheur.astar(hw, q).found, x
    assert answers[0] and not answers[1]


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    lanes=st.integers(1, 4),
    margin=st.integers(0, 3),
    density=st.sampled_from([0.3, 1.0, 3.0]),
)
def test_the_traffic_grid_covers_each_footprint_and_nothing_else(seed, lanes, margin, density):
    from learnheur_driving.traffic import occupancy, random_traffic

    road, horizon = 60, 15
    vehicles = random_traffic(
        np.random.default_rng(seed), lanes=lanes, road=road, horizon=horizon, density=density,
        speed=(0, 6), slowdown=0.3, lane_change=0.5, length=(2, 4),
    )  # fmt: skip
    want = np.zeros((horizon, lanes, road), dtype=bool)
    for veh in vehicles:  # each footprint, cell by cell
        for t in range(horizon):
            for x in range(int(veh.front[t]) - veh.length + 1 - margin, int(veh.front[t]) + margin + 1):
                if 0 <= x < road:
                    want[t, veh.lane[t], x] = want[t, veh.lane_to[t], x] = True
    got = occupancy(vehicles, lanes=lanes, road=road, horizon=horizon, margin=margin)
    np.testing.assert_array_equal(got, want)
    assert not occupancy([], lanes=lanes, road=road, horizon=horizon, margin=margin).any()
    if vehicles:
        with pytest.raises(ValueError, match="fewer than horizon"):
            occupancy(vehicles, lanes=lanes, road=road, horizon=horizon + 1, margin=margin)


def test_a_field_on_the_any_lane_bound_trains_from_the_same_data(tmp_path):
    """``domain_params`` changes what the field builds on without new data; the run then refuses a
    domain with the other base, naming it."""
    pytest.importorskip("torch")
    from learnheur.data.generation import generate
    from learnheur.explore import BackwardPHS
    from learnheur.heuristics import BoundedHeuristic, LearnedHeuristic
    from learnheur.models.checkpoint import CheckpointError
    from learnheur.models.training import TrainConfig, train

    kw = dict(goal_distance=30, horizon=12, max_speed=5, lanes=2, density=1.5)
    hw = learnheur.make("Highway-v0", **kw)
    generate(hw, BackwardPHS(4.25), scenarios=8, seed=2, out=tmp_path / "d", workers=1, progress=False)
    config = TrainConfig(steps=3, batch_size=4, calibrate=False, domain_params={"field_base": "any-lane"})
    train(tmp_path / "d", tmp_path / "r", config, progress=False)
    model = LearnedHeuristic(str(tmp_path / "r"))
    assert model.metadata["encoder"]["base"] == "any-lane"
    p = hw.sample_problem(np.random.default_rng(5))
    with pytest.raises(CheckpointError, match="encoder base 'any-lane' vs 'h_adm'"):
        learnheur.astar(hw, p, BoundedHeuristic(model, 2.0))
    on_base = learnheur.make("Highway-v0", **kw, field_base="any-lane")
    opt = learnheur.astar(hw, p).cost
    assert opt <= learnheur.astar(on_base, p, BoundedHeuristic(model, 2.0)).cost <= 2 * opt + 1e-9


def test_a_state_is_refused_as_the_goal():
    """Highway-v0's bounds measure the time to the goal region: a single state as the goal would make
    them over-estimate, so it is refused, naming the region."""
    hw = learnheur.make("Highway-v0", **SMALL)
    p = hw.sample_problem(np.random.default_rng(0))
    with pytest.raises(ValueError, match="goal must be GOAL"):
        hw.validate_state(p, p.start, role="goal")


def test_the_lattice_benchmark_reports_every_size(tmp_path):
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_highway_lattice

    bench_highway_lattice.main(
        ["--sizes", "20x8,30x10", "--problems", "2", "--repeat", "1", "--out", str(tmp_path)]
    )
    rows = json.loads((tmp_path / "highway_lattice.json").read_text())["rows"]
    assert [r["road"] for r in rows] == ["20 x 8", "30 x 10"]
    for r in rows:
        assert r["nodes_mean"] > 0 and r["edges_mean"] > 0
        assert min(r["sample_s_per_problem"], r["forward_graph_ms"], r["backward_graph_ms"]) > 0
    assert "| 30 x 10 |" in (tmp_path / "highway_lattice.md").read_text()


def test_domains_that_differ_only_in_the_field_base_share_a_problems_lattice():
    # field_base shapes the learned field's inputs, not the lattice: the same cached graph, the same
    # plans; any other parameter keys a lattice of its own
    hw = learnheur.make("Highway-v0", **SMALL)
    other = learnheur.make("Highway-v0", **{**SMALL, "field_base": "any-lane"})
    costly = learnheur.make("Highway-v0", **{**SMALL, "comfort": 0.5})
    p = hw.sample_problem(np.random.default_rng(3))
    for direction in ("forward", "backward"):
        assert other.array_graph(p, direction=direction) is hw.array_graph(p, direction=direction)
        assert costly.array_graph(p, direction=direction) is not hw.array_graph(p, direction=direction)
    a, b = learnheur.astar(hw, p), learnheur.astar(other, p)
    assert (a.path, a.cost, a.expanded) == (b.path, b.cost, b.expanded)
    assert learnheur.astar(costly, p).cost >= a.cost


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31), lanes=st.integers(1, 3))
def test_the_one_pass_field_positions_are_field_index_combined(seed, lanes):
    # Highway's own pass over the states against the default on field_index, GOAL in the outside slot
    from learnheur.domain import Domain

    hw = learnheur.make("Highway-v0", lanes=lanes)
    p = hw.sample_problem(np.random.default_rng(seed))
    coords = hw.array_graph(p).coords
    shape = (lanes * (hw.max_speed + 1), hw.horizon, hw.goal_distance)
    pos = hw.field_positions(coords, shape)
    np.testing.assert_array_equal(pos, Domain.field_positions(hw, coords, shape))
    assert pos[-1] == np.prod(shape)  # GOAL, the last node
    assert pos[:-1].max() < np.prod(shape)


def test_the_highway_benchmark_reports_every_row_within_the_bound(tmp_path):
    # one problem held at a time; every cost checked against Dijkstra's inside the benchmark
    pytest.importorskip("torch")
    import sys
    from pathlib import Path

    from learnheur.data.generation import generate
    from learnheur.explore import BackwardPHS
    from learnheur.models.training import TrainConfig, train

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import highway_benchmark

    hw = learnheur.make("Highway-v0", goal_distance=30, horizon=12)
    generate(hw, BackwardPHS(4.25), scenarios=8, seed=1, out=tmp_path / "d", workers=1, progress=False)
    train(tmp_path / "d", tmp_path / "r", TrainConfig(steps=2, batch_size=4, calibrate=False), progress=False)
    args = ["--checkpoint", str(tmp_path / "r"), "--problems", "3", "--seed", "5", "--goal-distance", "30"]
    highway_benchmark.main(
        args + ["--horizon", "12", "--long", "1", "--out", str(tmp_path), "--out-name", "hw"]
    )
    rows = {r["heuristic"]: r for r in json.loads((tmp_path / "hw.json").read_text())["rows"]}
    assert {"dijkstra", "h_adm", "oracle (clipped, backward search included)", "learned r x1"} <= set(rows)
    assert rows["dijkstra"]["cost_max"] == 1.0 and rows["h_adm"]["expanded_vs_h_adm"] == 1.0
    for r in rows.values():
        assert len(r["per_problem"]["seconds"]) == 3 and 1.0 <= r["cost_mean"] <= r["cost_max"] <= 2.0 + 1e-9
    assert "Problems where h_adm expands 1 states or more: 3 of 3" in (tmp_path / "hw.md").read_text()

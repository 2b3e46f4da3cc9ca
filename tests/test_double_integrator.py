"""DoubleIntegrator-v0: swept collisions, inverse dynamics, the minimum-time bound, both engines, learning."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import learnheur
from learnheur.heuristics.base import AdmissibleHeuristic, ZeroHeuristic
from learnheur.search.astar import best_first
from learnheur.testing import check_domain
from learnheur_kinodynamic import DoubleIntegrator
from learnheur_kinodynamic.double_integrator import swept_offsets


def _touched_by_sampling(dr: int, dc: int, n: int = 120) -> set[tuple[int, int]]:
    """Independent reference: cells whose closed square holds a point ``t * (dr, dc)``, ``t = k / n``.

    Corner and edge contacts happen at ``t`` with denominators dividing ``2 * |d| <= 6``, all of which
    divide 120, so this sampling finds every touched cell exactly.
    """
    cells = set()
    for k in range(n + 1):
        t = Fraction(k, n)
        x, y = t * dr, t * dc
        rows = {math.floor(x + Fraction(1, 2))} | (
            {int(x - Fraction(1, 2))} if (x + Fraction(1, 2)).denominator == 1 else set()
        )
        cols = {math.floor(y + Fraction(1, 2))} | (
            {int(y - Fraction(1, 2))} if (y + Fraction(1, 2)).denominator == 1 else set()
        )
        cells |= {(r, c) for r in rows for c in cols}
    return cells


@pytest.mark.parametrize("dr", range(-3, 4))
@pytest.mark.parametrize("dc", range(-3, 4))
def test_swept_cells_match_a_sampled_reference(dr, dc):
    assert set(swept_offsets(dr, dc)) == _touched_by_sampling(dr, dc)


def test_motions_never_pass_a_blocked_cell_or_corner():
    di = DoubleIntegrator(size=(3, 5))
    occ = np.zeros((3, 5), bool)
    occ[0, 1] = True
    p = di.problem(occ, (0, 0), (2, 4))
    succ = {s for s, _ in di.successors(p, (0, 0, 0, 0))}
    assert (1, 1, 1, 1) not in succ  # the diagonal would touch the blocked corner cell (0, 1)
    assert (1, 0, 1, 0) in succ
    fast = {s for s, _ in di.successors(p, (0, 0, 0, 1))}
    assert (0, 2, 0, 2) not in fast  # at speed 2 the segment crosses (0, 1)
    assert di.predecessors(p, (0, 2, 0, 2)) == []  # and nothing arrives through it either


def test_dynamics_are_not_reversible_and_predecessors_are_the_inverse():
    di = DoubleIntegrator(size=8)
    p = di.problem(np.zeros((8, 8), bool), (3, 3), (7, 7))
    s = (3, 3, 1, 0)
    succ = dict(di.successors(p, s))
    pred = dict(di.predecessors(p, s))
    assert set(succ) != set(pred)
    assert all(t[:2] == (2, 3) for t in pred)  # the previous position is p - v
    for t, c in succ.items():
        assert (s, c) in list(di.predecessors(p, t))


@pytest.mark.parametrize(
    "params",
    [{}, {"max_speed": 3}, {"max_accel": 2, "density": 0.1}, {"effort_weight": 0.5, "size": [12, 20]}],
)
def test_check_domain_passes(params):
    check_domain(learnheur.make("DoubleIntegrator-v0", **params), problems=3, max_states=2000)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.35),
    max_speed=st.integers(1, 3),
    max_accel=st.integers(1, 2),
)
def test_lower_bound_never_exceeds_the_exact_cost(seed, density, max_speed, max_accel):
    di = DoubleIntegrator(size=7, density=density, max_speed=max_speed, max_accel=max_accel)
    p = di.sample_problem(np.random.default_rng(seed))
    exact = best_first(di, p, ZeroHeuristic(), direction="backward", prolong=math.inf)
    to_goal = di.lower_bound_to(p, p.goal)
    for k, g in exact.g.items():
        assert to_goal(exact.states[k]) <= g + 1e-9
    # consistency over every explored transition, forward and backward
    from_start = di.lower_bound_from(p, p.start)
    for s in list(exact.states.values())[:300]:
        for t, c in di.successors(p, s):
            assert to_goal(s) <= c + to_goal(t) + 1e-9
        for t, c in di.predecessors(p, s):
            assert from_start(s) <= from_start(t) + c + 1e-9


def test_bound_is_exact_between_rest_states_on_an_empty_map_and_beats_plain_distance():
    di = DoubleIntegrator(size=11, max_speed=2)
    p = di.problem(np.zeros((11, 11), bool), (0, 0), (5, 5))
    exact = best_first(di, p, ZeroHeuristic(), direction="backward", prolong=math.inf)
    to_goal = di.lower_bound_to(p, p.goal)
    rest = {s: g for s, g in ((exact.states[k], g) for k, g in exact.g.items()) if s[2:] == (0, 0)}
    assert len(rest) == 121
    assert all(to_goal(s) == g for s, g in rest.items())
    distance_over_speed = max(5, 5) / di.max_speed
    assert to_goal(p.start) > distance_over_speed


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_compiled_engine_matches_the_python_engine(direction):
    pytest.importorskip("numba")
    di = learnheur.make("DoubleIntegrator-v0")
    for i in range(4):
        p = di.sample_problem(np.random.default_rng([7, i]))
        for h in (AdmissibleHeuristic(), ZeroHeuristic()):
            py = best_first(di, p, h, direction=direction, prolong=2.0, engine="python")
            cc = best_first(di, p, h, direction=direction, prolong=2.0, engine="compiled")
            assert cc.engine == "compiled"
            assert (cc.cost, cc.expanded, cc.path) == (py.cost, py.expanded, py.path)
            assert cc.g == py.g


def test_bounds_array_matches_lower_bound():
    di = learnheur.make("DoubleIntegrator-v0", size=9)
    p = di.sample_problem(np.random.default_rng(2))
    states = di.enumerate_states(p)
    arr = np.asarray(states)
    fwd = di.bounds_array(arr, p.goal, direction="forward")
    bwd = di.bounds_array(arr, p.start, direction="backward")
    assert fwd.tolist() == [di.lower_bound(p, s, p.goal) for s in states]
    assert bwd.tolist() == [di.lower_bound(p, p.start, s) for s in states]


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10**6), density=st.sampled_from([0.2, 0.45]), max_speed=st.integers(1, 4))
def test_field_inputs_are_the_maximum_of_the_two_bounds(seed, density, max_speed):
    """``field_inputs`` builds the base map by map, per speed; against the plain composition of
    ``h_adm`` and the obstacle bound per slot (``h_adm`` alone where the goal is unreachable)."""
    from learnheur_kinodynamic.bounds import king_distance

    di = learnheur.make("DoubleIntegrator-v0", size=12, density=density, max_speed=max_speed)
    rng = np.random.default_rng(seed)
    problems = [di.sample_problem(rng) for _ in range(3)]
    ctx = {"occupancy": np.stack([p.context["occupancy"] for p in problems])}
    goal = di.states_to_array([p.goal for p in problems])
    x, base = di.field_inputs(ctx, goal)
    lower = di.lower_bound_fields(ctx, goal)
    speeds = np.abs(np.asarray(di._velocities)).max(axis=1)
    for i, p in enumerate(problems):
        d8 = king_distance(p.context["occupancy"], p.goal[:2])
        table = di.stopping_table(int(d8.max()))
        for k, s in enumerate(speeds):
            ob = np.where(d8 >= 0, table[np.maximum(d8, 0), s], np.inf)
            want = np.where(np.isfinite(ob), np.maximum(lower[i, k], ob), lower[i, k])
            np.testing.assert_array_equal(base[i, k], want.astype(np.float32))
            np.testing.assert_array_equal(di._obstacle_bound_images(ctx, goal)[i, k], ob.astype(np.float32))
    np.testing.assert_array_equal(x, di.encode_fields(ctx, goal))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10**6), max_speed=st.integers(1, 4), rows=st.integers(6, 14), cols=st.integers(6, 14))
def test_lower_bound_tables_are_the_bound_at_every_node(seed, max_speed, rows, cols):
    """``lower_bound_array`` gathers per-axis tables at positions made once per graph; against
    ``bounds_array`` (checked against ``lower_bound`` above) in both directions."""
    di = learnheur.make("DoubleIntegrator-v0", size=(rows, cols), density=0.25, max_speed=max_speed)
    p = di.sample_problem(np.random.default_rng(seed))
    for direction, other in (("forward", p.goal), ("backward", p.start)):
        coords = di.array_graph(p, direction=direction).coords
        for _ in range(2):  # the second time from the positions kept with the graph
            table = di.lower_bound_array(p, other, direction=direction).table
            np.testing.assert_array_equal(table, di.bounds_array(coords, other, direction=direction))


def test_a_learned_fields_table_is_its_value_at_every_node():
    from learnheur import pretrained

    di = learnheur.make("DoubleIntegrator-v0")
    h = pretrained.load("double-integrator-30", inflation=1.3)
    p = di.sample_problem(np.random.default_rng(3))
    graph = di.array_graph(p)
    states = [graph.state_of(v) for v in range(len(graph.indptr) - 1)]
    np.testing.assert_array_equal(h.array_form(di, p, graph).values(graph.coords), h.predict(di, p, states))


def test_encoder_gives_map_position_goal_and_velocity():
    di = learnheur.make("DoubleIntegrator-v0")
    p = di.sample_problem(np.random.default_rng(0))
    s = (p.start[0], p.start[1], 2, -1)
    x = di.encode(p, [s])
    assert x.shape == (1, 5, 30, 30) and x.dtype == np.float32
    assert np.array_equal(x[0, 0], p.context["occupancy"])
    assert x[0, 1].sum() == 1 and x[0, 1, s[0], s[1]] == 1
    assert x[0, 2, p.goal[0], p.goal[1]] == 1
    assert np.all(x[0, 3] == 1.0) and np.all(x[0, 4] == -0.5)
    rows = di.encode_arrays(
        {"occupancy": p.context["occupancy"][None]}, np.asarray([p.goal]), np.asarray([s])
    )
    assert np.array_equal(rows, x)


def test_bad_input_is_named():
    di = DoubleIntegrator(size=5)
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    with pytest.raises(ValueError, match="blocked"):
        di.problem(occ, (2, 2), (0, 0))
    with pytest.raises(ValueError, match="faster than max_speed"):
        di.problem(occ, (0, 0, 3, 0), (4, 4))
    with pytest.raises(ValueError, match="this domain is 5x5"):
        di.problem(np.zeros((6, 6), bool), (0, 0), (1, 1))
    with pytest.raises(ValueError, match="max_speed"):
        DoubleIntegrator(max_speed=0)


def test_learning_pipeline_runs_unchanged(tmp_path, capsys):
    """generate -> train -> evaluate on the 4-D domain through the same CLI the grid world uses."""
    pytest.importorskip("torch")
    import json

    from learnheur.cli import main

    dom = ["--domain", "DoubleIntegrator-v0", "--density", "0.3"]
    assert (
        main(
            [
                "generate",
                *dom,
                "--scenarios",
                "6",
                "--k-expl",
                "2",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(tmp_path / "d"),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "train",
                "--data",
                str(tmp_path / "d"),
                "--steps",
                "4",
                "--batch-size",
                "32",
                "--eval-every",
                "2",
                "--calibration-scenarios",
                "5",
                "--quiet",
                "--out",
                str(tmp_path / "r"),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "evaluate",
                *dom,
                "--checkpoint",
                str(tmp_path / "r"),
                "--scenarios",
                "2",
                "--eps",
                "1,2",
                "--quiet",
                "--out",
                str(tmp_path / "e"),
            ]
        )
        == 0
    )
    rows = json.loads((tmp_path / "e" / "results.json").read_text())["rows"]
    learned = [r for r in rows if r["heuristic"].startswith("rx")]  # the run, inflated as it recorded
    assert [r["eps"] for r in learned] == [1.0, 2.0]
    assert all(r["cost_ratio_max"] <= r["eps"] + 1e-9 for r in rows)
    # a DI checkpoint asked to serve the grid world is refused, naming what differs, in one line
    capsys.readouterr()
    code = main(
        [
            "evaluate",
            "--domain",
            "GridWorld-v0",
            "--checkpoint",
            str(tmp_path / "r"),
            "--scenarios",
            "1",
            "--quiet",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0
    assert "trained for another setting" in err and "domain 'DoubleIntegrator-v0' vs 'GridWorld-v0'" in err
    # without --domain, evaluate serves the checkpoint's own domain (its density 0.3 included)
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(tmp_path / "r"),
                "--scenarios",
                "1",
                "--eps",
                "2",
                "--quiet",
                "--no-oracle",
                "--out",
                str(tmp_path / "own"),
            ]
        )
        == 0
    )
    assert (
        json.loads((tmp_path / "own" / "results.json").read_text())["meta"]["domain"]["params"]["density"]
        == 0.3
    )


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31), density=st.sampled_from([0.2, 0.4]))
def test_random_states_are_at_rest_and_connected_is_exact_between_them(seed, density):
    """``sample_state`` draws what ``sample_problem`` draws (a free cell at rest); ``connected``
    answers exactly whether an exact search reaches one such state from another."""
    di = learnheur.make("DoubleIntegrator-v0", size=10, family="rooms", density=density)
    p = di.sample_problem(np.random.default_rng(seed))
    occ = p.context["occupancy"]
    rng = np.random.default_rng(seed + 1)
    for _ in range(6):
        a, b = (di.sample_state(p, rng, role=r) for r in ("start", "goal"))
        assert a[2:] == (0, 0) and b[2:] == (0, 0) and not occ[a[:2]] and not occ[b[:2]]
        reached = best_first(di, p.with_endpoints(a, b), ZeroHeuristic()).found
        assert di.connected(p, a, b) == reached
    empty = di.problem(np.ones((10, 10), bool) & ~np.eye(10, dtype=bool), (0, 0, 0, 0), (0, 0, 0, 0))
    assert di.connected(empty, (0, 0, 0, 0), (0, 0, 0, 0))
    diagonal = empty.with_endpoints((0, 0, 0, 0), (1, 1, 0, 0))  # cells meeting at a corner only
    assert not di.connected(empty, diagonal.start, diagonal.goal)
    assert not best_first(di, diagonal, ZeroHeuristic()).found


def _exact_field(di, p) -> np.ndarray:
    """The least time to ``p.goal`` from every (velocity slot, row, col), ``inf`` where unreachable:
    exhaustive backward search."""
    exact = best_first(di, p, ZeroHeuristic(), direction="backward", prolong=math.inf)
    field = np.full((di._nv**2, *p.context["occupancy"].shape), np.inf)
    states = [exact.states[k] for k in exact.g]
    slot, r, c = di.field_index(di.states_to_array(states))
    field[slot, r, c] = [exact.g[k] for k in exact.g]
    return field


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.3),
    max_speed=st.integers(1, 3),
    max_accel=st.integers(1, 2),
    effort=st.sampled_from([0.0, 0.5]),
    element=st.integers(1, 7),
)
def test_turning_the_map_turns_the_exact_cost_to_go(seed, density, max_speed, max_accel, effort, element):
    """``field_symmetry="d4"``: the exact field of the turned problem is ``turn_fields`` of the exact
    field, velocities permuted with the cells; and the inverse turn gives the field back (numpy and
    torch)."""
    import torch

    from learnheur.domain import d4_transform

    di = DoubleIntegrator(
        size=7, density=density, max_speed=max_speed, max_accel=max_accel, effort_weight=effort
    )
    p = di.sample_problem(np.random.default_rng(seed))
    field = _exact_field(di, p)

    def cell(rc):
        mark = np.zeros(p.context["occupancy"].shape)
        mark[rc] = 1
        return tuple(int(v) for v in np.unravel_index(np.argmax(d4_transform(mark, element)), mark.shape))

    occ = np.ascontiguousarray(d4_transform(p.context["occupancy"], element))
    q = di.problem(occ, (*cell(p.start[:2]), 0, 0), (*cell(p.goal[:2]), 0, 0))
    turned = di.turn_fields(field[None], element, "field")[0]
    np.testing.assert_array_equal(_exact_field(di, q), turned)
    np.testing.assert_array_equal(di.turn_fields(turned[None], element, "field", inverse=True)[0], field)
    t = torch.from_numpy(np.where(np.isfinite(field), field, -1.0))[None]
    back = di.turn_fields(di.turn_fields(t, element, "field"), element, "field", inverse=True)
    assert torch.equal(back, t)
    np.testing.assert_array_equal(
        di.turn_fields(t, element, "field").numpy()[0], np.where(np.isfinite(turned), turned, -1.0)
    )


def test_a_symmetrized_field_is_exactly_equivariant():
    """``LearnedHeuristic(symmetrize=True)`` on the 4-D lattice: the mean over the 8 turns, each
    turned back with its velocity slots, so the field of a turned map is the turned field."""
    pytest.importorskip("torch")
    from learnheur import pretrained
    from learnheur.domain import D4, d4_transform
    from learnheur.heuristics import LearnedHeuristic

    di = learnheur.make("DoubleIntegrator-v0")
    p = di.sample_problem(np.random.default_rng(3))
    h = LearnedHeuristic(pretrained.path("double-integrator-30"), inflation=1, symmetrize=True, window=None)
    field = h.field(di, p)
    plain = LearnedHeuristic(pretrained.path("double-integrator-30"), inflation=1, window=None).field(di, p)
    assert field.shape == plain.shape == (25, 30, 30) and not np.allclose(field, plain)
    for e in range(1, len(D4)):
        mark = np.zeros((30, 30))
        mark[p.goal[:2]] = 1
        goal = tuple(int(v) for v in np.unravel_index(np.argmax(d4_transform(mark, e)), mark.shape))
        turned = np.ascontiguousarray(d4_transform(p.context["occupancy"], e))
        got = h.field(di, di.problem(turned, (*goal, 0, 0), (*goal, 0, 0)))
        np.testing.assert_allclose(got, di.turn_fields(field, e, "field"), rtol=1e-5, atol=1e-5)

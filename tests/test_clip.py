"""The clip of a learned field to its own base: ``[base, eps * base]`` instead of ``[h_adm, eps * h_adm]``.

Checked against the bound it must equal (``ObstacleAwareBound`` on the double integrator), against
exact search for the eps guarantee, and through calibration and training, which record the clip.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import learnheur
import learnheur.pretrained
from learnheur.heuristics import BoundedHeuristic, FieldBaseBound, LearnedHeuristic
from learnheur.heuristics.calibration import CalibrationError, calibration_path, load_calibration
from learnheur_kinodynamic.bounds import ObstacleAwareBound

torch = pytest.importorskip("torch")

PRETRAINED = learnheur.pretrained.path("double-integrator-30")


@pytest.fixture(scope="module")
def field():
    return LearnedHeuristic(PRETRAINED, inflation=1.0)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), family=st.sampled_from(["random", "corridors", "bugtraps"]))
def test_the_base_bound_is_the_obstacle_aware_bound_at_every_node(field, seed, family):
    di = learnheur.make("DoubleIntegrator-v0", size=24, family=family, density=0.25)
    p = di.sample_problem(np.random.default_rng(seed))
    graph = di.array_graph(p)
    base = field.base_bound()
    table = base.array_form(di, p, graph).values(graph.coords)
    oa = ObstacleAwareBound().array_form(di, p, graph).values(graph.coords)
    cut_off = np.isinf(oa)  # cells the goal cannot be reached from: the base is h_adm there (finite)
    np.testing.assert_array_equal(table[~cut_off], oa[~cut_off])
    np.testing.assert_array_equal(table[cut_off], di.lower_bound_array(p, p.goal).table[cut_off])
    some = [graph.state_of(v) for v in range(0, len(table), 37)]
    assert base.bind(di, p)(some) == table[::37].tolist()  # the Python engine's values too
    assert field.forward_passes == 0  # the base comes with the inputs, not the forward pass


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    family=st.sampled_from(["random", "corridors", "rooms", "bugtraps"]),
    eps=st.sampled_from([1.0, 1.5, 2.0, 3.0]),
    inflation=st.sampled_from([0.5, 1.0, 2.0, 5.0]),
)
def test_the_base_clip_keeps_the_eps_bound_and_both_engines_agree(field, seed, family, eps, inflation):
    di = learnheur.make("DoubleIntegrator-v0", size=20, family=family, density=0.25)
    p = di.sample_problem(np.random.default_rng(seed))
    optimum = learnheur.astar(di, p).cost
    h = field.with_inflation(inflation)
    bounded = BoundedHeuristic(h, eps, lower=h.base_bound())
    a = learnheur.astar(di, p, bounded, engine="compiled")
    b = learnheur.astar(di, p, bounded, engine="python")
    assert a.cost <= eps * optimum + 1e-9
    assert (a.cost, a.expanded, a.path) == (b.cost, b.expanded, b.path)
    if eps == 1.0:  # the clip is the obstacle-aware bound itself: optimal
        assert a.cost == optimum
        assert a.expanded == learnheur.astar(di, p, ObstacleAwareBound()).expanded


def test_the_clip_travels_with_the_heuristic(field):
    assert field.clip == "h_adm"  # the shipped model recorded none: h_adm, as it was calibrated
    assert type(BoundedHeuristic(field, 2).lower).__name__ == "AdmissibleHeuristic"
    based = LearnedHeuristic(PRETRAINED, inflation=1.3, clip="base")
    assert isinstance(based.bounded(2).lower, FieldBaseBound)
    assert isinstance(BoundedHeuristic(based.with_inflation(2.0), 2).lower, FieldBaseBound)
    # an explicit lower wins over the heuristic's own
    assert isinstance(BoundedHeuristic(based, 2, lower=ObstacleAwareBound()).lower, ObstacleAwareBound)
    di = learnheur.make("DoubleIntegrator-v0", size=16, family="corridors", density=0.2)
    p = di.sample_problem(np.random.default_rng(1))
    r = learnheur.astar(di, p, based, eps=2)  # astar's eps clips through the same default
    assert r.cost <= 2 * learnheur.astar(di, p).cost
    with pytest.raises(ValueError, match="clip must be"):
        LearnedHeuristic(PRETRAINED, clip="oa")
    with pytest.raises(ValueError, match="map-shaped"):
        FieldBaseBound(object())
    with pytest.raises(CalibrationError, match="no calibration"):
        LearnedHeuristic(PRETRAINED, inflation="calibrated", clip="base")


def test_a_per_state_model_has_no_base(tmp_path):
    from learnheur.data.generation import generate
    from learnheur.explore import BackwardPHS
    from learnheur.models.training import TrainConfig, train

    grid = learnheur.make("GridWorld-v0")
    generate(grid, BackwardPHS(2.0), scenarios=3, seed=1, out=tmp_path / "d", workers=1, progress=False)
    cfg = TrainConfig(model="paper-cnn", steps=2, batch_size=16, eval_every=1, calibrate=False)
    train(tmp_path / "d", tmp_path / "r", cfg, progress=False)
    with pytest.raises(ValueError, match="per-state"):
        LearnedHeuristic(tmp_path / "r", clip="base")


def test_calibration_is_kept_per_clip(tmp_path):
    import shutil

    from learnheur.experiments.calibrate import calibrate_inflation, save_calibration

    run = tmp_path / "run"
    shutil.copytree(PRETRAINED, run)
    di = learnheur.make("DoubleIntegrator-v0")
    res = calibrate_inflation(di, run, factors=[1.2], scenarios=4, seed=11, clip="base", progress=False)
    assert res["clip"] == "base"
    path = save_calibration(run, res)
    assert path == calibration_path(run, clip="base") == run / "calibration-base.json"
    assert load_calibration(run, clip="base")["factor"] == res["factor"]
    assert load_calibration(run)["factor"] == 1.2  # the shipped h_adm calibration is untouched
    h = LearnedHeuristic(run, inflation="calibrated", clip="base")
    assert h.inflation == res["factor"] and isinstance(h.clip_bound(), FieldBaseBound)
    # the command line writes the same file
    from learnheur.cli import main

    cmd = ["calibrate", "--checkpoint", str(run), "--clip", "base", "--factors", "1.2", "--scenarios", "4"]
    assert main([*cmd, "--seed", "11", "--quiet"]) == 0
    assert load_calibration(run, clip="base")["table"] == res["table"]
    # a file made for one clip never serves the other
    (run / "calibration.json").write_text((run / "calibration-base.json").read_text())
    with pytest.raises(CalibrationError, match="clip='base'"):
        load_calibration(run)


def test_training_calibrates_both_clips_and_records_the_better(tmp_path):
    from learnheur.cli import main

    dom = ["--domain", "DoubleIntegrator-v0", "--density", "0.3"]
    gen = ["generate", *dom, "--scenarios", "6", "--explorer", "dijkstra", "--workers", "1", "--quiet"]
    assert main([*gen, "--out", str(tmp_path / "d")]) == 0
    train = ["train", "--data", str(tmp_path / "d"), "--steps", "4", "--batch-size", "4"]
    train += ["--eval-every", "2", "--calibration-scenarios", "5", "--quiet"]
    assert main([*train, "--out", str(tmp_path / "r")]) == 0
    record = json.loads((tmp_path / "r" / "heuristic.json").read_text())
    cals = {c: load_calibration(tmp_path / "r", clip=c) for c in ("h_adm", "base")}
    assert record["clip"] in cals and record["factor"] == cals[record["clip"]]["factor"]
    chosen = {c: next(r for r in cal["table"] if r["factor"] == cal["factor"]) for c, cal in cals.items()}
    other = "base" if record["clip"] == "h_adm" else "h_adm"
    if cals[record["clip"]]["met"] == cals[other]["met"]:
        assert chosen[record["clip"]]["expanded_total"] <= chosen[other]["expanded_total"]
    else:
        assert cals[record["clip"]]["met"]
    h = LearnedHeuristic(tmp_path / "r")  # "auto": the recorded clip and factor
    assert h.clip == record["clip"] and h.inflation == record["factor"]
    # an explicit clip trains the same and calibrates that one only
    assert main([*train, "--clip", "h_adm", "--out", str(tmp_path / "r2")]) == 0
    assert json.loads((tmp_path / "r2" / "heuristic.json").read_text())["clip"] == "h_adm"
    assert not (tmp_path / "r2" / "calibration-base.json").exists()


def test_batch_norm_folds_into_the_convolutions_at_inference():
    from learnheur.models.field import FieldUNet, fused_for_inference

    torch.manual_seed(0)
    model = FieldUNet(6, 25, width=8, norm="batch")
    for m in model.modules():  # statistics a trained model would hold, not the identity's
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-1, 1)
            m.running_var.uniform_(0.5, 2)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.5, 0.5)
    model.eval()
    fused = fused_for_inference(model)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())  # the original is kept
    x, h = torch.rand(2, 6, 21, 19), torch.rand(2, 25, 21, 19) * 10
    with torch.no_grad():
        torch.testing.assert_close(fused(x, h), model(x, h), rtol=1e-5, atol=1e-5)


@settings(max_examples=6, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    eps=st.sampled_from([1.5, 2.0, 3.0]),
    inflation=st.sampled_from([0.5, 1.0, 1.7]),
)
def test_the_one_pass_table_equals_the_clip_array_by_array(field, seed, eps, inflation):
    di = learnheur.make("DoubleIntegrator-v0", size=20, family="rooms", density=0.25)
    p = di.sample_problem(np.random.default_rng(seed))
    graph = di.array_graph(p)
    h = field.with_inflation(inflation)
    fused = BoundedHeuristic(h, eps, lower=h.base_bound()).array_form(di, p, graph).values(graph.coords)
    inner = h.array_form(di, p, graph).values(graph.coords)
    lo = h.base_bound().array_form(di, p, graph).values(graph.coords)
    np.testing.assert_array_equal(fused, np.minimum(np.maximum(inner, lo), eps * lo))
    # and against the state-by-state path: the field and its base at each node's slot
    states = [graph.state_of(v) for v in range(len(graph.indptr) - 1)]
    np.testing.assert_array_equal(inner, h.predict(di, p, states))
    np.testing.assert_array_equal(lo, h.base_bound().bind(di, p)(states))


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    eps=st.sampled_from([1.5, 2.0]),
    inflation=st.sampled_from([0.8, 1.0, 1.3]),
    window=st.sampled_from([None, 0, 8]),
)
def test_the_clip_in_the_fields_layout_is_the_clip_at_every_node(seed, eps, inflation, window):
    # every DoubleIntegrator-v0 node has a field slot: the clip runs over (V, H, W) from the pass's box,
    # read at node positions (INDEXED); it must equal the per-node clip of the assembled field
    from learnheur.search import compiled

    di = learnheur.make("DoubleIntegrator-v0", size=48, family="rooms", density=0.2)
    p = di.sample_problem(np.random.default_rng(seed))
    graph = di.array_graph(p)
    h = LearnedHeuristic(PRETRAINED, inflation=inflation, clip="base", window=window)
    form = BoundedHeuristic(h, eps).array_form(di, p, graph)
    assert form.kind == compiled.INDEXED
    values, base = h.field(di, p), h.field_base(di, p)
    pos = compiled.field_positions(di, graph, values.shape)
    assert pos.max() < values.size  # every node of the double integrator has a slot
    val, lo = values.ravel().take(pos) * inflation, base.ravel().take(pos).astype(np.float64)
    np.testing.assert_array_equal(form.values(graph.coords), np.minimum(np.maximum(val, lo), eps * lo))
    assert h.forward_passes == 1 and BoundedHeuristic(h, eps).array_form(di, p, graph).table is form.table
    saved = compiled._NUMBA
    try:  # the numpy fallback
        compiled._NUMBA = False
        slow, bad, _ = compiled.clipped_field(h._pass(di, p, h._slot(di, p), h._field_slot(di, p)), h.window_box(di, p), base, inflation, eps)
    finally:
        compiled._NUMBA = saved
    assert bad == -1
    np.testing.assert_array_equal(slow, form.table)


@pytest.mark.parametrize("numba", [True, False])
def test_the_one_pass_table_names_a_non_finite_value(field, numba, monkeypatch):
    from learnheur.heuristics import NonFiniteHeuristicError
    from learnheur.search import compiled

    if numba and not compiled.available():
        pytest.skip("numba is not installed")
    monkeypatch.setattr(compiled, "_NUMBA", numba and compiled.available())
    di = learnheur.make("DoubleIntegrator-v0", size=12, density=0.2)
    p = di.sample_problem(np.random.default_rng(5))
    r, c = map(int, np.argwhere(~p.context["occupancy"])[7])
    h = LearnedHeuristic(PRETRAINED, inflation=1.0, clip="base")
    run = h._run

    def broken(x, hb):  # as if the network had returned a NaN for slot 3 of a free cell
        out = run(x, hb)
        out[0, 3, r, c] = float("nan")
        return out

    monkeypatch.setattr(h, "_run", broken)
    state = (r, c, *di._velocities[3])
    with pytest.raises(NonFiniteHeuristicError, match=rf"returned nan for state {re.escape(repr(state))}"):
        BoundedHeuristic(h, 2).array_form(di, p, di.array_graph(p))


@pytest.mark.parametrize("clip", ["h_adm", "base"])
def test_a_grid_field_in_its_own_layout_plans_as_the_python_engine_does(clip):
    # A grid's base is h_adm in whole steps, so both clips run in the field's layout; the lattice
    # loops read it gathered per node. Queries of one map share its cache (with_endpoints).
    from learnheur.search import compiled

    h = learnheur.pretrained.load("gridworld-4")
    h = LearnedHeuristic(h.checkpoint, inflation=1.3, clip=clip, symmetrize=False)
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(77))
    free = np.argwhere(p.context["occupancy"] == 0)
    rng = np.random.default_rng(1)
    bounded = BoundedHeuristic(h, 2.0)
    assert bounded.array_form(grid, p, grid.array_graph(p)).kind == compiled.TABLE
    for _ in range(8):
        a, b = (tuple(int(x) for x in free[i]) for i in rng.integers(len(free), size=2))
        q = p.with_endpoints(a, b)
        fast = learnheur.astar(grid, q, bounded)
        slow = learnheur.astar(grid, q, bounded, engine="python")
        assert (fast.cost, fast.expanded, fast.path) == (slow.cost, slow.expanded, slow.path)
        assert fast.cost <= 2.0 * learnheur.astar(grid, q).cost

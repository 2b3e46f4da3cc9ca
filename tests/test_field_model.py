"""Map-shaped models: one forward pass per (map, goal), masked training, any map size."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import learnheur  # noqa: E402
from learnheur.data import generate, load_dataset  # noqa: E402
from learnheur.experiments.evaluate import evaluate  # noqa: E402
from learnheur.explore import BackwardPHS  # noqa: E402
from learnheur.heuristics import BoundedHeuristic  # noqa: E402
from learnheur.heuristics.learned import LearnedHeuristic  # noqa: E402
from learnheur.models import CheckpointError, TrainConfig, train  # noqa: E402
from learnheur.models.field import FieldCNN, FieldUNet  # noqa: E402
from learnheur.models.training import _FieldTask  # noqa: E402

TINY = dict(
    model="field-cnn", steps=6, batch_size=4, eval_every=3, checkpoint_every=2, lr_schedule="constant"
)
# the options the "auto" preset would otherwise choose (tested in test_training_defaults.py)
TINY.update(augment=False, calibrate=False, symmetrize=False, model_params={})


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("fdata") / "phs"
    generate(
        learnheur.make("GridWorld-v0"),
        BackwardPHS(2.0),
        scenarios=12,
        seed=3,
        out=out,
        workers=1,
        progress=False,
    )
    return out


@pytest.fixture(scope="module")
def run(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("frun") / "field"
    train(dataset, out, TrainConfig(**TINY), progress=False)
    return out


@pytest.mark.parametrize("param", ["factor", "ratio", "absolute"])
def test_field_cnn_is_fully_convolutional(param):
    net = FieldCNN(3, 1, width=8, param=param)
    for h, w in ((30, 30), (17, 23)):
        x = torch.rand(2, 3, h, w)
        hadm = torch.rand(2, 1, h, w) * 10
        out = net(x, hadm)
        assert out.shape == (2, 1, h, w)
        if param == "factor":
            assert torch.all(out >= hadm - 1e-6)  # a correction factor >= 1 on h_adm


@pytest.mark.parametrize("param", ["factor", "ratio", "absolute"])
def test_field_unet_runs_on_any_size_and_pads_with_walls(param):
    torch.manual_seed(0)
    net = FieldUNet(3, 1, width=4, param=param)
    for h, w in ((30, 30), (17, 23), (8, 8), (5, 3)):
        x = torch.rand(2, 3, h, w)
        hadm = torch.rand(2, 1, h, w) * 10
        out = net(x, hadm)
        assert out.shape == (2, 1, h, w) and torch.all(torch.isfinite(out))
        if param == "factor":
            assert torch.all(out >= hadm - 1e-6)
    # The padding of a 17x23 map is obstacles: the same map padded by hand gives the same field.
    net.head.weight.data.normal_()  # a non-constant head, so the field depends on the input
    x = torch.rand(1, 3, 17, 23)
    hadm = torch.rand(1, 1, 17, 23) * 10
    padded = torch.zeros(1, 3, 24, 24)
    padded[:, 0] = 1.0
    padded[:, :, :17, :23] = x
    hp = torch.zeros(1, 1, 24, 24)
    hp[:, :, :17, :23] = hadm
    assert torch.allclose(net(x, hadm), net(padded, hp)[:, :, :17, :23], atol=1e-5)


def _weights_straight_and_resumed(dataset, tmp_path, cfg: TrainConfig, stop_at: int):
    """Final weights of a run trained straight through and of one interrupted at ``stop_at``, then resumed."""
    summary = train(dataset, tmp_path / "a", cfg, progress=False)

    def interrupt(step):
        if step == stop_at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(dataset, tmp_path / "b", cfg, progress=False, _on_step=interrupt)
    train(dataset, tmp_path / "b", cfg, progress=False)
    wa, wb = (torch.load(tmp_path / r / "model.pt", weights_only=True)["model"] for r in "ab")
    return wa, wb, summary


def test_cosine_schedule_resumes_exactly(dataset, tmp_path):
    cfg = TrainConfig(**dict(TINY, model="field-unet", lr_schedule="cosine"))
    wa, wb, _ = _weights_straight_and_resumed(dataset, tmp_path, cfg, stop_at=3)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="linear").validate()


def test_bf16_training_learns_like_fp32_and_keeps_float32_weights(dataset, tmp_path):
    """``precision="bf16"`` autocasts the step's forward pass: the run learns (its test loss ends
    near the float32 run's, far below the constant baseline's), resumes exactly, and what it saves
    is float32, so that inference and calibration are unchanged."""
    base = dict(TINY, model="field-unet", steps=40, eval_every=40)
    fp32 = train(dataset, tmp_path / "fp32", TrainConfig(**base), progress=False)
    cfg = TrainConfig(**base, precision="bf16")
    wa, wb, bf16 = _weights_straight_and_resumed(dataset, tmp_path, cfg, stop_at=17)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert all(v.dtype in (torch.float32, torch.int64) for v in wa.values())
    assert bf16["config"]["precision"] == "bf16" and fp32["config"]["precision"] == "fp32"
    lo, hi = sorted((fp32["final"]["test_loss"], bf16["final"]["test_loss"]))
    assert hi < 1.5 * lo
    assert hi < 0.5 * bf16["constant_baseline"]["test_loss"]
    w32 = torch.load(tmp_path / "fp32" / "model.pt", weights_only=True)["model"]
    assert any(not torch.equal(wa[k], w32[k]) for k in wa)  # the autocast took part: other rounding
    with pytest.raises(ValueError, match="precision must be one of fp32, bf16"):
        TrainConfig(precision="fp16").validate()
    with pytest.raises(ValueError, match="precision='bf16' runs on a CPU or a CUDA GPU, not on device 'meta"):
        train(dataset, tmp_path / "meta", cfg, device="meta", progress=False)


def test_the_test_loss_is_measured_on_a_fixed_subset_of_held_out_problems(dataset, tmp_path):
    """``eval_problems`` caps the held-out maps of the curve; the weights do not depend on it."""
    cfg = dict(TINY, test_fraction=0.34)  # 12 scenarios: 5 held out
    runs = {
        n: train(dataset, tmp_path / str(n), TrainConfig(**cfg, eval_problems=n), progress=False)
        for n in (2, 5, 99)
    }
    assert runs[5]["final"]["test_loss"] == runs[99]["final"]["test_loss"]  # 5 or more: all of them
    assert runs[2]["final"]["test_loss"] != runs[5]["final"]["test_loss"]
    weights = [torch.load(tmp_path / str(n) / "model.pt", weights_only=True)["model"] for n in (2, 99)]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    with pytest.raises(ValueError, match="eval_problems"):
        TrainConfig(eval_problems=0).validate()


def test_field_targets_are_the_labels_of_each_problem(dataset):
    grid = learnheur.make("GridWorld-v0")
    data = load_dataset(dataset)
    task = _FieldTask.from_dataset(grid, data, exact_only=False)
    x, base, target, mask = task.arrays(np.arange(data.num_problems))
    assert target.shape == mask.shape == (data.num_problems, 1, 30, 30)
    assert int(mask.sum()) == len(data) == len(task)
    for i in (0, len(data) // 2, len(data) - 1):
        p = int(data.sample_problem[i])
        r, c = (int(v) for v in data.state[i])
        assert target[p, 0, r, c] == pytest.approx(data.cost_to_go[i])
    # the encoder: obstacles, the goal, h_adm / 32
    g = data.goal[0]
    assert x[0, 1, g[0], g[1]] == 1 and x[0, 1].sum() == 1
    assert torch.equal(x[0, 0].bool(), torch.from_numpy(data.context["occupancy"][0]))
    assert torch.equal(base, torch.from_numpy(grid.base_fields(data.context, data.goal)))


def test_training_is_deterministic_and_resumes(dataset, tmp_path):
    wa, wb, a = _weights_straight_and_resumed(dataset, tmp_path, TrainConfig(**TINY), stop_at=4)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert a["train_samples"] == len(load_dataset(dataset)) - a["test_samples"]


def test_one_forward_pass_per_map_and_goal(run):
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(5))
    h = LearnedHeuristic(run)
    assert h.kind == "field"
    r1 = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0))
    free = [s for s in grid.enumerate_states(p) if s != p.goal]
    q = p.with_endpoints(free[0], p.goal)  # another query to the same goal on the same map
    learnheur.astar(grid, q, heuristic=BoundedHeuristic(h, 2.0), engine="python")
    assert h.forward_passes == 1
    base = learnheur.astar(grid, p)
    assert r1.cost <= 2.0 * base.cost + 1e-9


def test_a_shared_cache_keeps_the_latest_goals_only(run):
    """Every query of a map shares one cache; fields of old goals are dropped, not kept forever."""
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(5))
    free = [s for s in grid.enumerate_states(p) if s != p.start]
    a, b, c = (p.with_endpoints(p.start, g) for g in free[:3])
    h = LearnedHeuristic(run, cached_goals=2)
    first = {}
    for q in (a, b, c):
        first[q.goal] = h.field(grid, q).copy()
        learnheur.astar(grid, q, heuristic=BoundedHeuristic(h, 2.0), engine="compiled")
    assert h.forward_passes == 3
    slots = p.cache[(h._token, "per-goal")]
    assert len(slots) == 2 and a.goal not in slots  # the oldest goal went, with its tables
    # the clip to h_adm (whole steps: the field's base) is made with the field, in the model's cache
    assert ("learnheur.bounded", "per-goal") not in p.cache
    h.field(grid, c)
    assert h.forward_passes == 3  # kept
    again = h.field(grid, a)  # dropped: recomputed, and the same field
    assert h.forward_passes == 4 and np.array_equal(again, first[a.goal])
    for q in (a, b, c):  # and every search still gets its own goal's values
        fresh = grid.problem(q.context["occupancy"], q.start, q.goal)
        assert (
            learnheur.astar(grid, q, heuristic=BoundedHeuristic(h, 2.0), engine="compiled").expanded
            == learnheur.astar(grid, fresh, heuristic=BoundedHeuristic(h, 2.0), engine="compiled").expanded
        )
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="cached_goals"):
            LearnedHeuristic(run, cached_goals=bad)


def test_a_field_model_runs_on_another_map_size_but_not_another_domain(run):
    big = learnheur.make("GridWorld-v0", size=41)
    p = big.sample_problem(np.random.default_rng(1))
    h = LearnedHeuristic(run)
    res = learnheur.astar(big, p, heuristic=BoundedHeuristic(h, 1.5))
    assert res.found and res.cost <= 1.5 * learnheur.astar(big, p).cost + 1e-9
    eight = learnheur.make("GridWorld-v0", connectivity=8)
    with pytest.raises(CheckpointError, match="connectivity"):
        learnheur.astar(
            eight, eight.sample_problem(np.random.default_rng(1)), heuristic=BoundedHeuristic(h, 1.5)
        )


def test_evaluate_with_a_field_model(run):
    grid = learnheur.make("GridWorld-v0")
    res = evaluate(
        grid, {"field": LearnedHeuristic(run)}, scenarios=3, seed=77, eps=(1.0, 2.0), progress=False
    )
    rows = {(r["heuristic"], r["eps"]): r for r in res["rows"]}
    assert rows[("field", 1.0)]["expanded_total"] == rows[("h_adm", 1.0)]["expanded_total"]
    assert rows[("field", 2.0)]["cost_ratio_max"] <= 2.0 + 1e-9


def test_cli_trains_a_field_model(dataset, tmp_path):
    from learnheur.cli import main

    assert (
        main(
            [
                "train",
                "--data",
                str(dataset),
                "--model",
                "field-cnn",
                "--steps",
                "2",
                "--eval-every",
                "1",
                "--quiet",
                "--out",
                str(tmp_path / "r"),
            ]
        )
        == 0
    )
    meta = torch.load(tmp_path / "r" / "model.pt", weights_only=True)["metadata"]
    assert meta["model"]["kind"] == "field" and meta["training"]["batch_size"] == 32
    assert meta["encoder_kind"] == "field"


def test_inflation_scales_values_and_the_clip_keeps_the_bound(run):
    grid = learnheur.make("GridWorld-v0")
    problems = [grid.sample_problem(np.random.default_rng([77, i])) for i in range(6)]
    plain, double = LearnedHeuristic(run), LearnedHeuristic(run, inflation=2.0)
    shrunk = LearnedHeuristic(run, inflation=0.5)  # below 1: a field that over-estimates, shrunk
    assert double.name.endswith("x2") and shrunk.name.endswith("x0.5")
    for p in problems:
        cells = [(int(r), int(c)) for r, c in np.argwhere(~p.context["occupancy"])][:50]
        np.testing.assert_allclose(double.predict(grid, p, cells), 2 * plain.predict(grid, p, cells))
        np.testing.assert_allclose(shrunk.predict(grid, p, cells), 0.5 * plain.predict(grid, p, cells))
        optimal = learnheur.astar(grid, p)
        for h in (plain, double, shrunk):
            r = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 1.5))
            assert r.cost <= 1.5 * optimal.cost + 1e-9
    for bad in (0, -0.5, float("nan"), float("inf"), True, "twice"):
        with pytest.raises(ValueError, match="inflation"):
            LearnedHeuristic(run, inflation=bad)


def test_one_heuristic_with_two_factors_does_not_mix_cached_values(run):
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng([78, 0]))
    h = LearnedHeuristic(run)
    a = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 3.0))
    h.inflation = 3.0
    b = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 3.0))
    h.inflation = 1.0
    again = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 3.0))
    assert (again.expanded, again.path) == (a.expanded, a.path)
    assert h.forward_passes == 1  # the field is computed once and shared by every factor
    assert b.cost <= 3.0 * learnheur.astar(grid, p).cost + 1e-9


def test_calibration_picks_the_cheapest_factor_within_the_target(run, tmp_path):
    import shutil

    from learnheur.experiments.calibrate import (
        CalibrationError,
        calibrate_inflation,
        load_calibration,
        save_calibration,
    )

    grid = learnheur.make("GridWorld-v0")
    ck = tmp_path / "run"
    shutil.copytree(run, ck)
    with pytest.raises(CalibrationError, match="no calibration"):
        LearnedHeuristic(ck, inflation="calibrated")
    res = calibrate_inflation(
        grid, ck, eps=2.0, target_cost=1.05, factors=(1.5, 2.0), scenarios=8, progress=False
    )
    assert [r["factor"] for r in res["table"]] == [1.0, 1.5, 2.0]
    ok = [r for r in res["table"] if r["cost_ratio_mean"] <= 1.05 + 1e-9]
    assert res["met"] == bool(ok)
    # a target that the table says some factors meet and some may not: the rule decides, always checked
    target = sorted(r["cost_ratio_mean"] for r in res["table"])[1]
    picked = calibrate_inflation(
        grid, ck, eps=2.0, target_cost=target, factors=(1.5, 2.0), scenarios=8, progress=False
    )
    meets = [r for r in picked["table"] if r["cost_ratio_mean"] <= target + 1e-9]
    assert picked["met"] and len(meets) >= 2
    assert picked["factor"] == min(meets, key=lambda r: (r["expanded_total"], r["factor"]))["factor"]
    for r in res["table"]:
        assert 1.0 <= r["cost_ratio_mean"] <= r["cost_ratio_max"] <= 2.0 + 1e-9
    # A recomputation from scratch: the table is what A* gives at each factor.
    problems = [grid.sample_problem(learnheur.data.generation.scenario_rng(2000, i)) for i in range(8)]
    h = LearnedHeuristic(ck, inflation=2.0)
    total = sum(learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0)).expanded for p in problems)
    assert res["table"][-1]["expanded_total"] == total
    # The factor model is never below h_adm: at factor 2 = eps every value clips to 2 h_adm, which is
    # weighted A* on h_adm with weight 2 (the engine's own weight), node for node.
    assert [r["weighted_astar"] for r in res["table"]] == [False, False, True]
    assert total == sum(learnheur.astar(grid, p, weight=2.0).expanded for p in problems)

    path = save_calibration(ck, res)
    assert path == ck / "calibration.json"
    assert load_calibration(ck)["factor"] == res["factor"]
    assert LearnedHeuristic(ck, inflation="calibrated").inflation == res["factor"]
    with open(ck / "model.pt", "ab") as fh:  # the checkpoint changes: its calibration no longer applies
        fh.write(b"\0")
    (ck / "model.pt.sha256").unlink()  # (a replaced checkpoint brings no checksum of the old one)
    with pytest.raises(CalibrationError, match="checkpoint changed"):
        load_calibration(ck)
    with pytest.raises(ValueError, match="target_cost"):
        calibrate_inflation(grid, run, target_cost=0.9, scenarios=1, progress=False)
    with pytest.raises(ValueError, match="confidence"):
        calibrate_inflation(grid, run, confidence=1.0, scenarios=1, progress=False)
    # With a confidence bound the criterion is mean + z * se, never looser than the mean alone.
    safe = calibrate_inflation(
        grid, ck, eps=2.0, target_cost=1.05, factors=(1.5, 2.0), scenarios=8, confidence=0.9, progress=False
    )
    for a, b in zip(res["table"], safe["table"]):
        assert a["expanded_total"] == b["expanded_total"] and a["cost_ratio_mean"] == b["cost_ratio_mean"]
        assert b["cost_ratio_bound"] >= b["cost_ratio_mean"] == a["cost_ratio_bound"]
    loose = calibrate_inflation(
        grid, ck, eps=2.0, target_cost=2.0, factors=(1.5, 2.0), scenarios=8, confidence=0.9, progress=False
    )
    assert loose["met"]  # every path is within 2x, and so is any confidence bound of the mean here
    assert safe["met"] <= res["met"]  # the bound is never looser than the mean
    if safe["met"]:
        assert safe["factor"] in [r["factor"] for r in ok]


def test_calibration_can_hold_a_share_of_optimal_paths(run, tmp_path):
    """``min_optimal`` (Neural A*'s Opt on held-out data): the share is what A* gives, and it decides."""
    import json
    import math
    import shutil

    from learnheur.experiments.calibrate import calibrate_inflation, save_calibration

    grid = learnheur.make("GridWorld-v0")
    ck = tmp_path / "run"
    shutil.copytree(run, ck)
    res = calibrate_inflation(
        grid,
        ck,
        eps=2.0,
        target_cost=math.inf,
        min_optimal=0.9,
        factors=(1.5, 2.0),
        scenarios=8,
        progress=False,
    )
    problems = [grid.sample_problem(learnheur.data.generation.scenario_rng(2000, i)) for i in range(8)]
    for row in res["table"]:
        h = BoundedHeuristic(LearnedHeuristic(ck, inflation=row["factor"]), 2.0)
        hits = sum(
            abs(learnheur.astar(grid, p, heuristic=h).cost - learnheur.astar(grid, p).cost) < 1e-9
            for p in problems
        )
        assert row["optimal_fraction"] == hits / 8
    ok = [r for r in res["table"] if r["optimal_fraction"] >= 0.9]
    assert res["met"] == bool(ok) and res["min_optimal"] == 0.9 and res["target_cost"] is None
    # a share the table says some factor keeps: the choice is always checked
    share = max(r["optimal_fraction"] for r in res["table"])
    kept = calibrate_inflation(
        grid, ck, eps=2.0, target_cost=math.inf, min_optimal=share, factors=(1.5, 2.0), scenarios=8,
        progress=False,
    )  # fmt: skip
    ok = [r for r in kept["table"] if r["optimal_fraction"] >= share - 1e-12]
    assert kept["met"] and ok
    assert kept["factor"] == min(ok, key=lambda r: (r["expanded_total"], r["factor"]))["factor"]
    save_calibration(ck, res)  # JSON without Infinity
    assert json.loads((ck / "calibration.json").read_text())["target_cost"] is None
    # Both criteria together: a chosen factor meets both.
    both = calibrate_inflation(
        grid, ck, target_cost=1.05, min_optimal=0.75, factors=(1.5, 2.0), scenarios=8, progress=False
    )
    chosen = next(r for r in both["table"] if r["factor"] == both["factor"])
    if both["met"]:
        assert chosen["cost_ratio_mean"] <= 1.05 + 1e-9 and chosen["optimal_fraction"] >= 0.75
    for bad in (1.5, -0.1, True, "0.9"):
        with pytest.raises(ValueError, match="min_optimal"):
            calibrate_inflation(grid, ck, min_optimal=bad, scenarios=1, progress=False)


def test_cli_calibrates_and_evaluates_with_the_calibrated_factor(run, tmp_path, capsys):
    import json
    import shutil

    from learnheur.cli import main

    ck = tmp_path / "run"
    shutil.copytree(run, ck)
    args = ["calibrate", "--checkpoint", str(ck), "--scenarios", "4", "--factors", "1.5", "--quiet"]
    assert main(args) == 0
    assert "written to" in capsys.readouterr().out
    out = tmp_path / "eval"
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(ck),
                "--scenarios",
                "3",
                "--eps",
                "1,2",
                "--inflation",
                "calibrated",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert (out / "results.json").is_file()
    assert main(["evaluate", "--checkpoint", str(ck), "--inflation", "-0.5", "--out", str(out)]) == 2
    assert "--inflation must be" in capsys.readouterr().err
    # The Opt criterion alone: the printed table has the share of optimal paths, the file the criterion.
    args = ["calibrate", "--checkpoint", str(ck), "--scenarios", "4", "--factors", "1.5", "--quiet"]
    assert main([*args, "--target-cost", "inf", "--min-optimal", "0.75"]) == 0
    printed = capsys.readouterr().out
    saved = json.loads((ck / "calibration.json").read_text())
    assert "optimal" in printed and saved["min_optimal"] == 0.75 and saved["target_cost"] is None
    assert saved["met"] == any(r["optimal_fraction"] >= 0.75 for r in saved["table"])


@pytest.mark.parametrize("inflation", [1.0, 1.5])
def test_field_lookup_is_the_same_in_both_engines(run, inflation):
    grid = learnheur.make("GridWorld-v0")
    for i in range(5):
        p = grid.sample_problem(np.random.default_rng([79, i]))
        h = LearnedHeuristic(run, inflation=inflation)
        a = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0), engine="python")
        b = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0), engine="compiled")
        assert (a.path, a.expanded, a.cost) == (b.path, b.expanded, b.cost)
        assert h.forward_passes == 1


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_a_non_finite_field_is_an_error_naming_the_state(run, monkeypatch, engine):
    from learnheur.heuristics import NonFiniteHeuristicError

    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(5))
    h = LearnedHeuristic(run)
    monkeypatch.setattr(h, "model", lambda x, hadm: torch.full_like(hadm, float("nan")))
    with pytest.raises(NonFiniteHeuristicError, match=r"returned nan for state \("):
        learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0), engine=engine)


def test_model_params_size_the_network_and_travel_with_the_checkpoint(dataset, tmp_path, capsys):
    from learnheur.cli import main

    out = tmp_path / "wide"
    args = ["train", "--data", str(dataset), "--model", "field-unet", "--steps", "2", "--batch-size", "4"]
    assert (
        main([*args, "--model-param", "width=4", "--model-param", "blocks=1", "--out", str(out), "--quiet"])
        == 0
    )
    h = LearnedHeuristic(out)
    assert h.metadata["model"]["params"]["width"] == 4 and h.model.stem.out_channels == 4
    assert len(h.model.enc[0]) == 1
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(0))
    assert learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0)).found
    capsys.readouterr()
    assert main([*args, "--model-param", "colour=red", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "field-unet does not take model_params {'colour': 'red'}" in capsys.readouterr().err
    with pytest.raises(ValueError, match="model_params may not set param"):
        TrainConfig(model="field-unet", model_params={"param": "ratio"}).validate()


def test_a_calibration_serves_only_the_domain_it_was_made_on(run, tmp_path):
    import shutil

    from learnheur.experiments.calibrate import CalibrationError, calibrate_inflation, save_calibration

    ck = tmp_path / "run"
    shutil.copytree(run, ck)
    small = learnheur.make("GridWorld-v0", size=20)  # a field model runs on other map sizes
    save_calibration(ck, calibrate_inflation(small, ck, factors=(1.5,), scenarios=3, progress=False))
    h = LearnedHeuristic(ck, inflation="calibrated")
    p = small.sample_problem(np.random.default_rng(0))
    assert learnheur.astar(small, p, heuristic=BoundedHeuristic(h, 2.0)).found
    grid = learnheur.make("GridWorld-v0")
    with pytest.raises(CalibrationError, match=r"calibrated on GridWorld-v0 .*20, 20.*not on GridWorld-v0"):
        learnheur.astar(
            grid, grid.sample_problem(np.random.default_rng(0)), heuristic=BoundedHeuristic(h, 2.0)
        )


# ------------------------------------------------------------------ symmetry augmentation (D4)
def test_d4_elements_are_distinct_and_inverted_exactly():
    from learnheur.domain import D4, d4_transform

    t = torch.arange(2 * 3 * 5 * 7, dtype=torch.float32).reshape(2, 3, 5, 7)  # not square
    images = [d4_transform(t, e) for e in range(len(D4))]
    assert len({tuple(im.shape) + tuple(im.flatten()[:12].tolist()) for im in images}) == 8
    for e in range(len(D4)):
        assert torch.equal(d4_transform(images[e], e, inverse=True), t)


def test_turned_labels_are_the_exact_cost_to_go_of_the_turned_map(dataset):
    """The augmentation's claim, against BFS: a turned batch's labels are exact on the turned map."""
    from oracles import bfs_distances

    from learnheur.domain import D4, d4_transform

    grid = learnheur.make("GridWorld-v0")
    data = load_dataset(dataset)
    task = _FieldTask.from_dataset(grid, data, exact_only=True, augment=True)
    i = np.array([0, 1])
    x0, _, target0, mask0 = task.arrays(i)
    for e in range(1, len(D4)):
        x, target, mask = (d4_transform(v, e) for v in (x0, target0, mask0))
        for b in range(len(i)):
            occ = x[b, 0].numpy().astype(bool)
            goal = tuple(int(v) for v in np.argwhere(x[b, 1].numpy() == 1)[0])
            exact = bfs_distances(occ, goal)
            cells = [tuple(int(v) for v in rc) for rc in np.argwhere(mask[b, 0].numpy())]
            assert cells
            labels = target[b, 0].numpy()
            assert all(labels[c] == pytest.approx(exact[c]) for c in cells)


def test_check_domain_catches_a_false_symmetry_claim():
    import dataclasses

    from learnheur.testing import DomainCheckError, check_domain
    from learnheur_gridworld.domain import GridWorld

    class Skewed(GridWorld):
        id = "Skewed-v0"
        specs = dataclasses.replace(GridWorld.specs, field_symmetry="d4")

        def lower_bound_fields(self, context, goal):  # admissible, but not symmetric
            lb = super().lower_bound_fields(context, goal)
            lb[..., 0, :] = 0.0
            return lb

        def lower_bound(self, problem, state, target):
            return 0.0 if state[0] == 0 else super().lower_bound(problem, state, target)

    with pytest.raises(DomainCheckError, match="field symmetry"):
        check_domain(Skewed())


def test_augmented_training_resumes_exactly_and_is_refused_where_it_does_not_hold(dataset, tmp_path):
    cfg = TrainConfig(**dict(TINY, model="field-unet", augment=True))
    wa, wb, _ = _weights_straight_and_resumed(dataset, tmp_path, cfg, stop_at=3)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    plain = train(dataset, tmp_path / "plain", TrainConfig(**dict(TINY, model="field-unet")), progress=False)
    aug = torch.load(tmp_path / "a" / "model.pt", weights_only=True)["model"]
    ref = torch.load(tmp_path / "plain" / "model.pt", weights_only=True)["model"]
    assert plain["steps"] == TINY["steps"]
    assert not all(torch.equal(aug[k], ref[k]) for k in aug)  # it did turn some batches
    with pytest.raises(ValueError, match="per-state model"):
        train(
            dataset,
            tmp_path / "c",
            TrainConfig(**dict(TINY, model="paper-cnn", augment=True)),
            progress=False,
        )


def test_a_symmetrized_field_is_exactly_equivariant(run, dataset):
    """Mean over the 8 turns: the field of a turned map is the turned field (also on a 17x23 map)."""
    from learnheur.domain import D4, d4_transform

    for size in (30, (17, 23)):
        grid = learnheur.make("GridWorld-v0", size=size)
        p = grid.sample_problem(np.random.default_rng(11))
        h = LearnedHeuristic(run, symmetrize=True)
        plain = LearnedHeuristic(run).field(grid, p)
        field = h.field(grid, p)
        assert h.forward_passes == (1 if size == 30 else 2)
        assert field.shape == plain.shape and not np.allclose(field, plain)
        occ = torch.from_numpy(p.context["occupancy"])
        for e in range(1, len(D4)):
            mark = torch.zeros(occ.shape)
            mark[p.goal] = 1
            goal = tuple(int(v) for v in torch.nonzero(d4_transform(mark, e))[0])
            turned = d4_transform(occ, e).numpy()
            tgrid = learnheur.make("GridWorld-v0", size=turned.shape)
            got = h.field(tgrid, tgrid.problem(turned, goal, goal))
            want = d4_transform(torch.from_numpy(field), e).numpy()
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_a_symmetrized_calibration_serves_only_a_symmetrized_heuristic(run, tmp_path):
    import shutil

    from learnheur.cli import main
    from learnheur.experiments.calibrate import CalibrationError

    ck = tmp_path / "run"
    shutil.copytree(run, ck)
    args = [
        "calibrate",
        "--checkpoint",
        str(ck),
        "--scenarios",
        "3",
        "--factors",
        "1.5",
        "--symmetrize",
        "--quiet",
    ]
    assert main(args) == 0
    h = LearnedHeuristic(ck, inflation="calibrated", symmetrize=True)
    assert h.calibration["symmetrize"] is True and "-d4" in h.name
    assert (ck / "calibration-d4.json").is_file() and not (ck / "calibration.json").exists()
    with pytest.raises(CalibrationError, match="no calibration"):
        LearnedHeuristic(ck, inflation="calibrated")  # the plain field has its own calibration
    assert main(args[:-2] + ["--quiet"]) == 0  # both live side by side
    assert LearnedHeuristic(ck, inflation="calibrated").calibration["symmetrize"] is False
    assert LearnedHeuristic(ck, inflation="calibrated", symmetrize=True).calibration["symmetrize"] is True


def test_d4_is_the_same_on_numpy_arrays_and_torch_tensors():
    from learnheur.domain import D4, d4_transform

    a = np.arange(2 * 5 * 7, dtype=np.float32).reshape(2, 5, 7)
    for e in range(len(D4)):
        np.testing.assert_array_equal(d4_transform(a, e), d4_transform(torch.from_numpy(a), e).numpy())


def test_without_torch_the_core_checks_and_searches_a_symmetric_domain():
    """check_domain's symmetry check is numpy only: a plugin author needs no torch to run it."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent(
        """
        import sys
        sys.modules["torch"] = None  # as if it were not installed
        import numpy as np
        import learnheur
        from learnheur.testing import check_domain
        grid = learnheur.make("GridWorld-v0")
        check_domain(grid)
        p = grid.sample_problem(np.random.default_rng(0))
        assert learnheur.astar(grid, p).found
        print("ok")
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


@pytest.mark.parametrize("cls", [FieldCNN, FieldUNet])
def test_batch_norm_fields_do_not_depend_on_their_batch_at_inference(cls):
    torch.manual_seed(0)
    net = cls(3, 1, width=8, norm="batch")
    x, hadm = torch.rand(3, 3, 17, 23), torch.rand(3, 1, 17, 23) * 10
    net.train()
    net(x, hadm).mean().backward()  # one training pass moves the running statistics
    net.eval()
    with torch.no_grad():
        together = net(x, hadm)
        alone = torch.cat([net(x[i : i + 1], hadm[i : i + 1]) for i in range(3)])
    assert torch.allclose(together, alone, atol=1e-5)
    with pytest.raises(ValueError, match="norm must be one of none, batch, group"):
        cls(3, 1, norm="layer")


def test_norm_travels_with_the_checkpoint_and_old_checkpoints_load_without_it(dataset, tmp_path):
    from learnheur.models.checkpoint import load_checkpoint, save_checkpoint
    from learnheur.models.training import load_model

    cfg = TrainConfig(**dict(TINY, model="field-unet", model_params={"width": 4, "norm": "batch"}))
    train(dataset, tmp_path / "bn", cfg, progress=False)
    model, meta = load_model(tmp_path / "bn")
    assert meta["model"]["params"]["norm"] == "batch" and not model.training
    assert isinstance(model.enc[0][0].norm, torch.nn.BatchNorm2d)
    # a run without the option records the constructor's default explicitly
    train(dataset, tmp_path / "plain", TrainConfig(**dict(TINY, model="field-unet")), progress=False)
    ckpt = load_checkpoint(tmp_path / "plain")
    norm = ckpt["metadata"]["model"]["params"]["norm"]
    assert norm == FieldUNet(3).norm
    # a checkpoint saved before the option existed had no normalisation, and loads as such
    legacy = FieldUNet(3, 1, width=4, norm="none")
    meta = dict(
        ckpt["metadata"], model={**ckpt["metadata"]["model"], "params": {"width": 4, "param": "factor"}}
    )
    save_checkpoint(tmp_path / "legacy.pt", meta, {"model": legacy.state_dict()})
    model, _ = load_model(tmp_path / "legacy.pt")
    assert model.norm == "none" and isinstance(model.enc[0][0].norm, torch.nn.Identity)


def test_a_run_begun_before_norm_existed_resumes_without_it(dataset, tmp_path):
    from learnheur.models.checkpoint import load_checkpoint, save_checkpoint

    cfg = TrainConfig(**dict(TINY, model="field-unet", model_params={"width": 4}))

    def interrupt(step):
        if step == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(dataset, tmp_path / "old", cfg, progress=False, _on_step=interrupt)
    # rewrite the checkpoint as an older learnheur wrote it: no norm in the params, no norm layers
    path = tmp_path / "old" / "checkpoint.pt"
    ckpt = load_checkpoint(path)
    params = {k: v for k, v in ckpt["metadata"]["model"]["params"].items() if k != "norm"}
    legacy = FieldUNet(3, 1, norm="none", **params)
    meta = dict(ckpt["metadata"], model={**ckpt["metadata"]["model"], "params": params})
    state = {k: ckpt[k] for k in ("step", "curves", "seconds")}
    state.update(model=legacy.state_dict(), optimizer=torch.optim.Adam(legacy.parameters()).state_dict())
    save_checkpoint(path, meta, state)
    train(dataset, tmp_path / "old", cfg, progress=False)
    final = load_checkpoint(tmp_path / "old")
    assert final["metadata"]["model"]["params"]["norm"] == "none" and final["metadata"]["steps_done"] == 6
    assert not any("running_mean" in k for k in final["model"])


def test_a_run_resumes_after_its_dataset_was_moved(dataset, tmp_path):
    import shutil

    cfg = TrainConfig(**TINY)
    moved = tmp_path / "data"
    shutil.copytree(dataset, moved)

    def interrupt(step):
        if step == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(moved, tmp_path / "run", cfg, progress=False, _on_step=interrupt)
    elsewhere = tmp_path / "elsewhere"
    moved.rename(elsewhere)
    summary = train(elsewhere, tmp_path / "run", cfg, progress=False)
    assert summary["steps"] == 6
    # the same weights as a run that never stopped, on the original folder
    train(dataset, tmp_path / "straight", cfg, progress=False)
    wa, wb = (torch.load(tmp_path / r / "model.pt", weights_only=True)["model"] for r in ("run", "straight"))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_queries_sharing_a_map_cache_each_get_their_own_goals_field(run, engine):
    # Problems made with with_endpoints share one cache (the map's graph, per-goal fields): a field or
    # value table cached for one goal must never serve a query to another goal.
    grid = learnheur.make("GridWorld-v0")
    base = grid.sample_problem(np.random.default_rng(5))
    free = [tuple(map(int, c)) for c in np.argwhere(~base.context["occupancy"])]
    rng = np.random.default_rng(0)
    queries = [tuple(free[i] for i in rng.choice(len(free), 2, replace=False)) for _ in range(6)]
    shared = LearnedHeuristic(run)
    for precompute in (None, False) if engine == "python" else (None,):  # compiled: array form only
        shared.precompute = precompute
        for s, g in queries:
            q = base.with_endpoints(s, g)
            if not learnheur.astar(grid, q).found:
                continue
            alone = grid.problem(base.context["occupancy"], s, g)  # a cache of its own
            fresh = LearnedHeuristic(run, precompute=precompute)
            a = learnheur.astar(grid, q, heuristic=BoundedHeuristic(shared, 3.0), engine=engine)
            b = learnheur.astar(grid, alone, heuristic=BoundedHeuristic(fresh, 3.0), engine=engine)
            assert (a.expanded, a.cost, a.path) == (b.expanded, b.cost, b.path)
            assert shared.bind(grid, q)([g])[0] == pytest.approx(fresh.bind(grid, alone)([g])[0])


@pytest.mark.parametrize("param", ["factor", "ratio", "absolute"])
@pytest.mark.parametrize("channels_last", [False, True])
def test_the_inference_output_is_the_training_output(param, channels_last):
    # without autograd the parametrised output takes a faster path (layout, in-place arithmetic); it
    # must give the same floats as the path training differentiates, non-finite bounds included
    torch.manual_seed(3)
    model = FieldUNet(6, 5, width=4, param=param).eval()
    x = torch.rand(2, 6, 19, 22)
    h = torch.rand(2, 5, 19, 22) * 20
    h[0, 1, 3, 4], h[1, 2, 5, 6], h[1, 0, 0, 0] = float("inf"), float("nan"), -float("inf")
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
        x = x.contiguous(memory_format=torch.channels_last)
    with torch.enable_grad():
        slow = model(x, h).detach()
    with torch.no_grad():
        fast = model(x, h)
    assert torch.equal(fast, slow)
    assert torch.isfinite(fast).all()

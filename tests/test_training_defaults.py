"""The short path is the good path: per-domain training defaults, calibration recorded by the run and
applied by ``LearnedHeuristic(run)``, and the eps bound by default."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import learnheur  # noqa: E402
from learnheur.cli import main  # noqa: E402
from learnheur.data import generate  # noqa: E402
from learnheur.data.generation import scenario_rng  # noqa: E402
from learnheur.experiments.calibrate import cost_ratio_bound  # noqa: E402
from learnheur.explore import BackwardPHS  # noqa: E402
from learnheur.heuristics import LearnedHeuristic  # noqa: E402
from learnheur.models import TrainConfig, train  # noqa: E402
from learnheur.models.training import PRESETS  # noqa: E402


def test_auto_preset_picks_the_measured_configuration_per_domain():
    grid = learnheur.make("GridWorld-v0")
    cfg = TrainConfig().resolved(grid)
    assert (cfg.model, cfg.steps, cfg.batch_size, cfg.lr_schedule) == ("field-unet", 3600, 32, "cosine")
    assert cfg.augment and cfg.symmetrize and cfg.calibrate  # the grid declares its D4 symmetry
    assert cfg.model_params == {}
    di = learnheur.make("DoubleIntegrator-v0")
    cfg = TrainConfig().resolved(di)
    assert cfg.model == "field-unet" and cfg.calibrate
    # it claims the symmetry (its velocity slots turn with the map), but the preset leaves it off
    # (specs.field_augment, measured); asked for, it is on
    assert not cfg.augment and not cfg.symmetrize
    cfg = TrainConfig(augment=True, symmetrize=True).resolved(di)
    assert cfg.augment and cfg.symmetrize
    assert cfg.model_params == {}  # see_base was measured and did not help
    # the per-model batch rule lives in the library, not the CLI
    assert TrainConfig(model="paper-cnn").resolved(grid).batch_size == 1024
    assert TrainConfig(model="field-cnn").resolved(grid).batch_size == 32


def test_paper_preset_is_the_papers_configuration():
    cfg = TrainConfig(preset="paper").resolved(learnheur.make("GridWorld-v0"))
    assert (cfg.model, cfg.steps, cfg.batch_size, cfg.lr, cfg.loss_a) == ("paper-cnn", 4096, 1024, 1e-3, -2.5)
    assert (cfg.lr_schedule, cfg.augment, cfg.calibrate, cfg.symmetrize) == ("constant", False, False, False)
    assert set(PRESETS) == {"auto", "paper"}


def test_explicit_options_win_over_the_preset():
    cfg = TrainConfig(steps=7, augment=False, calibrate=False).resolved(learnheur.make("GridWorld-v0"))
    assert (cfg.steps, cfg.augment, cfg.calibrate) == (7, False, False)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"preset": "fast"}, "preset must be one of"),
        ({"steps": 0}, "steps must be >= 1"),
        ({"lr_schedule": "linear"}, "lr_schedule"),
        ({"calibration_eps": 0.5}, "calibration_eps"),
        ({"calibration_confidence": 1.0}, "calibration_confidence must be in"),
        ({"calibration_predict": 100}, "calibration_predict must be a number of problems >= 1, with a"),
        ({"calibration_confidence": 0.9, "calibration_predict": 0}, "calibration_predict must be"),
        ({"calibration_bound": "t"}, "calibration_bound must be 'normal' or 'bootstrap-t'"),
    ],
)
def test_bad_configurations_name_the_option(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**kwargs).validate()


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("defaults")
    grid = learnheur.make("GridWorld-v0")
    generate(grid, BackwardPHS(4.25), scenarios=12, seed=1, out=root / "data", workers=1, progress=False)
    cfg = TrainConfig(steps=4, batch_size=4, eval_every=2, calibration_scenarios=6)
    summary = train(root / "data", root / "run", cfg, progress=False)
    return root, summary


def test_a_default_run_calibrates_on_validation_scenarios_and_records_it(default_run):
    root, summary = default_run
    run = root / "run"
    record = json.loads((run / "heuristic.json").read_text())
    assert record == {
        "inflation": "calibrated",
        "symmetrize": True,
        "factor": summary["calibration"]["factor"],
        "clip": "h_adm",  # a grid's field builds on h_adm itself: one clip to calibrate
    }
    assert not (run / "calibration-d4-base.json").exists()
    cal = json.loads((run / "calibration-d4.json").read_text())
    assert cal["seed"] == 2000 and cal["scenarios"] == 6 and cal["symmetrize"] is True
    h = LearnedHeuristic(run)  # applies what the run recorded
    assert h.symmetrize and h.inflation == cal["factor"] and h.inflation_from_run
    raw = LearnedHeuristic(run, inflation=1, symmetrize=False)  # opting out
    assert raw.inflation == 1.0 and not raw.symmetrize
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(77))
    assert np.allclose(h.field(grid, p), LearnedHeuristic(run, inflation=1).field(grid, p))
    res = learnheur.astar(grid, p, h, eps=2.0)
    assert res.cost <= 2.0 * learnheur.astar(grid, p).cost


def test_a_run_calibrates_with_the_bound_it_is_given(default_run, tmp_path):
    """``calibration_confidence``, ``calibration_predict`` and ``calibration_bound`` reach the run's
    calibration: the same problems and expansions as the default run's, each factor held to the
    bootstrap's prediction bound of its own ratios."""
    root, _ = default_run
    cfg = TrainConfig(
        steps=4,
        batch_size=4,
        eval_every=2,
        calibration_scenarios=6,
        calibration_confidence=0.9,
        calibration_predict=100,
        calibration_bound="bootstrap-t",
    )
    train(root / "data", tmp_path / "run", cfg, progress=False)
    mean_only = json.loads((root / "run" / "calibration-d4.json").read_text())
    cal = json.loads((tmp_path / "run" / "calibration-d4.json").read_text())
    assert cal["confidence"] == 0.9 and cal["predict"] == 100 and mean_only["confidence"] is None
    assert cal["bound_method"] == "bootstrap-t"
    grid = learnheur.make("GridWorld-v0")
    problems = [grid.sample_problem(scenario_rng(2000, i)) for i in range(6)]
    h = LearnedHeuristic(tmp_path / "run", inflation=1.0, symmetrize=True)
    ratios = [learnheur.astar(grid, p, h, eps=2.0).cost / learnheur.astar(grid, p).cost for p in problems]
    for a, b in zip(mean_only["table"], cal["table"]):
        assert a["expanded_total"] == b["expanded_total"] and a["cost_ratio_mean"] == b["cost_ratio_mean"]
    want = cost_ratio_bound(ratios, 0.9, 100, "bootstrap-t")
    assert cal["table"][0]["factor"] == 1.0 and cal["table"][0]["cost_ratio_bound"] == pytest.approx(want[2])
    chosen = next(r for r in cal["table"] if r["factor"] == cal["factor"])
    assert not cal["met"] or chosen["cost_ratio_bound"] <= 1.01 + 1e-9


def test_the_cli_trains_with_no_flags_and_evaluate_reads_the_domain_from_the_run(
    default_run, tmp_path, capsys
):
    root, _ = default_run
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(root / "run"),
                "--scenarios",
                "3",
                "--seed",
                "31",
                "--eps",
                "2",
                "--no-oracle",
                "--out",
                str(tmp_path / "ev"),
                "--quiet",
            ]
        )
        == 0
    )
    rows = json.loads((tmp_path / "ev" / "results.json").read_text())["rows"]
    names = {r["heuristic"] for r in rows}
    assert any(n.startswith("run-d4x") for n in names), names  # calibrated and symmetrised by default


def test_a_di_run_is_evaluated_on_its_own_domain_without_domain_flags(tmp_path):
    di = learnheur.make("DoubleIntegrator-v0", size=12)
    generate(di, BackwardPHS(2.0), scenarios=8, seed=1, out=tmp_path / "data", workers=1, progress=False)
    train(
        tmp_path / "data",
        tmp_path / "run",
        TrainConfig(steps=2, batch_size=2, calibrate=False),
        progress=False,
    )
    assert (
        main(
            [
                "calibrate",
                "--checkpoint",
                str(tmp_path / "run"),
                "--scenarios",
                "3",
                "--factors",
                "1.2",
                "--quiet",
            ]
        )
        == 0
    )
    cal = json.loads((tmp_path / "run" / "calibration.json").read_text())
    assert cal["domain"]["id"] == "DoubleIntegrator-v0" and cal["domain"]["params"]["size"] == [12, 12]


def test_each_default_has_one_source_of_truth(tmp_path, capsys):
    import inspect

    from learnheur.experiments.calibrate import DEFAULT_CONFIDENCE, calibrate_inflation
    from learnheur.experiments.reproduce import ReproduceConfig
    from learnheur.explore import BackwardPHS
    from learnheur.explore.explorers import DEFAULT_K_EXPL

    assert BackwardPHS().k_expl == DEFAULT_K_EXPL == ReproduceConfig().k_expl == 4.25
    assert (
        main(
            [
                "generate",
                "--scenarios",
                "1",
                "--size",
                "6",
                "--out",
                str(tmp_path / "d"),
                "--workers",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    manifest = json.loads((tmp_path / "d" / "manifest.json").read_text())
    assert manifest["explorer"]["params"]["k_expl"] == DEFAULT_K_EXPL
    default = inspect.signature(calibrate_inflation).parameters["confidence"].default
    assert default == DEFAULT_CONFIDENCE == ReproduceConfig().calibration_confidence

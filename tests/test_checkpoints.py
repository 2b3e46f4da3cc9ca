"""Checkpoint files refuse everything that is not what they claim, with one line naming the problem."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import learnheur  # noqa: E402
from learnheur.cli import main  # noqa: E402
from learnheur.data import generate  # noqa: E402
from learnheur.explore import BackwardPHS  # noqa: E402
from learnheur.heuristics import LearnedHeuristic  # noqa: E402
from learnheur.heuristics.calibration import CalibrationError  # noqa: E402
from learnheur.models import CheckpointError, TrainConfig, load_model, train  # noqa: E402
from learnheur.models.checkpoint import CHECKPOINT_FORMAT, checksum_path, save_checkpoint  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("ck")
    generate(
        learnheur.make("GridWorld-v0"),
        BackwardPHS(2.0),
        scenarios=6,
        seed=2,
        out=root / "d",
        workers=1,
        progress=False,
    )
    cfg = TrainConfig(
        model="field-cnn",
        steps=2,
        batch_size=2,
        eval_every=1,
        calibrate=False,
        augment=False,
        symmetrize=False,
        model_params={"width": 4},
    )
    train(root / "d", root / "run", cfg, progress=False)
    return root / "run"


def _copy(run, tmp_path):
    import shutil

    dst = tmp_path / "run"
    shutil.copytree(run, dst)
    return dst


def test_a_checkpoint_carries_its_checksum_and_a_tampered_file_is_refused(run, tmp_path):
    run = _copy(run, tmp_path)
    assert checksum_path(run / "model.pt").read_text().strip()
    data = bytearray((run / "model.pt").read_bytes())
    data[-10] ^= 0xFF
    (run / "model.pt").write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"does not match its checksum model\.pt\.sha256"):
        LearnedHeuristic(run)


def test_a_text_file_named_model_pt_is_one_line_naming_the_file(tmp_path):
    (tmp_path / "model.pt").write_text("hello")
    with pytest.raises(CheckpointError) as err:
        LearnedHeuristic(tmp_path)
    msg = str(err.value)
    assert "is not a learnheur checkpoint" in msg and str(tmp_path / "model.pt") in msg
    assert "\n" not in msg and "weights_only=False" not in msg


def _resave(run, tmp_path, mutate):
    run = _copy(run, tmp_path)
    ck = torch.load(run / "model.pt", weights_only=True)
    mutate(ck)
    extra = {k: v for k, v in ck.items() if k not in ("format", "format_version", "metadata")}
    save_checkpoint(run / "model.pt", ck["metadata"], extra)
    if "format_version" in ck and ck["format_version"] != 1:  # write the odd version itself
        torch.save(ck, run / "model.pt")
        checksum_path(run / "model.pt").unlink()
    return run


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda ck: ck["metadata"].pop("encoder"), "metadata lacks encoder"),
        (lambda ck: ck.update(format_version=99), "format version 99, this learnheur reads 1"),
        (lambda ck: ck["model"].update({"stem.weight": torch.zeros(2, 2, 1, 1)}), "weights do not fit"),
        (lambda ck: ck["metadata"]["model"].update(name="no-such-net"), "does not build a model"),
        (lambda ck: ck.pop("model"), "holds no model weights"),
    ],
)
def test_a_damaged_checkpoint_raises_a_checkpoint_error_naming_the_problem(run, tmp_path, mutate, message):
    bad = _resave(run, tmp_path, mutate)
    with pytest.raises(CheckpointError, match=message):
        load_model(bad)


def test_not_our_format_marker_is_refused(run, tmp_path):
    torch.save({"format": "something-else"}, tmp_path / "model.pt")
    with pytest.raises(CheckpointError, match="no learnheur format marker"):
        load_model(tmp_path)
    assert CHECKPOINT_FORMAT == "learnheur-checkpoint"


def test_a_malformed_calibration_file_is_refused(run, tmp_path):
    run = _copy(run, tmp_path)
    (run / "calibration.json").write_text("{not json")
    with pytest.raises(CalibrationError, match="not a learnheur calibration file"):
        LearnedHeuristic(run, inflation="calibrated")
    (run / "calibration.json").write_text(json.dumps({"factor": 1.2}))
    with pytest.raises(CalibrationError, match="not a learnheur calibration file"):
        LearnedHeuristic(run, inflation="calibrated")


def test_a_malformed_run_record_is_refused(run, tmp_path):
    run = _copy(run, tmp_path)
    (run / "heuristic.json").write_text("[1, 2]")
    with pytest.raises(CheckpointError, match="not a valid learnheur run record"):
        LearnedHeuristic(run)


def test_the_cli_reports_a_bad_checkpoint_in_one_line(tmp_path, capsys):
    (tmp_path / "model.pt").write_text("hello")
    code = main(["evaluate", "--checkpoint", str(tmp_path), "--scenarios", "1", "--out", str(tmp_path / "e")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "is not a learnheur checkpoint" in err


def test_a_checkpoint_for_another_map_size_names_it(run):
    h = LearnedHeuristic(run)
    grid = learnheur.make("GridWorld-v0", connectivity=8)
    p = grid.sample_problem(np.random.default_rng(0))
    with pytest.raises(CheckpointError, match="connectivity"):
        learnheur.astar(grid, p, h, eps=2)

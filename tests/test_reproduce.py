"""The learning verbs of the command line, and `learnheur reproduce --quick` end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("torch")
pytest.importorskip("matplotlib")


def cli(*args):
    return subprocess.run([sys.executable, "-m", "learnheur.cli", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    assert (
        cli(
            "generate",
            "--scenarios",
            "8",
            "--k-expl",
            "2",
            "--out",
            str(root / "data"),
            "--workers",
            "1",
            "--quiet",
        ).returncode
        == 0
    )
    res = cli(
        "train",
        "--data",
        str(root / "data"),
        "--steps",
        "4",
        "--batch-size",
        "16",
        "--eval-every",
        "2",
        "--out",
        str(root / "run"),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["steps"] == 4
    return root


def test_evaluate_cli_writes_results(trained):
    out = trained / "eval"
    res = cli(
        "evaluate",
        "--checkpoint",
        str(trained / "run"),
        "--scenarios",
        "4",
        "--seed",
        "77",
        "--eps",
        "1,2",
        "--out",
        str(out),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    rows = json.loads((out / "results.json").read_text())["rows"]
    assert {r["heuristic"] for r in rows} == {"h_adm", "oracle", "run"}


@pytest.mark.parametrize(
    "args, message",
    [
        (["--size", "20"], "map size / input shape [3, 30, 30] vs [3, 20, 20]"),
        (["--eps", "0.5"], "every --eps value must be a finite number >= 1"),
        (["--eps", "2,inf"], "every --eps value must be a finite number >= 1"),
        (["--inflation", "x"], "--inflation takes a number >= 1 or 'calibrated'"),
        (["--inflation", "calibrated"], "no calibration for"),
        (["--device", "cuda"], "sees no CUDA GPU"),
    ],
)
def test_evaluate_cli_bad_input(trained, args, message):
    import torch

    if "cuda" in args and torch.cuda.is_available():
        pytest.skip("a GPU is present")
    res = cli("evaluate", "--checkpoint", str(trained / "run"), "--out", str(trained / "x"), "--quiet", *args)
    assert res.returncode == 2 and message in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_train_cli_bad_input(trained, tmp_path):
    res = cli("train", "--data", str(tmp_path), "--out", str(tmp_path / "r"), "--quiet")
    assert res.returncode == 2 and "no manifest.json" in res.stderr
    res = cli(
        "train", "--data", str(trained / "data"), "--model", "resnet", "--out", str(tmp_path / "r"), "--quiet"
    )
    assert res.returncode == 2 and "unknown model 'resnet'" in res.stderr


def test_reproduce_quick_end_to_end(tmp_path):
    out = tmp_path / "paper"
    res = cli("reproduce", "--quick", "--out", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    results = json.loads((out / "results.json").read_text())
    names = {r["heuristic"] for r in results["rows"]}
    # h_FIELD: the map-shaped model; h_FIELD_CAL: the same, inflated by the factor chosen on held-out data
    assert names == {"h_adm", "oracle", "h_VAN", "h_PHS", "h_FIELD", "h_FIELD_CAL"}
    cal = results["calibration"]
    assert cal["seed"] == 2000 and cal["eps"] == 2.0 and cal["factor"] >= 1 and cal["confidence"] == 0.9
    assert json.loads((out / "runs" / "field" / "calibration.json").read_text())["factor"] == cal["factor"]
    assert all(r["cost_ratio_max"] <= r["eps"] + 1e-9 for r in results["rows"])
    assert results["datasets"]["phs"]["samples"] > 5 * results["datasets"]["van"]["samples"]
    report = (out / "report.md").read_text()
    assert report.count("**supported**") + report.count("**not supported**") == 5
    assert "h_FIELD, trained on D_PHS" in report and "h_FIELD_CAL, the same model inflated by" in report
    for png in ("loss.png", "path_length.png", "explored_nodes.png", "example_search.png", "exploration.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Running it again resumes every stage instead of redoing it, and a changed configuration is refused.
    again = cli("reproduce", "--quick", "--out", str(out), "--quiet")
    assert again.returncode == 0
    other = cli("reproduce", "--quick", "--steps", "3", "--out", str(out), "--quiet")
    assert other.returncode == 2 and "another configuration" in other.stderr

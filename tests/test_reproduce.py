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
        "--preset",
        "paper",  # the per-state CNN, tied to 30x30 maps (what the bad-input cases below rely on)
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
        (["--inflation", "x"], "--inflation takes auto, a number > 0 or 'calibrated'"),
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
    # the chosen factor follows the rule: fewest expansions among the factors within the cost target
    # (measured on the held-out seed, never the test seed), else the cheapest
    assert cal["seed"] == 2000 != results["config"]["test_seed"]
    table = {r["factor"]: r for r in cal["table"]}
    ok = [r for r in cal["table"] if r["cost_ratio_bound"] <= cal["target_cost"] + 1e-9]
    want = min(ok, key=lambda r: (r["expanded_total"], r["factor"])) if ok else None
    assert cal["met"] == bool(ok)
    if want is not None:
        assert cal["factor"] == want["factor"]
    assert set(table) == {1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.75, 2.0}
    assert json.loads((out / "runs" / "field" / "calibration.json").read_text())["factor"] == cal["factor"]
    assert all(r["cost_ratio_max"] <= r["eps"] + 1e-9 for r in results["rows"])
    ratio = results["datasets"]["phs"]["samples"] / results["datasets"]["van"]["samples"]
    assert ratio > 5
    report = (out / "report.md").read_text()
    # each verdict is the one the numbers call for
    claim1 = next(line for line in report.splitlines() if line.startswith("1. "))
    assert ("**supported**" in claim1) == (ratio >= 8)
    phs = next(r for r in results["rows"] if r["heuristic"] == "h_PHS" and r["eps"] == 2.0)
    claim3 = next(line for line in report.splitlines() if line.startswith("3. "))
    assert ("**supported**" in claim3) == (phs["expanded_ratio_total"] < 1)
    assert "h_FIELD, trained on D_PHS" in report and "h_FIELD_CAL, the same model inflated by" in report
    for png in ("loss.png", "path_length.png", "explored_nodes.png", "example_search.png", "exploration.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Running it again resumes every stage instead of redoing it (no dataset shard, checkpoint or result
    # is written again), and a changed configuration is refused.
    kept = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.suffix in (".npz", ".pt")}
    again = cli("reproduce", "--quick", "--out", str(out), "--quiet")
    assert again.returncode == 0
    assert kept and all(p.stat().st_mtime_ns == t for p, t in kept.items())
    other = cli("reproduce", "--quick", "--steps", "3", "--out", str(out), "--quiet")
    assert other.returncode == 2 and "another configuration" in other.stderr

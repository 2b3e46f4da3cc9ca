"""The command line: its verbs, its summary, and one clear line for every bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from learnheur.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "learnheur.cli", *args], capture_output=True, text=True)


def test_domains(capsys):
    assert main(["domains"]) == 0
    assert "GridWorld-v0" in capsys.readouterr().out.split()


def test_generate_writes_a_manifest_and_prints_a_summary(tmp_path, capsys):
    out = tmp_path / "phs"
    assert (
        main(
            [
                "generate",
                "--explorer",
                "phs",
                "--k-expl",
                "2",
                "--scenarios",
                "7",
                "--seed",
                "1",
                "--size",
                "10x14",
                "--out",
                str(out),
                "--workers",
                "1",
                "--quiet",
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    manifest = json.loads((out / "manifest.json").read_text())
    import learnheur

    expected = learnheur.make("GridWorld-v0", size=(10, 14)).params()  # what the options asked for
    assert manifest["domain"] == {"id": "GridWorld-v0", "params": expected}
    assert manifest["explorer"]["params"]["k_expl"] == 2.0
    assert manifest["scenarios"] == summary["problems"] == 7
    assert manifest["samples"] == summary["samples"] and manifest["exact_samples"] == summary["exact_samples"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--domain", "Nope-v0"], "unknown domain 'Nope-v0'"),
        (["--density", "2"], "density must be in [0, 1)"),
        (["--connectivity", "5"], "connectivity must be 4 or 8"),
        (
            ["--explorer", "dijkstra", "--k-expl", "4.25"],
            "--k-expl and --no-open apply to --explorer phs only",
        ),
        (["--scenarios", "0"], "scenarios must be >= 1"),
        (["-p", "colour=red"], "takes no parameter 'colour'"),
        (["--size", "4", "--density", "0.97", "-p", "max_resample=5"], "could not sample"),
    ],
)
def test_bad_input_exits_non_zero_with_one_line(tmp_path, args, message):
    res = run("generate", "--out", str(tmp_path / "x"), "--workers", "1", "--quiet", *args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in res.stderr


def test_malformed_map_file(tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 3\nwidth 3\nmap\n...\n")
    res = run("generate", "--map", str(bad), "--out", str(tmp_path / "x"))
    assert res.returncode == 2 and "height 3 but the map has 1 rows" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_bad_size_is_an_argparse_error(tmp_path):
    res = run("generate", "--size", "3x4x5", "--out", str(tmp_path))
    assert res.returncode == 2 and "size must be N or HxW" in res.stderr


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A dataset and a run trained on it (a per-state model, two steps)."""
    root = tmp_path_factory.mktemp("cli")
    assert (
        main(
            [
                "generate",
                "--scenarios",
                "6",
                "--k-expl",
                "2",
                "--out",
                str(root / "d"),
                "--workers",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "train",
                "--data",
                str(root / "d"),
                "--preset",
                "paper",
                "--steps",
                "2",
                "--batch-size",
                "16",
                "--out",
                str(root / "r"),
                "--quiet",
            ]
        )
        == 0
    )
    return root


def _one_line(res, message):
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in res.stderr, res.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["calibrate", "--checkpoint", "{root}/nowhere"], "no such checkpoint"),
        (["calibrate", "--checkpoint", "pretrained:gridworld-4"], "shipped with learnheur and read-only"),
        (["evaluate", "--checkpoint", "pretrained:nope", "--out", "{root}/e"], "no pretrained model 'nope'"),
        (["calibrate", "--checkpoint", "{root}/r", "--eps", "0.5"], "eps must be a finite number >= 1"),
        (
            ["calibrate", "--checkpoint", "{root}/r", "--factors", "1,x"],
            "--factors takes comma-separated numbers",
        ),
        (["calibrate", "--checkpoint", "{root}/r", "--factors", "1,0"], "every --factors value must be a finite number > 0"),
        (["calibrate", "--checkpoint", "{root}/r", "--predict", "100"], "predict needs a confidence"),
        (
            ["calibrate", "--checkpoint", "{root}/r", "--confidence", "0.9", "--predict", "0"],
            "predict must be a number of problems >= 1",
        ),
        (
            ["calibrate", "--checkpoint", "{root}/r", "--domain", "DoubleIntegrator-v0"],
            "trained for another setting",
        ),
        (["train", "--data", "{root}/nowhere", "--out", "{root}/x"], "nowhere"),
        (["train", "--data", "{root}/r", "--out", "{root}/x"], "manifest"),
        (["train", "--data", "{root}/d", "--steps", "0", "--out", "{root}/x"], "steps must be >= 1"),
        (["train", "--data", "{root}/d", "--model", "resnet", "--out", "{root}/x"], "unknown model 'resnet'"),
        (["evaluate", "--checkpoint", "{root}/r", "--eps", "0.9", "--out", "{root}/e"], "every --eps value"),
        (["reproduce", "--out", "{root}/p", "--eps", "0"], "every --eps value"),
        (["reproduce", "--out", "{root}/p", "--domain", "Nope-v0"], "unknown domain 'Nope-v0'"),
        (["plan", "{root}/nowhere.map"], "no such map file"),
        (["plan", "generated:rooms:32", "--eps", "0.5"], "--eps must be a finite number >= 1"),
        (["plan", "generated:rooms:32", "--heuristic", "{root}/nowhere"], "neither h_adm"),
    ],
)
def test_bad_input_of_every_command_is_one_line(tiny, args, message):
    _one_line(run(*[a.format(root=tiny) for a in args]), message)


def test_an_internal_bug_shows_its_traceback_and_exits_1(tmp_path):
    code = (
        "import sys, learnheur.cli as c\n"
        "def boom(args): raise KeyError('internal')\n"
        "c._cmd_domains = boom\n"
        "p = c.build_parser\n"
        "def build():\n"
        "    parser = p()\n"
        "    parser._subparsers._group_actions[0].choices['domains'].set_defaults(func=boom)\n"
        "    return parser\n"
        "c.build_parser = build\n"
        "sys.exit(c.main(['domains']))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 1 and "Traceback" in res.stderr and "KeyError: 'internal'" in res.stderr


def test_plan_on_a_generated_map_prints_the_table_and_draws_both_searches(tmp_path, capsys):
    png = tmp_path / "plan.png"
    assert (
        main(
            [
                "plan",
                "generated:rooms:24",
                "--heuristic",
                "oracle",
                "--queries",
                "4",
                "--png",
                str(png),
                "--json",
                str(tmp_path / "plan.json"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "4 queries on generated:rooms:24" in out and "weighted A*" in out
    assert png.read_bytes()[:4] == b"\x89PNG"
    report = json.loads((tmp_path / "plan.json").read_text())
    assert report["totals"]["heuristics"]["oracle"]["cost_max"] <= 2.0
    assert report["totals"]["heuristics"]["oracle"]["expanded_ratio"] <= 1.0

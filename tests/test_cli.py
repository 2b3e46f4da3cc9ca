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
    assert manifest["domain"] == {"id": "GridWorld-v0", "params": manifest["domain"]["params"]}
    assert manifest["domain"]["params"]["size"] == [10, 14]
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

"""The scripts in examples/ run as a user runs them (small sizes), and write what they promise."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
ROOM = (
    Path(os.environ.get("LEARNHEUR_SHARED_DATA", REPO.parent / "shared" / "data"))
    / "movingai/mapf/room-32-32-4.map"
)


def run(script: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return out


def is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_explore_one_scenario(tmp_path):
    out = run("gridworld/explore_one_scenario.py", cwd=tmp_path)
    assert "A*: cost" in out.stdout


@pytest.fixture(scope="module")
def field_run(tmp_path_factory):
    pytest.importorskip("torch")
    import learnheur
    from learnheur.data import generate
    from learnheur.explore import BackwardPHS
    from learnheur.models import TrainConfig, train

    work = tmp_path_factory.mktemp("example-model")
    grid = learnheur.make("GridWorld-v0")
    generate(grid, BackwardPHS(2.0), scenarios=8, seed=3, out=work / "d", workers=1, progress=False)
    train(
        work / "d",
        work / "r",
        TrainConfig(model="field-unet", steps=4, batch_size=4, eval_every=2),
        progress=False,
    )
    return work / "r"


def test_plan_with_ompl(field_run, tmp_path):
    pytest.importorskip("ompl")
    pytest.importorskip("matplotlib")
    from oracles import shared_file

    shared_file("movingai/mapf/room-32-32-4.map")
    png = tmp_path / "ompl.png"
    out = run(
        "gridworld/plan_with_ompl.py",
        "--checkpoint",
        str(field_run),
        "--map",
        str(ROOM),
        "--time",
        "0.2",
        "--out",
        str(png),
        cwd=tmp_path,
    )
    assert "calibration:" in out.stdout and is_png(png)


def test_double_integrator_train_and_plan(tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("matplotlib")
    out = run(
        "double_integrator/train_and_plan.py",
        "--scenarios",
        "6",
        "--steps",
        "3",
        "--out",
        str(tmp_path / "di"),
        cwd=tmp_path,
    )
    assert "learned:" in out.stdout and is_png(tmp_path / "di" / "trajectory.png")


def test_generate_on_dask(tmp_path):
    pytest.importorskip("dask.distributed")
    out = run(
        "gridworld/generate_on_dask.py",
        "--scenarios",
        "8",
        "--workers",
        "1",
        "--out",
        str(tmp_path / "d"),
        cwd=tmp_path,
    )
    assert "samples" in out.stdout


def test_plan_highway(tmp_path):
    out = run("driving/plan_highway.py", "--png", "hw.png", cwd=tmp_path)
    assert "A*: arrival at step" in out.stdout and is_png(tmp_path / "hw.png")


def test_plan_commonroad(tmp_path):
    """The ZAM tutorial scenario (9 steps), with its animation and its solution file."""
    scenario = ROOM.parents[2] / "commonroad" / "ZAM_Tutorial-1_2_T-1.xml"
    out = run("driving/plan_commonroad.py", str(scenario), "--png", "cr.png", "--gif", "cr.gif", cwd=tmp_path)
    assert "collision_free=True, on_road=True, goal_reached=True" in out.stdout
    assert is_png(tmp_path / "cr.png") and (tmp_path / "cr.gif").read_bytes()[:3] == b"GIF"
    assert list(tmp_path.glob("solution_*.xml"))  # named by the scenario id the file holds


def test_many_queries_on_one_map(tmp_path):
    pytest.importorskip("torch")
    from oracles import shared_file

    shared_file("movingai/mapf/room-32-32-4.map")
    png = tmp_path / "landmarks.png"
    out = run(
        "gridworld/many_queries_on_one_map.py",
        "--map",
        str(ROOM),
        "--queries",
        "8",
        "--landmarks",
        "8",
        "--out",
        str(png),
        cwd=tmp_path,
    )
    assert "landmarks (8)" in out.stdout and "model + safeguard" in out.stdout and is_png(png)
    ratio = float(out.stdout.split("landmarks (8)")[1].split("expansions")[1].split("x")[0])
    assert ratio < 1.0  # a room map: the landmarks see its walls

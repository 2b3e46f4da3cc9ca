"""``learnheur plan`` with the shipped model on every shared map: a table, a PNG, every path checked
against an independent BFS optimum and the eps bound."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from oracles import SHARED_DATA, bfs_distances, shared_file  # noqa: E402

from learnheur import pretrained  # noqa: E402
from learnheur.cli import main  # noqa: E402
from learnheur_gridworld import load_movingai_map, load_mpd  # noqa: E402

MAPS = [
    "movingai/cities/Berlin_0_256.map",
    "movingai/da2/ht_chantry.map",
    "movingai/dao/arena2.map",
    "movingai/dao/den312d.map",
    "movingai/mapf/empty-32-32.map",
    "movingai/mapf/maze-32-32-2.map",
    "movingai/mapf/random-32-32-20.map",
    "movingai/mapf/room-32-32-4.map",
    "movingai/mazes/maze512-8-0.map",
    "movingai/random/random512-25-0.map",
    "movingai/rooms/32room_000.map",
    "mpd/forest_032_moore_c8.npz",
    "mpd/gaps_and_forest_032_moore_c8.npz",
    "mpd/mazes_032_moore_c8.npz",
    "mpd/single_bugtrap_032_moore_c8.npz",
]


def test_every_shared_map_is_listed():
    shared_file(MAPS[0])  # skips without the shared folder (fails under CI, which always has it)
    found = sorted(
        str(p.relative_to(SHARED_DATA)) for p in SHARED_DATA.rglob("*") if p.suffix in (".map", ".npz")
    )
    assert found == sorted(MAPS)


def test_the_shipped_model_loads_with_its_recorded_calibration():
    assert "gridworld-4" in pretrained.names()
    h = pretrained.load("gridworld-4")
    assert h.symmetrize and h.inflation >= 1 and h.inflation_from_run
    assert "Licence" in pretrained.card("gridworld-4")
    with pytest.raises(ValueError, match="no pretrained model 'nope'; learnheur ships ") as err:
        pretrained.load("nope")
    assert str(err.value).endswith(", ".join(pretrained.names()))  # every choice, named


@pytest.mark.parametrize("rel", MAPS)
def test_plan_with_the_shipped_model(rel, tmp_path, capsys):
    path = shared_file(rel)
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    code = main(["plan", str(path), "--queries", "6", "--eps", "2", "--json", str(out), "--png", str(png)])
    assert code == 0
    assert "pretrained:gridworld-4" in capsys.readouterr().out
    assert png.read_bytes()[:4] == b"\x89PNG"
    report = json.loads(out.read_text())
    occ = load_movingai_map(path) if path.suffix == ".map" else load_mpd(path, "test")[0][0]
    for row in report["rows"]:
        start, goal = tuple(row["start"]), tuple(row["goal"])
        optimum = bfs_distances(occ, start)[goal]
        assert row["cost_h_adm"] == optimum
        assert optimum <= row["cost_pretrained:gridworld-4"] <= 2 * optimum + 1e-9
    assert np.isfinite(report["totals"]["heuristics"]["pretrained:gridworld-4"]["expanded_ratio"])


def test_the_readme_main_job_shows_the_learned_heuristic_winning(tmp_path, capsys):
    """README quick start, command 1 (at the same scale): fewer expansions than Manhattan and weighted A*."""
    out = tmp_path / "plan.json"
    assert (
        main(
            [
                "plan",
                "generated:random:30",
                "--queries",
                "100",
                "--json",
                str(out),
                "--png",
                str(tmp_path / "plan.png"),
            ]
        )
        == 0
    )
    t = json.loads(out.read_text())["totals"]["heuristics"]
    learned, weighted = t["pretrained:gridworld-4"], t["weighted A* (w=2)"]
    assert learned["expanded_ratio"] < min(0.7, weighted["expanded_ratio"])
    assert learned["cost_mean"] <= 1.01 and learned["cost_max"] <= 2.0
    # and the strongest hand-made bound beside it, optimal (the README says it expands fewer)
    marks = t["landmarks (32)"]
    assert marks["cost_max"] == 1.0 and marks["expanded_ratio"] < learned["expanded_ratio"]


def test_plan_takes_the_baselines_as_the_heuristic(tmp_path, capsys):
    """``--heuristic weighted`` and ``landmarks[:K]`` name the baselines; ``--landmarks 0`` drops the
    landmark row; bad values exit with status 2 naming the option."""
    out = tmp_path / "plan.json"
    args = ["plan", "generated:rooms:24", "--queries", "6", "--json", str(out)]
    assert main([*args, "--heuristic", "landmarks:4", "--landmarks", "0"]) == 0
    t = json.loads(out.read_text())["totals"]["heuristics"]
    assert set(t) == {"h_adm", "weighted A* (w=2)", "landmarks:4"} and t["landmarks:4"]["cost_max"] == 1.0
    assert t["landmarks:4"]["expanded"] <= t["h_adm"]["expanded"]
    assert main([*args, "--heuristic", "weighted", "--eps", "1.5"]) == 0
    t = json.loads(out.read_text())["totals"]["heuristics"]
    assert t["weighted"]["expanded"] == t["weighted A* (w=1.5)"]["expanded"] and "landmarks (32)" in t
    capsys.readouterr()
    assert main([*args, "--heuristic", "landmarks:0"]) == 2
    assert "landmarks:K" in capsys.readouterr().err
    assert main([*args, "--landmarks", "-1"]) == 2
    assert "--landmarks" in capsys.readouterr().err

"""The grid transfer benchmarks run end to end on small maps and check what they report.

They are run on demand (``benchmarks/``); these runs keep them working: every row within the eps
bound, the landmark rows optimal, the validation's reference rows present.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def test_movingai_transfer_reports_the_landmark_rows(tmp_path):
    import movingai_transfer

    movingai_transfer.main(
        [
            "--checkpoint",
            "pretrained:gridworld-4",
            "--queries",
            "6",
            "--maps",
            "mapf/maze-32-32-2.map",
            "--landmarks",
            "4",
            "--out",
            str(tmp_path),
        ]
    )
    res = json.loads((tmp_path / "movingai_transfer-gridworld-4.json").read_text())
    (row,) = res["rows"]
    assert row["landmarks_cost_max"] == 1.0 and row["landmarks_ratio"] < 1.0  # optimal, and it helps
    for k in ("weighted", "learned", "safeguard", "weighted_landmarks", "safeguard_landmarks"):
        assert 1.0 <= row[f"{k}_cost_mean"] <= row[f"{k}_cost_max"] <= 2.0 + 1e-9
    assert set(res["geomean"]) >= {"landmarks", "weighted_landmarks", "safeguard_landmarks"}
    assert "safeguard on landmarks" in (tmp_path / "movingai_transfer-gridworld-4.md").read_text()


def test_safeguard_validation_judges_the_landmark_settings(tmp_path):
    import safeguard_validation

    name = "12 goals, 90 %, weighted 1.05-1.1, on 8 landmarks"
    safeguard_validation.main(
        [
            "--checkpoint",
            "pretrained:gridworld-4",
            "--families",
            "rooms",
            "--size",
            "32",
            "--maps-per-family",
            "1",
            "--queries",
            "6",
            "--settings",
            name,
            "--landmarks",
            "4",
            "--out",
            str(tmp_path),
        ]
    )
    res = json.loads((tmp_path / "safeguard_validation.json").read_text())
    (row,) = res["rows"]
    assert row[name]["choice"] is not None and row["4 landmarks alone"]["cost"] == 1.0
    assert set(res["summary"]) == {name, "4 landmarks alone", "weighted A*"}
    for k in res["summary"]:
        assert 1.0 <= row[k]["cost"] <= 2.0 + 1e-9


def test_bench_landmarks_checks_every_cost_and_reports_the_ratios(tmp_path):
    import bench_landmarks

    for conn in ("4", "8"):
        assert (
            bench_landmarks.main(
                [
                    "--maps",
                    "mapf/room-32-32-4.map",
                    "--queries",
                    "6",
                    "--repeat",
                    "1",
                    "--landmarks",
                    "2,4",
                    "--connectivity",
                    conn,
                    "--out",
                    str(tmp_path),
                ]
            )
            == 0
        )
    res = json.loads((tmp_path / "landmarks8.json").read_text())
    (row,) = res["rows"]
    assert row["cost_mean_landmarks-4"] == 1.0 and row["expanded_ratio_landmarks-4"] <= 1.0
    assert set(res["summary"]) == {"weighted", "landmarks-2", "landmarks-4"}
    assert "geometric mean" in (tmp_path / "landmarks.md").read_text()


def test_bench_landmarks_on_the_paper_setting_counts_every_per_map_cost(tmp_path):
    import bench_landmarks

    assert (
        bench_landmarks.main(
            [
                "--paper",
                "3",
                "--landmarks",
                "4",
                "--checkpoint",
                "pretrained:gridworld-4",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    rows = {r["heuristic"]: r for r in json.loads((tmp_path / "landmarks-paper.json").read_text())["rows"]}
    assert rows["h_adm"]["expanded_ratio"] == 1.0 and rows["landmarks-4"]["cost_mean"] == 1.0
    learned = next(r for n, r in rows.items() if n.startswith("pretrained:"))
    assert 1.0 <= learned["cost_mean"] <= 2.0


def test_bench_batch_loop_times_both_loops_on_the_same_answers(tmp_path):
    import bench_batch_loop

    import learnheur

    m = "mapf/room-32-32-4.map"
    bench_batch_loop.main(
        ["--maps", m, "--weights", "1,1.5", "--repeat", "2", "--out", str(tmp_path), "--tag", "t"]
    )
    (row,) = json.loads((tmp_path / "batch_loop8-t.json").read_text())["rows"]
    assert row["queries"] == 64 and row["w1_us_per_query"] > 0 and row["w1.5_us_per_query"] > 0
    grid = learnheur.make("GridWorld-v0", connectivity=8)
    problems = bench_batch_loop.problems_of(grid, m)
    exact = sum(learnheur.astar(grid, p, engine="python").cost for p in problems)
    assert row["w1_cost_sum"] == pytest.approx(exact, abs=1e-5)  # weight 1: every query optimal
    assert exact <= row["w1.5_cost_sum"] <= 1.5 * exact
    assert row["w1.5_expanded_sum"] < row["w1_expanded_sum"]

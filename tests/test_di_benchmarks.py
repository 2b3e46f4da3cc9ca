"""The DoubleIntegrator-v0 benchmarks run end to end on small maps and check what they report.

The benchmarks time and are run on demand (``benchmarks/``); these runs keep them working and
check that their tables hold every heuristic with costs within the eps bound, on procedural maps and
on windows of the shared MovingAI maps.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import learnheur.pretrained

pytest.importorskip("torch")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

PRETRAINED = str(learnheur.pretrained.path("double-integrator-30"))


def test_di_benchmark_reports_every_heuristic_within_the_bound(tmp_path):
    import di_benchmark

    out = tmp_path / "di"
    args = ["--checkpoint", PRETRAINED, "--size", "20", "--problems", "3", "--seed", "5"]
    args += ["--clip", "base", "--windows", "map,auto,0", "--long", "1", "--out", str(out)]
    assert di_benchmark.main(args) == 0
    res = json.loads((out / "results.json").read_text())
    names = [r["heuristic"] for r in res["rows"]]
    assert names[0] == "h_adm" and names[-1].startswith("oracle")
    assert sum("learned" in n for n in names) == 3 and any("window 0" in n for n in names)
    for r in res["rows"]:
        assert r["cost_mean"] >= 1.0 - 1e-12 and r["cost_max"] <= 2.0 + 1e-9
    assert res["rows"][-1]["cost_max"] == 1.0  # the clipped oracle at eps 2 is optimal here
    assert "Problems where h_adm expands" in (out / "results.md").read_text()


def test_di_movingai_plans_on_windows_of_the_shared_maps(tmp_path):
    import di_movingai

    out = tmp_path / "mai"
    args = ["--checkpoint", PRETRAINED, "--size", "32", "--crops", "1", "--problems", "2", "--no-oracle"]
    args += ["--safeguard", "1.0"]
    args += ["--maps", "mapf/maze-32-32-2.map,mapf/room-32-32-4.map,dao/den312d.map", "--out", str(out)]
    assert di_movingai.main(args) == 0
    res = json.loads((out / "results.json").read_text())
    assert [m["map"] for m in res["maps"]] == [
        "mapf/maze-32-32-2.map",
        "mapf/room-32-32-4.map",
        "dao/den312d.map",
    ]
    for m in res["maps"]:
        assert len(m["per_problem"]["h_adm"]["cost"]) == 2
        assert all(r["cost_max"] <= 2.0 + 1e-9 for r in m["rows"])
    assert [s["heuristic"] for s in res["summary"]] == [r["heuristic"] for r in res["maps"][0]["rows"]]
    assert all(len(m["safeguard"]) == 1 and m["safeguard"][0]["choice"] for m in res["maps"])
    assert any("+ safeguard" in r["heuristic"] for r in res["maps"][0]["rows"])
    assert "Safeguard decisions" in (out / "results.md").read_text()


def test_di_movingai_adds_the_landmark_rows(tmp_path):
    import di_movingai

    out = tmp_path / "mai"
    args = ["--checkpoint", PRETRAINED, "--size", "32", "--crops", "1", "--problems", "3", "--no-oracle"]
    args += ["--landmarks", "2", "--maps", "mapf/room-32-32-4.map", "--out", str(out)]
    assert di_movingai.main(args) == 0
    (m,) = json.loads((out / "results.json").read_text())["maps"]
    rows = {r["heuristic"]: r for r in m["rows"]}
    marks = rows["landmarks (2) on obstacle-aware"]
    assert marks["cost_max"] == 1.0 and marks["expanded_total"] <= rows["obstacle-aware"]["expanded_total"]
    assert rows["weighted landmarks on obstacle-aware (eps 2)"]["cost_max"] <= 2.0 + 1e-9
    assert len(m["landmarks"]) == 1 and m["landmarks"][0]["s"] >= 0
    assert "Landmark tables" in (out / "results.md").read_text()


def test_di_choose_keeps_the_fewest_expansions_whose_cost_bound_fits(tmp_path):
    import di_benchmark
    import di_choose

    out = tmp_path / "val"
    args = ["--checkpoint", PRETRAINED, "--size", "20", "--problems", "3", "--seed", "5", "--no-oracle"]
    assert di_benchmark.main([*args, "--factors", "1.5", "--out", str(out)]) == 0
    rows = di_choose.factor_rows(json.loads((out / "results.json").read_text()))
    assert {1.0, 1.5} <= {r["factor"] for r in rows} and all(
        r["cost_ratio_mean"] >= 1.0 - 1e-12 for r in rows
    )
    # the rule itself, on made-up rows: x1.2 expands least but its bound breaks the budget
    made = [
        {
            "model": "m",
            "clip": "base",
            "factor": f,
            "expanded_total": e,
            "cost_ratio_mean": b,
            "cost_ratio_bound": b,
        }
        for f, e, b in [(1.0, 500, 1.002), (1.1, 300, 1.008), (1.2, 100, 1.02)]
    ]
    assert di_choose.choose(made, 1.01)["m [base]"]["factor"] == 1.1
    assert di_choose.choose(made, 1.001)["m [base]"] is None

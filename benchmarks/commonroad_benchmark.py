"""CommonRoad scenarios: every shared file with a planning problem, planned on the Highway-v0 lattice.

Per scenario: the lattice it maps to, and A* with ``h_adm``, weighted A* at eps 2, Dijkstra and the
clipped oracle (its exhaustive backward search included) and, with ``--checkpoint``, a learned
field (clipped at eps) whose run matches the scenario's lattice: expansions, cost, wall-clock, and
the drivability checker's verdict on each trajectory (collision-free, on the road, goal reached).
Wall-clock includes each heuristic's set-up; the lattice's transition arrays are built before
timing and reported apart.

Usage::

    python benchmarks/commonroad_benchmark.py [--margin 0.5] [--lateral-margin 0.2]

Writes ``commonroad.json`` and ``commonroad.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import BoundedHeuristic, LearnedHeuristic, OracleHeuristic, ZeroHeuristic

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from oracles import SHARED_DATA  # noqa: E402

#: Every shared file with a planning problem (the others hold a road only).
SCENARIOS = sorted(
    p.stem for p in (SHARED_DATA / "commonroad").glob("*.xml") if "<planningProblem" in p.read_text()
)


def _fits(run: Path, domain) -> bool:
    try:
        LearnedHeuristic(str(run)).check(domain)
        return True
    except Exception:  # noqa: BLE001 - a run for another lattice
        return False


def main(argv=None):
    from learnheur_driving import commonroad as cr

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--margin", type=float, default=0.5)
    ap.add_argument("--lateral-margin", type=float, default=0.2)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--checkpoint", action="append", default=[], help="a run; used where its lattice matches")
    ap.add_argument(
        "--twins",
        action="append",
        default=[],
        help="folders of benchmarks/commonroad_twins.py: each scenario's own run (else one that fits)",
    )
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    rows = []
    with warnings.catch_warnings():  # compile the engine's loops before anything is timed
        warnings.simplefilter("ignore")
        warm = cr.load_scenario(SHARED_DATA / "commonroad" / "ZAM_Tutorial-1_1_T-1.xml")
    learnheur.astar(warm.domain, warm.problem)
    learnheur.astar(warm.domain, warm.problem, ZeroHeuristic())
    for name in SCENARIOS:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ls = cr.load_scenario(
                SHARED_DATA / "commonroad" / f"{name}.xml",
                margin=args.margin,
                lateral_margin=args.lateral_margin,
            )
        load_s = time.perf_counter() - t0
        hw, p = ls.domain, ls.problem
        t0 = time.perf_counter()
        hw.array_graph(p)
        hw.array_graph(p, direction="backward")
        graph_s = time.perf_counter() - t0
        runs = {
            "h_adm": lambda hw, p: learnheur.astar(hw, p),
            f"weighted A* (w = {args.eps:g})": lambda hw, p: learnheur.astar(hw, p, weight=args.eps),
            "dijkstra": lambda hw, p: learnheur.astar(hw, p, ZeroHeuristic()),
            "oracle (clipped, backward search included)": lambda hw, p: learnheur.astar(
                hw, p, BoundedHeuristic(OracleHeuristic(), args.eps)
            ),
        }
        own = [Path(d) / name / "run" for d in args.twins if (Path(d) / name / "run" / "model.pt").is_file()]
        others = [r for d in args.twins for r in sorted(Path(d).glob("*/run")) if (r / "model.pt").is_file()]
        twins = own[:1] or [r for r in others if _fits(r, hw)][:1]
        for ck in [*args.checkpoint, *map(str, twins)]:
            try:
                learned = LearnedHeuristic(ck)
                learned.check(hw)
            except Exception as exc:  # noqa: BLE001 - a run for another lattice is skipped, with the reason
                print(f"{name}: {Path(ck).name} does not fit this lattice ({type(exc).__name__})")
                continue
            label = Path(ck).parent.name if Path(ck).name == "run" else Path(ck).name
            runs[f"learned {label} x{learned.inflation:g}"] = lambda hw, p, h=learned: learnheur.astar(
                hw, p, BoundedHeuristic(h, args.eps)
            )
        summary = ls.summary()
        out = {"scenario": name, "lattice": summary, "load_s": load_s, "graph_s": graph_s, "runs": []}
        opt = None
        for label, fn in runs.items():
            t0 = time.perf_counter()
            r = fn(hw, p)
            s = time.perf_counter() - t0
            verdict = None
            if r.found:
                rep = cr.check_trajectory(ls, cr.to_trajectory(ls, r.path))
                verdict = {
                    "collision_free": rep.collision_free,
                    "on_road": rep.on_road,
                    "goal": rep.goal_reached,
                }
            if label == "dijkstra":
                opt = r.cost
            out["runs"].append(
                {
                    "heuristic": label,
                    "found": r.found,
                    "status": r.status,
                    "cost": r.cost if r.found else None,
                    "expanded": r.expanded,
                    "seconds": s,
                    "checker": verdict,
                }
            )
        for run in out["runs"]:
            if run["found"]:
                assert opt is not None and opt - 1e-9 <= run["cost"] <= args.eps * opt + 1e-9, (name, run)
        rows.append(out)
        print(name, [(r["heuristic"], r["expanded"], r["status"]) for r in out["runs"]])
    cmd = (
        "python benchmarks/commonroad_benchmark.py " + " ".join(argv if argv is not None else sys.argv[1:])
    ).strip()
    path = Path(args.out)
    path.mkdir(parents=True, exist_ok=True)
    (path / "commonroad.json").write_text(
        json.dumps({"command": cmd, "rows": rows}, indent=2, default=float) + "\n"
    )
    lines = [
        f"# CommonRoad scenarios on the Highway-v0 lattice (margins {args.margin:g} m along, "
        f"{args.lateral_margin:g} m across; eps {args.eps:g})",
        "",
        f"`{cmd}`",
        "",
        "| scenario | lattice: lanes x cells x speeds x steps (step, cell) | h_adm | weighted A* | learned "
        "(its twin, factor) | Dijkstra | oracle | arrival: h_adm / learned (steps) | checker, every trajectory |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lat = r["lattice"]
        by = {x["heuristic"].split(" (")[0].split(" x")[0]: x for x in r["runs"]}
        h = by["h_adm"]
        learned = [x for x in r["runs"] if x["heuristic"].startswith("learned")]
        size = (
            f"{lat['lanes']} x {lat['cells']} x {lat['max_speed_cells'] + 1} x {lat['horizon']} "
            f"({lat['lattice_dt_s']:g} s, {lat['cell_m']:.2f} m)"
        )
        found = [x for x in r["runs"] if x["found"]]
        if not found:
            verdict = "no trajectory (lattice exhausted)"
        elif all(all(x["checker"].values()) for x in found):
            verdict = f"all {len(found)} accepted"
        else:
            verdict = "rejected: " + ", ".join(
                x["heuristic"] for x in found if not all(x["checker"].values())
            )
        lc = ", ".join(f"{x['expanded']:,} ({x['heuristic'].split(' ', 1)[1]})" for x in learned) or "-"
        arrival = f"{h['cost']:.2f}" if h["found"] else "-"
        if learned and learned[0]["found"]:
            arrival += f" / {learned[0]['cost']:.2f}"
        lines.append(
            f"| {r['scenario']} | {size} | {h['expanded']:,} | {by['weighted A*']['expanded']:,} | {lc} | "
            f"{by['dijkstra']['expanded']:,} | {by['oracle']['expanded']:,} | {arrival} | {verdict} |"
        )
    (path / "commonroad.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return rows


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()

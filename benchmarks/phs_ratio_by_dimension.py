"""|D_PHS| / |D_VAN| in 2-D (GridWorld-v0) against 4-D (DoubleIntegrator-v0) on the same scenarios.

The paper expects PHS to pay off more in higher-dimensional problems. Both domains draw a scenario
from a seeded generator in the same way (map, then start and goal among the free cells), so scenario
``i`` is the same map with the same start and goal cells in both: the grid world moves cell to cell,
the double integrator must accelerate, respect its speed limit and stop. Checked below.
``Highway-v0`` (an ego vehicle among moving traffic: time, position, lane and speed) draws its own
scenarios (procedural traffic) from the same seeds.

Usage::

    python benchmarks/phs_ratio_by_dimension.py [--scenarios 100] [--density 0.2] [--seed 1]

Writes ``phs_ratio_by_dimension.json`` and ``.md`` under ``--out`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data.generation import scenario_rng
from learnheur.explore import BackwardPHS, OptimalPath

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--density", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--k-expl", default="1,2,4.25")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    ks = [float(k) for k in args.k_expl.split(",")]
    domains = {
        "GridWorld-v0 (2-D)": learnheur.make("GridWorld-v0", density=args.density),
        "DoubleIntegrator-v0 (4-D)": learnheur.make("DoubleIntegrator-v0", density=args.density),
        "Highway-v0 (4-D: t, s, lane, v)": learnheur.make("Highway-v0"),
    }
    problems = {
        name: [d.sample_problem(scenario_rng(args.seed, i)) for i in range(args.scenarios)]
        for name, d in domains.items()
    }
    grid_p, di_p = list(problems.values())[:2]
    for a, b in zip(grid_p, di_p):  # the same scenario in both domains
        assert np.array_equal(a.context["occupancy"], b.context["occupancy"])
        assert a.start == b.start[:2] and a.goal == b.goal[:2]
    rows = []
    for name, d in domains.items():
        t0 = time.perf_counter()
        van = sum(len(OptimalPath().explore(d, p).states) for p in problems[name])
        row = {"domain": name, "D_VAN": van, "seconds_van": round(time.perf_counter() - t0, 2)}
        for k in ks:
            t0 = time.perf_counter()
            phs = sum(len(BackwardPHS(k).explore(d, p).states) for p in problems[name])
            row[f"D_PHS k={k:g}"] = phs
            row[f"ratio k={k:g}"] = round(phs / van, 2)
            row[f"seconds k={k:g}"] = round(time.perf_counter() - t0, 2)
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "command": "python benchmarks/phs_ratio_by_dimension.py " + " ".join(argv or sys.argv[1:]),
        "scenarios": args.scenarios,
        "density": args.density,
        "seed": args.seed,
    }
    (out / "phs_ratio_by_dimension.json").write_text(
        json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n"
    )
    lines = [
        f"# |D_PHS| / |D_VAN| by dimension ({args.scenarios} shared scenarios, 30x30, density {args.density})",
        "",
        f"`{meta['command']}`",
        "",
        "| domain | D_VAN | " + " | ".join(f"D_PHS k={k:g} (ratio)" for k in ks) + " |",
        "|---|---|" + "---|" * len(ks),
    ]
    for r in rows:
        lines.append(
            f"| {r['domain']} | {r['D_VAN']:,} | "
            + " | ".join(f"{r[f'D_PHS k={k:g}']:,} ({r[f'ratio k={k:g}']:.1f}x)" for k in ks)
            + " |"
        )
    (out / "phs_ratio_by_dimension.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

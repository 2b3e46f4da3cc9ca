"""How much of a learned field's caution costs expansions: inflate it before the eps clip.

For a map-shaped checkpoint on the paper setting, A* on 100 fresh scenarios (seed 1000) with
``clip(s * h_learned, h_adm, eps * h_adm)`` for several factors ``s``, next to weighted A* on Manhattan
(``f = g + w * h_adm``) at several weights, all in the same engine. Every cost is compared with the
optimal one. The eps bound holds for every ``s`` (the clip guarantees it); what ``s`` trades is path
cost against expansions.

Usage::

    python benchmarks/field_inflation.py --checkpoint runs/u-phs40000-3600 [--eps 2]

Writes ``field_inflation.json`` and ``field_inflation.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import BoundedHeuristic
from learnheur.heuristics.learned import LearnedHeuristic

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--factors", default="1,1.1,1.2,1.35,1.5")
    ap.add_argument("--weights", default="1.1,1.2,1.5,2")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    grid = learnheur.make("GridWorld-v0")
    learned = LearnedHeuristic(args.checkpoint)
    problems = [grid.sample_problem(np.random.default_rng([args.seed, i])) for i in range(args.scenarios)]
    optimal = [learnheur.astar(grid, p) for p in problems]
    base = sum(r.expanded for r in optimal)
    rows = []

    def row(label, results):
        ratios = [r.cost / o.cost for r, o in zip(results, optimal)]
        rows.append(
            {
                "heuristic": label,
                "expanded_ratio_total": round(sum(r.expanded for r in results) / base, 4),
                "cost_ratio_mean": round(float(np.mean(ratios)), 4),
                "cost_ratio_max": round(max(ratios), 4),
            }
        )
        print(json.dumps(rows[-1]), flush=True)

    for s in (float(v) for v in args.factors.split(",")):
        learned.inflation = s  # the fields stay cached on each problem; only the values scale
        results = [learnheur.astar(grid, p, heuristic=BoundedHeuristic(learned, args.eps)) for p in problems]
        assert all(r.cost <= args.eps * o.cost + 1e-9 for r, o in zip(results, optimal))
        row(f"learned x {s:g}, clipped at eps {args.eps:g}", results)
    for w in (float(v) for v in args.weights.split(",")):
        row(f"weighted A*, w = {w:g}", [learnheur.astar(grid, p, weight=w) for p in problems])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/field_inflation.py " + " ".join(argv if argv is not None else sys.argv[1:])
    (out / "field_inflation.json").write_text(json.dumps({"command": cmd, "rows": rows}, indent=2) + "\n")
    lines = [
        f"`{cmd}` ({args.scenarios} scenarios, seed {args.seed})",
        "",
        "| heuristic | expanded vs Manhattan (total) | cost / optimal (mean) | max |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {r['heuristic']} | {r['expanded_ratio_total']:.3f} | {r['cost_ratio_mean']:.4f} | {r['cost_ratio_max']:.3f} |"
        for r in rows
    ]
    (out / "field_inflation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Highway-v0 baselines: what a learned heuristic has to beat on procedural traffic.

On ``--problems`` fresh scenarios (seed ``--seed``), A* in the compiled engine with ``h_adm`` (the
traffic-blind minimum time), weighted A* at eps 2, Dijkstra (zero heuristic) and the clipped oracle
(exhaustive backward search from the goal region, whose time is reported): total expansions against
``h_adm``'s, mean and worst cost over the optimum, and wall-clock including each heuristic's set-up.
Every cost is checked against Dijkstra's.

Usage::

    python benchmarks/highway_benchmark.py [--problems 100] [--seed 5000] [--density 1.5]

Writes ``highway.json`` and ``highway.md`` to ``--out``.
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
from learnheur.heuristics import BoundedHeuristic, OracleHeuristic, ZeroHeuristic

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=100)
    ap.add_argument("--seed", type=int, default=5000)
    ap.add_argument("--density", type=float, default=1.0)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    hw = learnheur.make("Highway-v0", density=args.density)
    problems = [hw.sample_problem(scenario_rng(args.seed, i)) for i in range(args.problems)]
    for p in problems:  # graphs built before timing (sampling built the forward one)
        hw.array_graph(p, direction="backward")
    learnheur.astar(hw, problems[0])
    runs = {
        "dijkstra": lambda p: learnheur.astar(hw, p, ZeroHeuristic()),
        "h_adm": lambda p: learnheur.astar(hw, p),
        f"weighted A* (w = {args.eps:g})": lambda p: learnheur.astar(hw, p, weight=args.eps),
        "oracle (clipped, backward search included)": lambda p: learnheur.astar(
            hw, p, BoundedHeuristic(OracleHeuristic(), args.eps)
        ),
    }
    out = {}
    for name, fn in runs.items():
        t0 = time.perf_counter()
        res = [fn(p) for p in problems]
        out[name] = {"s": time.perf_counter() - t0, "res": res}
    opt = np.array([r.cost for r in out["dijkstra"]["res"]])
    base = sum(r.expanded for r in out["h_adm"]["res"])
    rows = []
    for name, o in out.items():
        cost = np.array([r.cost for r in o["res"]])
        assert np.all(cost >= opt - 1e-9) and np.all(cost <= args.eps * opt + 1e-9), name
        ratio = cost / opt
        rows.append(
            {
                "heuristic": name,
                "expanded_total": int(sum(r.expanded for r in o["res"])),
                "expanded_vs_h_adm": sum(r.expanded for r in o["res"]) / base,
                "cost_mean": float(ratio.mean()),
                "cost_max": float(ratio.max()),
                "optimal_pct": float(100 * np.mean(ratio <= 1 + 1e-9)),
                "seconds": o["s"],
            }
        )
    t_h = next(r["seconds"] for r in rows if r["heuristic"] == "h_adm")
    cmd = (
        "python benchmarks/highway_benchmark.py " + " ".join(argv if argv is not None else sys.argv[1:])
    ).strip()
    path = Path(args.out)
    path.mkdir(parents=True, exist_ok=True)
    (path / "highway.json").write_text(
        json.dumps({"command": cmd, "params": hw.params(), "rows": rows}, indent=2) + "\n"
    )
    lines = [
        f"# Highway-v0 baselines: {args.problems} procedural scenarios (seed {args.seed}), eps {args.eps:g}",
        "",
        f"`{cmd}`",
        "",
        "| heuristic | expansions (total) | x h_adm | mean cost / optimal | max | optimal % | wall-clock s | x h_adm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['heuristic']} | {r['expanded_total']:,} | {r['expanded_vs_h_adm']:.3f} | {r['cost_mean']:.4f} | "
            f"{r['cost_max']:.3f} | {r['optimal_pct']:.0f} | {r['seconds']:.3f} | {r['seconds'] / t_h:.2f} |"
        )
    (path / "highway.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

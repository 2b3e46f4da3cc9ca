"""How accurate must a learned DoubleIntegrator-v0 field be? The exact cost-to-go, scaled and noised.

A* at eps 2 with ``clip(s * h* * exp(sigma * N(0, 1)), h_adm, 2 h_adm)``: ``h*`` the exact
cost-to-go (exhaustive backward Dijkstra), ``s`` a uniform bias, ``sigma`` independent log-normal
noise per state. Validation problems only (seed 2000), never the test seed.

Usage::

    python benchmarks/di_oracle_noise.py [--problems 60]

Writes ``benchmarks/results/di_oracle_noise.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data.generation import scenario_rng
from learnheur.heuristics import BoundedHeuristic, ZeroHeuristic
from learnheur.heuristics.base import Heuristic
from learnheur.search.astar import best_first
from learnheur.search.compiled import TABLE, ArrayHeuristic

REPO = Path(__file__).resolve().parents[1]


class NoisyOracle(Heuristic):
    """``s * h* * exp(sigma * z)``, z drawn once per node from ``default_rng(seed)``."""

    def __init__(self, sigma: float, scale: float, seed: int):
        self.sigma, self.scale, self.seed = sigma, scale, seed

    def bind(self, domain, problem, *, direction="forward"):  # the compiled engine reads array_form
        raise NotImplementedError("NoisyOracle runs in the compiled engine only")

    def array_form(self, domain, problem, graph, *, direction="forward"):
        back = best_first(domain, problem, ZeroHeuristic(), direction="backward", prolong=math.inf)
        g = back.arrays["g"]
        z = np.random.default_rng(self.seed).standard_normal(len(g))
        return ArrayHeuristic(TABLE, table=g * self.scale * np.exp(self.sigma * z))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=60)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    di = learnheur.make("DoubleIntegrator-v0")
    problems = [di.sample_problem(scenario_rng(2000, i)) for i in range(args.problems)]
    base = [learnheur.astar(di, p) for p in problems]
    total = sum(r.expanded for r in base)
    rows = []
    for sigma in (0.0, 0.02, 0.05, 0.1, 0.2):
        for scale in (0.9, 1.0, 1.1):
            res = [
                learnheur.astar(di, p, BoundedHeuristic(NoisyOracle(sigma, scale, i), 2.0), engine="compiled")
                for i, p in enumerate(problems)
            ]
            rows.append(
                {
                    "sigma": sigma,
                    "scale": scale,
                    "expanded_ratio": sum(r.expanded for r in res) / total,
                    "cost_mean": float(np.mean([r.cost / b.cost for r, b in zip(res, base)])),
                }
            )
            print(rows[-1], flush=True)
    out = Path(args.out)
    (out / "di_oracle_noise.json").write_text(json.dumps(rows, indent=1) + "\n")
    lines = [
        f"# DoubleIntegrator-v0 (30x30, 20 %, v_max 2): the exact cost-to-go, biased and noised, eps 2, "
        f"{args.problems} validation problems",
        "",
        f"`python benchmarks/di_oracle_noise.py --problems {args.problems}`",
        "",
        "| noise sigma | x0.9 | x1.0 | x1.1 |",
        "|---|---|---|---|",
    ]
    for sigma in sorted({r["sigma"] for r in rows}):
        cells = [r for r in rows if r["sigma"] == sigma]
        lines.append(
            f"| {sigma:g} | "
            + " | ".join(f"{r['expanded_ratio']:.3f} (cost {r['cost_mean']:.4f})" for r in cells)
            + " |"
        )
    (out / "di_oracle_noise.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

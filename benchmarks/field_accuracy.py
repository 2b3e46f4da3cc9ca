"""How accurate must a learned field be? Its error against the exact cost-to-go, next to degraded oracles.

Paper setting (GridWorld-v0 30x30, 4-connected), ``--scenarios`` fresh scenarios (seed 1000):

* the model's field against the exact cost-to-go ``h*`` (BFS from the goal) on every reachable cell:
  mean ``|log(h / h*)|``, percentiles of ``h / h*``, the fraction of cells over-estimated;
* A* at eps with ``clip(s * h, h_adm, eps * h_adm)`` for the model's field as is, and averaged over the
  map's 8 symmetries (rotations and reflections: the exact cost-to-go is equivariant under them);
* the same A* with degraded oracles: ``c * h*`` and ``h* (1 + sigma N(0, 1))``, which say what
  accuracy a given expansion ratio needs.

Usage::

    python benchmarks/field_accuracy.py --checkpoint runs/u-phs40000-3600 [--eps 2]

Writes ``field_accuracy.json`` and ``field_accuracy.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import BoundedHeuristic, FunctionHeuristic
from learnheur.heuristics.learned import LearnedHeuristic

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import bfs  # noqa: E402 - the sibling script's BFS


def exact_field(occ: np.ndarray, goal) -> np.ndarray:
    """The exact 4-connected cost-to-go to ``goal`` on every cell (``inf``: blocked or unreachable)."""
    d = np.full(occ.shape, np.inf)
    for cell, dist in bfs(occ, goal).items():
        d[cell] = dist
    return d


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a GridWorld-v0 30x30 map-shaped model")
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--factors", default="1,1.35", help="inflations of the learned fields")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    grid = learnheur.make("GridWorld-v0")
    learned = LearnedHeuristic(args.checkpoint)
    symmetric = LearnedHeuristic(args.checkpoint, symmetrize=True)  # the mean over the 8 symmetries
    probs = [grid.sample_problem(np.random.default_rng([args.seed, i])) for i in range(args.scenarios)]
    optimal = [learnheur.astar(grid, p) for p in probs]
    base = sum(r.expanded for r in optimal)
    exact = [exact_field(p.context["occupancy"], tuple(p.goal)) for p in probs]
    fields = {
        "learned": [learned.field(grid, p)[0] for p in probs],
        "learned, mean over 8 symmetries": [symmetric.field(grid, p)[0] for p in probs],
    }
    accuracy = []
    for name, fs in fields.items():
        r = np.concatenate(
            [f[(d > 0) & np.isfinite(d)] / d[(d > 0) & np.isfinite(d)] for f, d in zip(fs, exact)]
        )
        accuracy.append(
            {
                "field": name,
                "mean_abs_log_error": float(np.mean(np.abs(np.log(r)))),
                "ratio_p10": float(np.percentile(r, 10)),
                "ratio_p50": float(np.percentile(r, 50)),
                "ratio_p90": float(np.percentile(r, 90)),
                "overestimated_fraction": float(np.mean(r > 1 + 1e-6)),
            }
        )
        print(json.dumps(accuracy[-1]), flush=True)
    rows = []

    def search(label, tables):
        res = []
        for p, t in zip(probs, tables):
            fn = FunctionHeuristic(lambda s, t=t: float(t[s[0], s[1]]), name=label)
            res.append(learnheur.astar(grid, p, heuristic=BoundedHeuristic(fn, args.eps)))
        ratios = [r.cost / o.cost for r, o in zip(res, optimal)]
        assert all(r.cost <= args.eps * o.cost + 1e-9 for r, o in zip(res, optimal))
        rows.append(
            {
                "heuristic": label,
                "expanded_ratio_total": sum(r.expanded for r in res) / base,
                "cost_ratio_mean": float(np.mean(ratios)),
            }
        )
        print(json.dumps(rows[-1]), flush=True)

    for name, fs in fields.items():
        for s in (float(v) for v in args.factors.split(",")):
            search(f"{name} x {s:g}", [s * f for f in fs])
    finite = [np.where(np.isfinite(d), d, 0.0) for d in exact]
    for c in (1.0, 0.95, 0.9, 0.85):
        search(f"oracle x {c:g}", [c * d for d in finite])
    rng = np.random.default_rng(0)
    for sigma in (0.05, 0.1, 0.2):
        search(
            f"oracle x (1 + {sigma:g} N(0,1))",
            [d * (1 + sigma * rng.standard_normal(d.shape)) for d in finite],
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/field_accuracy.py " + " ".join(argv if argv is not None else sys.argv[1:])
    (out / "field_accuracy.json").write_text(
        json.dumps({"command": cmd, "accuracy": accuracy, "search": rows}, indent=2) + "\n"
    )
    lines = [
        f"`{cmd}` ({args.scenarios} scenarios, seed {args.seed}, eps {args.eps:g})",
        "",
        "| field | mean abs log error | h / h* p10 | p50 | p90 | cells over-estimated |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {a['field']} | {a['mean_abs_log_error']:.3f} | {a['ratio_p10']:.3f} | {a['ratio_p50']:.3f} | "
        f"{a['ratio_p90']:.3f} | {100 * a['overestimated_fraction']:.1f} % |"
        for a in accuracy
    ]
    lines += [
        "",
        "| heuristic (clipped at eps) | expanded vs Manhattan (total) | cost / optimal (mean) |",
        "|---|---|---|",
    ]
    lines += [
        f"| {r['heuristic']} | {r['expanded_ratio_total']:.3f} | {r['cost_ratio_mean']:.4f} |" for r in rows
    ]
    (out / "field_accuracy.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Choosing the safeguard's settings on procedural validation maps (never on benchmark maps).

For each procedural map (``learnheur.mapgen`` families, ``--size`` cells a side, seeds from
``--seed``), each safeguard setting makes its decision from its own trial, and the decision is then
judged on ``--queries`` *other* random connected queries of the same map: total expansions against
Manhattan's and mean cost against the optimum. A setting is good when it rarely makes search slower
(``harmed``: more expansions than Manhattan) and keeps most of the saving (geometric mean).

Usage::

    python benchmarks/safeguard_validation.py --checkpoint pretrained:gridworld-4 [--size 128]

Writes ``safeguard_validation.json`` and ``.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur import mapgen
from learnheur.heuristics import DifferentialHeuristic, Safeguarded

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from movingai_transfer import load  # noqa: E402

FINE = (1.0, 1.05, 1.1, 1.15, 1.2, 1.3, 1.5, 2.0)
#: Named settings. The first four predate the weighted candidates and keep their meaning (no weights).
SETTINGS = {
    "8 goals, point estimate": dict(goals=8, starts=4, confidence=None, weights=()),
    "12 goals, 90 % bootstrap bound": dict(goals=12, starts=4, confidence=0.9, weights=()),
    "finer factors": dict(goals=12, starts=4, confidence=0.9, factors=FINE, weights=()),
    "finer factors, cost 1.015": dict(
        goals=12, starts=4, confidence=0.9, factors=FINE, target_cost=1.015, weights=()
    ),
    "12 goals, 90 %, weighted Manhattan": dict(goals=12, starts=4, confidence=0.9, weights=(1.05, 1.1, 1.2)),
    "12 goals, 90 %, weighted Manhattan 1.05-1.1": dict(goals=12, starts=4, confidence=0.9, weights=(1.05, 1.1)),
    "12 goals, 90 %, weighted Manhattan 1.02-1.2": dict(
        goals=12, starts=4, confidence=0.9, weights=(1.02, 1.05, 1.1, 1.2)
    ),
}
#: The same trial on a landmark bound (``DifferentialHeuristic``) instead of Manhattan: the factors
#: clipped to [bound, eps * bound], the bound alone and weighted A* on it as candidates.
for _k in (8, 16, 32):
    SETTINGS[f"12 goals, 90 %, weighted 1.05-1.1, on {_k} landmarks"] = dict(
        goals=12, starts=4, confidence=0.9, weights=(1.05, 1.1), landmarks=_k
    )
#: The settings run when ``--settings`` is not given (the two the first study compared).
DEFAULT_SETTINGS = "8 goals, point estimate;12 goals, 90 % bootstrap bound"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--families", default="random,rooms,corridors,bugtraps,caves,city,open,multiscale")
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--maps-per-family", type=int, default=2)
    ap.add_argument("--density", type=float, default=0.25)
    ap.add_argument("--queries", type=int, default=48)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=7000, help="map seeds: none a dataset or a test uses")
    ap.add_argument("--settings", default=DEFAULT_SETTINGS, help="';'-separated names of SETTINGS")
    ap.add_argument(
        "--landmarks",
        default="",
        help="comma-separated landmark counts: also judge DifferentialHeuristic(k) alone (reference rows)",
    )
    ap.add_argument("--tag", default="", help="suffix of the output files")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    chosen = [n.strip() for n in args.settings.split(";")]
    unknown = [n for n in chosen if n not in SETTINGS]
    if unknown:
        ap.error(f"unknown settings {unknown}; choose from {list(SETTINGS)}")
    grid = learnheur.make("GridWorld-v0")
    learned = load(args.checkpoint)
    guards = {}
    for name in chosen:
        kw = dict(SETTINGS[name])
        # on Manhattan unless the setting names landmarks (the settings predate bound="auto")
        kw["bound"] = DifferentialHeuristic(kw.pop("landmarks")) if "landmarks" in kw else None
        guards[name] = Safeguarded(learned, args.eps, **kw)
    references = {f"{k} landmarks alone": DifferentialHeuristic(int(k)) for k in args.landmarks.split(",") if k}
    rows = []
    for fam in args.families.split(","):
        for i in range(args.maps_per_family):
            rng = np.random.default_rng([args.seed, len(rows)])
            occ = mapgen.generate(fam, rng, (args.size, args.size), args.density)
            free = np.argwhere(~occ)
            base = grid.problem(occ, tuple(map(int, free[0])), tuple(map(int, free[-1])))
            queries = []
            while len(queries) < args.queries:  # the judging queries: their own seed
                a, b = (tuple(int(x) for x in free[j]) for j in rng.integers(len(free), size=2))
                if a != b and grid.connected(base, a, b):
                    queries.append(base.with_endpoints(a, b))
            man = learnheur.astar_many(grid, queries)
            row = {"family": fam, "map": i, "free": int(len(free))}
            for name, guard in guards.items():
                t0 = time.perf_counter()
                d = guard.decision(grid, base)
                trial_s = time.perf_counter() - t0
                res = [learnheur.astar(grid, q, guard) for q in queries]
                ratio = sum(r.expanded for r in res) / man.expanded.sum()
                cost = float(np.mean([r.cost / c for r, c in zip(res, man.cost)]))
                row[name] = {
                    "factor": d["factor"],
                    "weight": d.get("weight"),
                    "choice": d.get("choice"),
                    "ratio": round(float(ratio), 4),
                    "cost": round(cost, 5),
                    "trial_ratio": d["expansion_ratio"],
                    "trial_s": round(trial_s, 2),
                }
            for name, h in references.items():
                t0 = time.perf_counter()
                h.prepare(grid, base)
                prep_s = time.perf_counter() - t0
                res = learnheur.astar_many(grid, queries, h)
                assert np.allclose(res.cost, man.cost), (fam, i, name)  # admissible: optimal
                row[name] = {
                    "ratio": round(float(res.expanded.sum() / man.expanded.sum()), 4),
                    "cost": 1.0,
                    "prep_s": round(prep_s, 2),
                }
            weighted = learnheur.astar_many(grid, queries, weight=args.eps)
            row["weighted A*"] = {
                "ratio": round(float(weighted.expanded.sum() / man.expanded.sum()), 4),
                "cost": round(float(np.mean(weighted.cost / man.cost)), 5),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary = {}
    for name in [*chosen, *references, "weighted A*"]:
        ratios = [r[name]["ratio"] for r in rows]
        summary[name] = {
            "harmed": int(sum(x > 1.0 + 1e-9 for x in ratios)),
            "worst": max(ratios),
            "geomean": float(math.exp(np.mean(np.log(ratios)))),
            "mean_cost_worst": max(r[name]["cost"] for r in rows),
        }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/safeguard_validation.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    stem = "safeguard_validation" + (f"-{args.tag}" if args.tag else "")
    (out / f"{stem}.json").write_text(
        json.dumps({"command": cmd, "rows": rows, "summary": summary}, indent=2) + "\n"
    )
    names = [*chosen, *references, "weighted A*"]
    lines = [
        f"`{cmd}` (eps {args.eps:g}; each decision judged on {args.queries} other random queries of its map)",
        "",
    ]
    lines.append("| family | map | " + " | ".join(f"{n}: choice, ratio @ cost" for n in names) + " |")
    lines.append("|---|---|" + "---|" * len(names))
    for r in rows:
        cells = []
        for n in names:
            c = r[n]
            if n not in guards:
                cells.append(f"-, {c['ratio']:.3f} @ {c['cost']:.4f}")
                continue
            choice = "h_adm" if c["factor"] is None else f"x{c['factor']:g}"
            if c.get("weight") is not None:
                choice = f"h_adm w{c['weight']:g}"
            if c.get("choice") is not None:  # the decision's own record (newer runs)
                choice = c["choice"] if c["factor"] is None else f"x{c['factor']:g}"
            cells.append(f"{choice}, {c['ratio']:.3f} @ {c['cost']:.4f}")
        lines.append(f"| {r['family']} | {r['map']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| setting | maps made slower | worst ratio | geometric mean | worst mean cost |",
        "|---|---|---|---|---|",
    ]
    for n, s in summary.items():
        lines.append(
            f"| {n} | {s['harmed']} of {len(rows)} | {s['worst']:.3f} | {s['geomean']:.3f} | {s['mean_cost_worst']:.4f} |"
        )
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

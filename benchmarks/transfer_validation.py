"""Choosing a transferable model on procedural validation maps (never on benchmark maps).

For each size of ``--sizes`` and each family of ``--families`` (``learnheur.mapgen``), ``--maps``
maps (seeds from ``--seed``, which no dataset or test uses), ``--goals`` random goals with
``--starts`` random connected starts each; every checkpoint of ``--checkpoint`` plans them at its
recorded inflation, clipped at ``eps`` (4-connected, A* in the compiled engine), beside Manhattan
and weighted A* at the same eps. Cells: total expansions / Manhattan's on the same queries, and the
mean cost / optimal; geometric means per size and over every map. Every cost is checked against the
eps bound. One forward pass per goal and model (queries to one goal share the field).

Usage::

    python benchmarks/transfer_validation.py --checkpoint pretrained:gridworld-4 --checkpoint runs/X \\
        [--sizes 64,128,256,512] [--tag NAME]

Writes ``transfer_validation[-TAG].json`` and ``.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

import learnheur
from learnheur import mapgen

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from movingai_transfer import geomean, load  # noqa: E402

FAMILIES = "random,rooms,corridors,bugtraps,caves,city,open"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", action="append", required=True)
    ap.add_argument("--sizes", default="64,128,256,512")
    ap.add_argument("--families", default=FAMILIES)
    ap.add_argument("--maps", type=int, default=1, help="maps per family and size")
    ap.add_argument("--density", type=float, default=0.25)
    ap.add_argument("--goals", type=int, default=4)
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=7100, help="map seeds: none a dataset or a test uses")
    ap.add_argument("--tag", default="")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    grid = learnheur.make("GridWorld-v0")
    names = [c.split(":", 1)[-1].rstrip("/").split("/")[-1] for c in args.checkpoint]
    models = {n: load(c).bounded(args.eps) for n, c in zip(names, args.checkpoint)}
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        for fam in args.families.split(","):
            for i in range(args.maps):
                rng = np.random.default_rng([args.seed, size, len(rows)])
                occ = mapgen.generate(fam, rng, (size, size), args.density)
                free = np.argwhere(~occ)
                base = grid.problem(occ, tuple(map(int, free[0])), tuple(map(int, free[-1])))
                queries = []
                for _ in range(args.goals):
                    goal = tuple(int(x) for x in free[rng.integers(len(free))])
                    found = tries = 0
                    while found < args.starts and tries < 200:
                        tries += 1
                        start = tuple(int(x) for x in free[rng.integers(len(free))])
                        if start != goal and grid.connected(base, start, goal):
                            queries.append(base.with_endpoints(start, goal))
                            found += 1
                if not queries:
                    continue
                man = learnheur.astar_many(grid, queries)
                opt = man.cost
                row = {"size": size, "family": fam, "map": i, "queries": len(queries)}
                row["manhattan_expanded_mean"] = float(man.expanded.mean())
                results = {"weighted": learnheur.astar_many(grid, queries, weight=args.eps)}
                for n, h in models.items():
                    results[n] = [learnheur.astar(grid, q, h) for q in queries]
                for n, res in results.items():
                    cost = np.array([r.cost for r in res])
                    expanded = np.array([r.expanded for r in res])
                    assert np.all(cost <= args.eps * opt + 1e-9) and np.all(cost >= opt - 1e-9), (
                        size,
                        fam,
                        n,
                    )
                    row[n] = {
                        "ratio": round(float(expanded.sum() / man.expanded.sum()), 4),
                        "cost": round(float(np.mean(cost / np.maximum(opt, 1e-12))), 5),
                    }
                rows.append(row)
                print(json.dumps(row), flush=True)
    keys = ["weighted", *names]
    summary = {}
    for k in keys:
        summary[k] = {"all": geomean([r[k]["ratio"] for r in rows])}
        for size in sorted({r["size"] for r in rows}):
            summary[k][str(size)] = geomean([r[k]["ratio"] for r in rows if r["size"] == size])
        summary[k]["worst_cost"] = max(r[k]["cost"] for r in rows)
        summary[k]["slower"] = int(sum(r[k]["ratio"] > 1 for r in rows))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/transfer_validation.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    stem = "transfer_validation" + (f"-{args.tag}" if args.tag else "")
    (out / f"{stem}.json").write_text(
        json.dumps({"command": cmd, "rows": rows, "geomean": summary}, indent=2) + "\n"
    )
    lines = [
        f"`{cmd}` (eps {args.eps:g}, 4-connected; {args.goals} goals x {args.starts} starts a map; cells: "
        "total expansions / Manhattan's @ mean cost / optimal)",
        "",
        "| size | family | Manhattan expansions (mean) | " + " | ".join(keys) + " |",
        "|---|---|---|" + "---|" * len(keys),
    ]
    for r in rows:
        cells = " | ".join(f"{r[k]['ratio']:.3f} @ {r[k]['cost']:.4f}" for k in keys)
        lines.append(f"| {r['size']} | {r['family']} | {r['manhattan_expanded_mean']:,.0f} | {cells} |")
    lines += ["", "| geometric mean | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for g in [*(str(s) for s in sorted({r["size"] for r in rows})), "all"]:
        lines.append(f"| {g} | " + " | ".join(f"{summary[k][g]:.3f}" for k in keys) + " |")
    lines.append("| worst mean cost | " + " | ".join(f"{summary[k]['worst_cost']:.4f}" for k in keys) + " |")
    lines.append(
        "| maps made slower | " + " | ".join(f"{summary[k]['slower']} of {len(rows)}" for k in keys) + " |"
    )
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

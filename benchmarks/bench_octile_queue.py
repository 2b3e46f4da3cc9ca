"""The float bucket queue against the heap, A/B, on the shared maps (8-connected, octile).

Both kernels of :mod:`learnheur.search.lattice` run the same random connected queries of each map
(``--queries`` a map, seed 0), alternating over ``--repeat`` rounds; each query's time is its fastest
round, called straight from Python (so both pay the same dispatch). Every query is checked to give
the same closing count and cost on both. Writes ``octile_queue.json`` and ``.md`` to ``--out``.

Usage::

    python benchmarks/bench_octile_queue.py [--queries 48] [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.search import lattice

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import DATA, MAPS, REPO, random_queries  # noqa: E402

from learnheur_gridworld import load_movingai_map  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=48)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--maps", help="comma-separated subset (paths under movingai/)")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    grid = learnheur.make("GridWorld-v0", connectivity=8)
    rows = []
    for m in args.maps.split(",") if args.maps else MAPS:
        occ = load_movingai_map(DATA / m)
        free = np.argwhere(~occ)
        base = grid.problem(occ, tuple(map(int, free[0])), tuple(map(int, free[-1])))
        queries = random_queries(grid, base, args.queries, 0)
        graph = grid.array_graph(base)
        lat = graph.lattice
        ws = lattice.workspace(graph)
        ws.lock.release()
        pars = []
        for q in queries:
            kind, k, xy = grid.lower_bound_batch(q, np.array([q.goal]))
            root, target = (int(lat.cell_of_node[graph.node_of(s)]) for s in (q.start, q.goal))
            pars.append(
                (
                    int(lat.width),
                    int(kind),
                    root,
                    target,
                    1,
                    *map(float, xy[0]),
                    float(k),
                    1.0,
                    1.0,
                    np.inf,
                    1e-12,
                    0,
                )
            )
        table = np.zeros(1)
        kernels = {
            "heap": lambda par, ws=ws, table=table: lattice._heap(ws.lat_args, ws.args, par, table),
            "bucket": lambda par, ws=ws, table=table: lattice._fbucket(
                ws.lat_args, ws.args, par, table, ws.ring
            ),
        }
        for par in pars:  # compiled, and the same answers
            a, b = (fn(par) for fn in kernels.values())
            assert b[0] != lattice.HAND_OVER and a[1] == b[1] and a[8] == b[8], m
        best = {k: np.full(len(pars), np.inf) for k in kernels}
        perf = time.perf_counter
        for r in range(args.repeat):
            for name in list(kernels) if r % 2 == 0 else list(kernels)[::-1]:
                fn = kernels[name]
                for i, par in enumerate(pars):
                    t0 = perf()
                    fn(par)
                    best[name][i] = min(best[name][i], perf() - t0)
        expanded = sum(kernels["heap"](par)[1] for par in pars)
        row = {
            "map": m,
            "queries": len(pars),
            "expansions_per_query": round(expanded / len(pars), 1),
            "heap_ms": round(1e3 * float(best["heap"].sum()), 3),
            "bucket_ms": round(1e3 * float(best["bucket"].sum()), 3),
        }
        row["bucket_over_heap"] = round(row["bucket_ms"] / row["heap_ms"], 3)
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/bench_octile_queue.py " + " ".join(argv if argv is not None else sys.argv[1:])
    (out / "octile_queue.json").write_text(
        json.dumps({"command": cmd.strip(), "rows": rows}, indent=2) + "\n"
    )
    lines = [
        f"`{cmd.strip()}` (8-connected octile, {args.queries} random queries a map, fastest of {args.repeat} "
        "alternating rounds, ms in total)",
        "",
        "| map | expansions / query | heap | float bucket queue | bucket / heap |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['map']} | {r['expansions_per_query']:,} | {r['heap_ms']} | {r['bucket_ms']} | {r['bucket_over_heap']} |"
        )
    (out / "octile_queue.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

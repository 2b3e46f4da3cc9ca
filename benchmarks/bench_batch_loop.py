"""The compiled grid loops' own speed, through the batch API: time per query, fastest of many calls.

``bench_search.py`` times each planner a few rounds, interleaved with its peers, which is what a
user sees but moves by 5-10 % between runs on this machine. This script isolates the loops for an
A/B of two versions of the library: per map, 32 of its ``.scen`` queries and 32 random connected ones
(as ``bench_search.py`` picks them), planned in one ``learnheur.astar_many`` call ``--repeat`` times
back to back; each weight's figure is the fastest call over the queries. Weight 1 runs the bucket
loops (integer buckets 4-connected, float buckets 8-connected), any other weight the heap loop.
The sums of costs and expansions are written beside each time, so two versions can be checked to
give the same answers.

Usage (the previous version from a worktree, then this one, alternating)::

    PYTHONPATH=/tmp/old:/tmp/old/plugins python benchmarks/bench_batch_loop.py --tag before
    python benchmarks/bench_batch_loop.py --tag after
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import learnheur

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_rows  # noqa: E402
from bench_search import DATA, REPO, random_queries, scen_queries  # noqa: E402

MAPS = ["mapf/random-32-32-20.map", "mapf/maze-32-32-2.map", "mapf/room-32-32-4.map", "dao/den312d.map"]


def problems_of(grid, m):
    """32 of map ``m``'s ``.scen`` queries, evenly spaced, and 32 random connected ones."""
    problems, _ = scen_queries(grid, m, 32)
    return problems + random_queries(grid, problems[0], 32, seed=1)


def per_query_us(grid, queries, weight, repeat):
    """The fastest of ``repeat`` back-to-back batch calls, per query (us), and that call's result."""
    learnheur.astar_many(grid, queries, weight=weight)  # JIT and workspace warm-up
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = learnheur.astar_many(grid, queries, weight=weight)
        best = min(best, time.perf_counter() - t0)
    return best / len(queries) * 1e6, res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connectivity", type=int, choices=[4, 8], default=8)
    ap.add_argument(
        "--weights", default="1,1.2", help="comma-separated; 1: the bucket loops, else the heap loop"
    )
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--maps", help="comma-separated subset (paths under movingai/)")
    ap.add_argument("--tag", default="run")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    if not DATA.exists():
        sys.exit(f"shared data not found at {DATA}")
    grid = learnheur.make("GridWorld-v0", connectivity=args.connectivity)
    weights = [float(w) for w in args.weights.split(",")]
    rows = []
    for m in args.maps.split(",") if args.maps else MAPS:
        problems = problems_of(grid, m)
        base = problems[0]
        queries = base.queries([p.start for p in problems], [p.goal for p in problems])
        row = {"map": m, "queries": len(problems)}
        for w in weights:
            us, res = per_query_us(grid, queries, w, args.repeat)
            row[f"w{w:g}_us_per_query"] = round(us, 3)
            row[f"w{w:g}_cost_sum"] = round(float(np.sum(res.cost)), 6)
            row[f"w{w:g}_expanded_sum"] = int(np.sum(res.expanded))
        rows.append(row)
        print(json.dumps(row), flush=True)
    cmd = "python benchmarks/bench_batch_loop.py " + " ".join(sys.argv[1:] if argv is None else argv)
    write_rows(args.out, f"batch_loop{args.connectivity}-{args.tag}", cmd, rows)


if __name__ == "__main__":
    main()

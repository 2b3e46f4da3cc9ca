"""A map-shaped model on the shared MovingAI maps: expansions, cost and wall-clock against Manhattan.

The model was trained elsewhere (procedural 30x30 maps, say); being fully convolutional it runs on
every map size. For each map, ``--queries`` queries spread over its ``.scen`` file (4-connected: the
optimal cost is checked against BFS), A* in the compiled engine with

* ``h_adm``: Manhattan distance,
* ``learned``: ``clip(s * field, h_adm, eps * h_adm)``, one forward pass per query (every query has its
  own goal), ``s`` = ``--inflation`` (a number or ``calibrated``),

and the wall-clock of each, the learned one *including* the forward pass and the clip. Every path cost
is compared with the optimum and must stay within eps of it.

Amortisation: the same query is then solved again, the goal's field and its clipped table cached on
the problem, as every further query to that goal finds them (the queries of a map share one cache,
``Problem.with_endpoints``). That time is the search alone; ``field / (Manhattan - reused)`` is the
number of queries one goal must serve before the learned heuristic wins on wall-clock (``-`` where the
search alone is slower). Manhattan and reused times are medians of ``--repeat`` runs.

Usage::

    python benchmarks/movingai_learned.py --checkpoint runs/u-phs40000-3600 [--queries 16 --eps 2]

Writes ``movingai_learned.json`` and ``movingai_learned.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import BoundedHeuristic
from learnheur.heuristics.learned import LearnedHeuristic

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import median_time  # noqa: E402
from bench_search import DATA, bfs, scen_of  # noqa: E402 - the sibling script's map helpers
from movingai_transfer import MAPS  # noqa: E402 - every shared map, smallest first


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a GridWorld-v0 (4-connected) map-shaped model")
    ap.add_argument("--queries", type=int, default=16)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--inflation", default="1", help="a factor >= 1 or 'calibrated'")
    ap.add_argument("--maps", help="comma-separated subset of the maps (paths under movingai/)")
    ap.add_argument(
        "--repeat", type=int, default=5, help="Manhattan and reused-field times: median of this many runs"
    )
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    inflation = args.inflation if args.inflation == "calibrated" else float(args.inflation)
    grid = learnheur.make("GridWorld-v0")
    learned = LearnedHeuristic(args.checkpoint, name="learned", inflation=inflation)
    maps = args.maps.split(",") if args.maps else MAPS
    rows = []
    for m in maps:
        if not (DATA / m).exists():
            print(f"skipping {m}: not in {DATA}", file=sys.stderr)
            continue
        problems = grid.problems_from_scen(DATA / scen_of(m), DATA / m)
        pick = np.linspace(0, len(problems) - 1, args.queries).round().astype(int)
        problems = [problems[i] for i in pick]
        occ = problems[0].context["occupancy"]
        learnheur.astar(grid, problems[0], engine="compiled")  # JIT warm-up and graph build, not timed
        base = {"expanded": 0, "s": 0.0}
        mine = {"expanded": 0, "s": 0.0, "heuristic_s": 0.0, "reused_s": 0.0, "fields": 0}
        ratios = []
        for p in problems:
            opt = bfs(occ, p.start)[p.goal]
            # Every query's problem shares the map's cache (graph built once, as for Manhattan); the
            # field is cached per goal, so the first learned search of a goal computes it.
            t, a = median_time(args.repeat, learnheur.astar, grid, p, engine="compiled")
            base["s"] += t
            bounded = BoundedHeuristic(learned, args.eps)
            passes = learned.forward_passes
            t0 = time.perf_counter()
            b = learnheur.astar(grid, p, heuristic=bounded, engine="compiled")
            mine["s"] += time.perf_counter() - t0
            mine["heuristic_s"] += b.time_heuristic_s
            mine["fields"] += learned.forward_passes - passes
            # again, the goal's field and its clip cached: what every further query to this goal pays
            t, b2 = median_time(args.repeat, learnheur.astar, grid, p, heuristic=bounded, engine="compiled")
            mine["reused_s"] += t
            assert b2.expanded == b.expanded and b2.cost == b.cost
            assert a.cost == opt, (m, p.start, p.goal, a.cost, opt)
            assert b.cost <= args.eps * opt + 1e-9, (m, p.start, p.goal, b.cost, opt)
            base["expanded"] += a.expanded
            mine["expanded"] += b.expanded
            ratios.append(b.cost / opt if opt > 0 else 1.0)
        rows.append(
            {
                "map": m,
                "size": list(occ.shape),
                "free_cells": int((~occ).sum()),
                "queries": len(problems),
                "manhattan_expanded_mean": base["expanded"] / len(problems),
                "learned_expanded_ratio_total": mine["expanded"] / max(1, base["expanded"]),
                "cost_ratio_mean": float(np.mean(ratios)),
                "cost_ratio_max": float(np.max(ratios)),
                "manhattan_ms_per_query": 1e3 * base["s"] / len(problems),
                "learned_ms_per_query": 1e3 * mine["s"] / len(problems),
                "learned_heuristic_ms_per_query": 1e3 * mine["heuristic_s"] / len(problems),
                "learned_reused_field_ms_per_query": 1e3 * mine["reused_s"] / len(problems),
                "forward_passes": mine["fields"],
            }
        )
        r = rows[-1]
        gain = r["manhattan_ms_per_query"] - r["learned_reused_field_ms_per_query"]
        field_ms = r["learned_ms_per_query"] - r["learned_reused_field_ms_per_query"]
        r["break_even_queries_per_goal"] = field_ms / gain if gain > 0 else None
        print(json.dumps(rows[-1]), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/movingai_learned.py " + " ".join(argv if argv is not None else sys.argv[1:])
    meta = {"command": cmd, "eps": args.eps, "inflation": learned.inflation, "checkpoint": args.checkpoint}
    (out / "movingai_learned.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    lines = [
        f"`{cmd}` (eps {args.eps:g}, inflation {learned.inflation:g}, compiled engine, one forward pass per query)",
        "",
        "| map | size | Manhattan expansions (mean) | learned expansions vs Manhattan | cost / optimal mean (max) "
        "| Manhattan ms/query | learned ms/query (of which field + clip) | wall-clock learned / Manhattan "
        "| learned ms/query, goal's field reused | queries per goal to break even |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['map']} | {r['size'][0]}x{r['size'][1]} | {r['manhattan_expanded_mean']:,.0f} | "
            f"{r['learned_expanded_ratio_total']:.3f} | {r['cost_ratio_mean']:.4f} ({r['cost_ratio_max']:.3f}) | "
            f"{r['manhattan_ms_per_query']:.2f} | {r['learned_ms_per_query']:.2f} ({r['learned_heuristic_ms_per_query']:.2f}) | "
            f"{r['learned_ms_per_query'] / r['manhattan_ms_per_query']:.1f}x | "
            f"{r['learned_reused_field_ms_per_query']:.2f} | "
            f"{'-' if r['break_even_queries_per_goal'] is None else format(r['break_even_queries_per_goal'], '.0f')} |"
        )
    (out / "movingai_learned.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

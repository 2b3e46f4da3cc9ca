"""Search and exploration throughput on the shared MovingAI maps, side by side with networkx.

Runs the same 4-connected queries (taken from each map's ``.scen`` file) through
``learnheur.astar`` (Manhattan ``h_adm``) and ``networkx.astar_path`` (same heuristic, graph built
beforehand and not timed), checks that every cost agrees with an exact BFS, and times backward PHS
on the same problems. Both are timed in one run, interleaved per query, so the ratio is robust to
the noise of a shared machine.

Usage::

    python benchmarks/bench_search.py [--queries 32] [--out benchmarks/results]

Writes ``search.json`` and ``search.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections import deque
from pathlib import Path

import networkx as nx
import numpy as np

import learnheur
from learnheur.explore import BackwardPHS

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "movingai"
MAPS = [
    "mapf/random-32-32-20.map",
    "mapf/maze-32-32-2.map",
    "mapf/room-32-32-4.map",
    "dao/den312d.map",
    "da2/ht_chantry.map",
    "dao/arena2.map",
    "mazes/maze512-8-0.map",
]
SCEN = {m: (m[:-4] + "-random-1.scen") if m.startswith("mapf/") else m + ".scen" for m in MAPS}


def bfs(occ, start):
    h, w = occ.shape
    dist = {start: 0}
    q = deque([start])
    while q:
        r, c = q.popleft()
        for r2, c2 in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= r2 < h and 0 <= c2 < w and not occ[r2, c2] and (r2, c2) not in dist:
                dist[(r2, c2)] = dist[(r, c)] + 1
                q.append((r2, c2))
    return dist


def nx_graph(occ):
    graph = nx.grid_2d_graph(*occ.shape)
    graph.remove_nodes_from([tuple(map(int, rc)) for rc in np.argwhere(occ)])
    return graph


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=32, help="queries per map, spread over the .scen buckets")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    ap.add_argument("--k-expl", type=float, default=4.25)
    args = ap.parse_args(argv)
    if not DATA.exists():
        sys.exit(f"shared data not found at {DATA}")
    grid = learnheur.make("GridWorld-v0")
    rows = []
    for m in MAPS:
        problems = grid.problems_from_scen(DATA / SCEN[m], DATA / m)
        pick = np.linspace(0, len(problems) - 1, args.queries).round().astype(int)
        problems = [problems[i] for i in pick]
        occ = problems[0].context["occupancy"]
        graph = nx_graph(occ)
        dist_checks = 0
        t_lh = t_nx = t_phs = 0.0
        exp_lh = phs_samples = 0
        for p in problems:
            exact = bfs(occ, p.start).get(p.goal)
            t0 = time.perf_counter()
            res = learnheur.astar(grid, p)
            t1 = time.perf_counter()
            path = nx.astar_path(graph, p.start, p.goal, heuristic=lambda a, b: abs(a[0] - b[0]) + abs(a[1] - b[1]))
            t2 = time.perf_counter()
            x = BackwardPHS(args.k_expl).explore(grid, p)
            t3 = time.perf_counter()
            if exact is None:
                assert res.path is None
            else:
                assert res.cost == exact == len(path) - 1, (m, p.start, p.goal, res.cost, exact, len(path) - 1)
                dist_checks += 1
            t_lh += t1 - t0
            t_nx += t2 - t1
            t_phs += t3 - t2
            exp_lh += res.expanded
            phs_samples += len(x)
        rows.append(
            {
                "map": m,
                "shape": list(occ.shape),
                "queries": len(problems),
                "costs_checked_against_bfs": dist_checks,
                "learnheur_s": round(t_lh, 4),
                "networkx_s": round(t_nx, 4),
                "speedup_vs_networkx": round(t_nx / t_lh, 2),
                "expansions": exp_lh,
                "expansions_per_s": round(exp_lh / t_lh),
                "us_per_expansion": round(1e6 * t_lh / exp_lh, 3),
                "phs_samples": phs_samples,
                "phs_samples_per_s": round(phs_samples / t_phs),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "command": "python benchmarks/bench_search.py " + " ".join(argv or sys.argv[1:]),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "learnheur": learnheur.__version__,
        "networkx": nx.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    (out / "search.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    cols = ["map", "queries", "expansions", "us_per_expansion", "expansions_per_s", "speedup_vs_networkx", "phs_samples_per_s"]
    lines = [f"Command: `{meta['command']}` ({meta['date']}, Python {meta['python']}, networkx {meta['networkx']})", ""]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for r in rows:
        lines.append("| " + " | ".join(str(r[c]) for c in cols) + " |")
    total_lh = sum(r["learnheur_s"] for r in rows)
    total_nx = sum(r["networkx_s"] for r in rows)
    lines += ["", f"Total: learnheur {total_lh:.3f} s, networkx {total_nx:.3f} s, ratio {total_nx / total_lh:.2f}x; "
              f"median per-map speedup {statistics.median(r['speedup_vs_networkx'] for r in rows):.2f}x."]
    (out / "search.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

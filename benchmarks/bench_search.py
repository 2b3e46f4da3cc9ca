"""Search and exploration throughput on the shared MovingAI maps, side by side with its peers.

Runs the same 4-connected queries (taken from each map's ``.scen`` file) through learnheur's A*
(Python engine and compiled engine, Manhattan ``h_adm``), ``networkx.astar_path`` (same heuristic,
graph built beforehand and not timed) and, when installed (``pip install -e ".[bench]"``), the compiled
grid planners ``nano-astar`` and ``pyastar2d``, and a ``scipy.sparse.csgraph`` reference (a whole-map
breadth-first search from the start, 4-connected, or Dijkstra, 8-connected, on the same CSR graph: it
touches every reachable cell, so it is reported as nodes per second); checks every cost against an
exact BFS; and times
backward PHS on the same problems with both engines. All peers run interleaved per query in one
process, so the ratios are robust to the noise of a shared machine.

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
from learnheur_gridworld import load_movingai_scen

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


def scen_of(m: str) -> str:
    """The ``.scen`` file of map ``m`` (the MAPF benchmark names its scenario files differently)."""
    return (m[:-4] + "-random-1.scen") if m.startswith("mapf/") else m + ".scen"


SCEN = {m: scen_of(m) for m in MAPS}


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


def _phs_python(grid, problem, k_expl):
    from learnheur.explore import from_search
    from learnheur.heuristics import AdmissibleHeuristic
    from learnheur.search import best_first

    search = best_first(
        grid, problem, AdmissibleHeuristic(), direction="backward", prolong=k_expl, engine="python"
    )
    return from_search(problem, search, exact_closed=True, include_open=True)


def manhattan(a, b):
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def octile(a, b):
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return dr + dc + (2**0.5 - 2) * min(dr, dc)


def nx_graph8(occ):
    """8-connected, sqrt(2) diagonals, no corner cutting (MovingAI's model)."""
    graph = nx_graph(occ)
    nx.set_edge_attributes(graph, 1.0, "weight")
    h, w = occ.shape
    free = ~occ
    for r in range(h - 1):
        for c in range(w):
            for dc in (-1, 1):
                c2 = c + dc
                if 0 <= c2 < w and free[r, c] and free[r + 1, c2] and free[r + 1, c] and free[r, c2]:
                    graph.add_edge((r, c), (r + 1, c2), weight=2**0.5)
    return graph


def nx_graph(occ):
    graph = nx.grid_2d_graph(*occ.shape)
    graph.remove_nodes_from([tuple(map(int, rc)) for rc in np.argwhere(occ)])
    return graph


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=32, help="queries per map, spread over the .scen buckets")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    ap.add_argument("--k-expl", type=float, default=4.25)
    ap.add_argument(
        "--connectivity",
        type=int,
        choices=[4, 8],
        default=4,
        help="8: octile costs, no corner cutting (checked against the .scen optimal lengths)",
    )
    args = ap.parse_args(argv)
    if not DATA.exists():
        sys.exit(f"shared data not found at {DATA}")
    eight = args.connectivity == 8
    grid = learnheur.make("GridWorld-v0", connectivity=args.connectivity)
    try:
        import nano_astar
    except ImportError:
        nano_astar = None
    try:
        import pyastar2d
    except ImportError:
        pyastar2d = None
    try:
        from scipy.sparse import csgraph, csr_matrix
    except ImportError:
        csgraph = None
    rows = []
    for m in MAPS:
        problems = grid.problems_from_scen(DATA / SCEN[m], DATA / m)
        reference = [q.optimal_length for q in load_movingai_scen(DATA / SCEN[m])]
        pick = np.linspace(0, len(problems) - 1, args.queries).round().astype(int)
        problems = [problems[i] for i in pick]
        reference = [reference[i] for i in pick]
        occ = problems[0].context["occupancy"]
        graph = nx_graph8(occ) if eight else nx_graph(occ)
        occ_u8 = occ.astype(np.uint8)
        weights = np.where(occ, np.inf, 1.0).astype(np.float32)
        learnheur.astar(grid, problems[0], engine="compiled")  # JIT warm-up and graph build, not timed
        t = dict.fromkeys(
            [
                "python",
                "compiled",
                "networkx",
                "nano_astar",
                "pyastar2d",
                "scipy",
                "phs_python",
                "phs_compiled",
            ],
            0.0,
        )
        expansions = phs_samples = checked = scipy_nodes = 0
        if csgraph is not None:
            ag = grid.array_graph(problems[0])
            sp = csr_matrix((ag.costs, ag.indices, ag.indptr), shape=(len(ag.indptr) - 1,) * 2)
        for p, ref in zip(problems, reference):
            exact = ref if eight else bfs(occ, p.start).get(p.goal)
            t0 = time.perf_counter()
            res = learnheur.astar(grid, p, engine="python")
            t1 = time.perf_counter()
            fast = learnheur.astar(grid, p, engine="compiled")
            t2 = time.perf_counter()
            nx_cost = nx.astar_path_length(graph, p.start, p.goal, heuristic=octile if eight else manhattan)
            t3 = time.perf_counter()
            t["python"] += t1 - t0
            t["compiled"] += t2 - t1
            t["networkx"] += t3 - t2
            costs = {"python": res.cost, "compiled": fast.cost, "networkx": nx_cost}
            if nano_astar is not None:
                t4 = time.perf_counter()
                nano = nano_astar.astar(
                    occ_u8, p.start, p.goal, heuristic="octile" if eight else "manhattan", diagonal=eight
                )
                t["nano_astar"] += time.perf_counter() - t4
                costs["nano_astar"] = nano[1]
            if csgraph is not None:
                s0, s1 = ag.node_of(p.start), ag.node_of(p.goal)
                t4 = time.perf_counter()
                if eight:
                    dist = csgraph.dijkstra(sp, indices=s0)
                    reached, sc = int(np.isfinite(dist).sum()), float(dist[s1])
                else:
                    order, pred = csgraph.breadth_first_order(sp, s0, return_predecessors=True)
                    reached, sc, v = len(order), 0.0, s1
                    while v != s0:
                        v, sc = pred[v], sc + 1.0
                t["scipy"] += time.perf_counter() - t4
                scipy_nodes += reached
                costs["scipy"] = round(sc, 9) if eight else sc
            if pyastar2d is not None and not eight:  # its diagonal move model is not ours: 4-connected only
                t4 = time.perf_counter()
                pa = pyastar2d.astar_path(weights, p.start, p.goal, allow_diagonal=False)
                t["pyastar2d"] += time.perf_counter() - t4
                costs["pyastar2d"] = len(pa) - 1
            for eng in ("python", "compiled"):
                t4 = time.perf_counter()
                x = (
                    BackwardPHS(args.k_expl).explore(grid, p)
                    if eng == "compiled"
                    else _phs_python(grid, p, args.k_expl)
                )
                t[f"phs_{eng}"] += time.perf_counter() - t4
            phs_samples += len(x)
            # .scen lengths carry about six significant digits; the peers must agree among themselves exactly
            spread = max(costs.values()) - min(costs.values())
            assert exact is not None and spread < 1e-6 and abs(res.cost - exact) <= 1e-3 + 1e-5 * exact, (
                m,
                p.start,
                p.goal,
                costs,
                exact,
            )
            assert res.expanded == fast.expanded and res.path == fast.path
            checked += 1
            expansions += res.expanded
        row = {
            "map": m,
            "shape": list(occ.shape),
            "queries": len(problems),
            "costs_checked": checked,
            "expansions": expansions,
        }
        for k, v in t.items():
            if v:
                row[f"{k}_s"] = round(v, 5)
        row["python_us_per_expansion"] = round(1e6 * t["python"] / expansions, 3)
        row["compiled_ns_per_expansion"] = round(1e9 * t["compiled"] / expansions, 1)
        row["compiled_vs_networkx"] = round(t["networkx"] / t["compiled"], 1)
        row["compiled_vs_python"] = round(t["python"] / t["compiled"], 1)
        if t["nano_astar"]:
            row["compiled_over_nano_astar"] = round(t["compiled"] / t["nano_astar"], 2)
        if t["pyastar2d"]:
            row["compiled_over_pyastar2d"] = round(t["compiled"] / t["pyastar2d"], 2)
        if t["scipy"]:
            row["scipy_nodes_per_s"] = round(scipy_nodes / t["scipy"])
            row["compiled_over_scipy"] = round(t["compiled"] / t["scipy"], 2)
        row["phs_samples"] = phs_samples
        row["phs_samples_per_s_python"] = round(phs_samples / t["phs_python"])
        row["phs_samples_per_s_compiled"] = round(phs_samples / t["phs_compiled"])
        rows.append(row)
        print(json.dumps(row), flush=True)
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
    stem = "search" if not eight else "search8"
    (out / f"{stem}.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    cols = [
        "map",
        "queries",
        "expansions",
        "python_us_per_expansion",
        "compiled_ns_per_expansion",
        "compiled_vs_python",
        "compiled_vs_networkx",
        "compiled_over_nano_astar",
        "compiled_over_pyastar2d",
        "scipy_nodes_per_s",
        "compiled_over_scipy",
        "phs_samples_per_s_python",
        "phs_samples_per_s_compiled",
    ]
    lines = [
        f"Command: `{meta['command']}` ({meta['date']}, Python {meta['python']}, networkx {meta['networkx']})",
        "",
    ]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for r in rows:
        lines.append("| " + " | ".join(str(r.get(c, "-")) for c in cols) + " |")
    totals = {
        k: sum(r.get(f"{k}_s", 0.0) for r in rows)
        for k in ("python", "compiled", "networkx", "nano_astar", "pyastar2d", "scipy")
    }
    lines += [
        "",
        "Total seconds over all queries: " + ", ".join(f"{k} {v:.3f}" for k, v in totals.items() if v) + ".",
    ]
    if totals["nano_astar"]:
        lines.append(
            f"compiled / nano-astar = {totals['compiled'] / totals['nano_astar']:.2f}; "
            f"networkx / compiled = {totals['networkx'] / totals['compiled']:.1f}; "
            f"python / compiled = {totals['python'] / totals['compiled']:.1f}; "
            f"median per-map compiled / nano-astar = {statistics.median(r['compiled_over_nano_astar'] for r in rows):.2f}."
        )
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

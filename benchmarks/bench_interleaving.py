"""Interleaving planners query by query (as the old bench_search did) against one loop per planner.

For three shared maps, 32 `.scen` queries: per query the Python engine, learnheur's compiled
``astar``, networkx and nano-astar in turn (the old order), then each of ``astar`` and nano-astar in
a loop of its own (fastest of 3). Prints both totals.

Usage::

    python benchmarks/bench_interleaving.py   # needs pip install -e ".[fast,bench]"
"""

import sys
import time
from pathlib import Path

import nano_astar
import networkx as nx
import numpy as np

import learnheur

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import DATA, manhattan, nx_graph, scen_of  # noqa: E402

grid = learnheur.make("GridWorld-v0")
for m in ["mapf/random-32-32-20.map", "dao/arena2.map", "mazes/maze512-8-0.map"]:
    ps = grid.problems_from_scen(DATA / scen_of(m), DATA / m)
    ps = [ps[i] for i in np.linspace(0, len(ps) - 1, 32).round().astype(int)]
    occ = ps[0].context["occupancy"]
    u8 = occ.astype(np.uint8)
    G = nx_graph(occ)
    learnheur.astar(grid, ps[0])
    nano_astar.astar(u8, ps[0].start, ps[0].goal, heuristic="manhattan", diagonal=False)
    inter = {"lh": 0.0, "nano": 0.0}
    for p in ps:  # the old benchmark's order: python engine, compiled, networkx, nano, per query
        learnheur.astar(grid, p, engine="python")
        t = time.perf_counter()
        learnheur.astar(grid, p)
        inter["lh"] += time.perf_counter() - t
        nx.astar_path_length(G, p.start, p.goal, heuristic=manhattan)
        t = time.perf_counter()
        nano_astar.astar(u8, p.start, p.goal, heuristic="manhattan", diagonal=False)
        inter["nano"] += time.perf_counter() - t
    own = {}
    for k, f in (
        ("lh", lambda p: learnheur.astar(grid, p)),
        (
            "nano",
            lambda p, u8=u8: nano_astar.astar(u8, p.start, p.goal, heuristic="manhattan", diagonal=False),
        ),
    ):
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            for p in ps:
                f(p)
            best = min(best, time.perf_counter() - t)
        own[k] = best
    print(
        m,
        "interleaved lh {:.2f} ms nano {:.2f} ms (ratio {:.2f}) | own loops lh {:.2f} nano {:.2f} (ratio {:.2f})".format(
            1e3 * inter["lh"],
            1e3 * inter["nano"],
            inter["lh"] / inter["nano"],
            1e3 * own["lh"],
            1e3 * own["nano"],
            own["lh"] / own["nano"],
        ),
    )

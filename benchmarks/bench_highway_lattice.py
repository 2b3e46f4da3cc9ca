"""Highway-v0's per-problem set-up: sampling a procedural problem and building its lattice.

Sampling draws traffic until the goal region is reachable (a compiled reachability pass; older
versions ran A* on the whole lattice at each try), and planning on a problem builds its lattice, so
on long roads these are what data generation and every benchmark wait for. Per road size of ``--sizes`` (``cells x steps``): the time to sample
``--problems`` problems (seeded by ``--seed``, the tries that failed included), then per problem the
fastest of ``--repeat`` builds of the forward graph (the moves and the CSR) and of the backward one,
each from an empty problem cache. It uses only the domain's public methods, so the same command runs
on an older tree (``PYTHONPATH=old/tree:old/tree/plugins``) for a side-by-side comparison.

Usage::

    python benchmarks/bench_highway_lattice.py [--sizes 100x30,400x80] [--problems 6] [--repeat 3]

Writes ``highway_lattice.json``/``.md`` (``--out-name``) to ``--out``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

import learnheur

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_rows  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _size(text: str) -> tuple[int, int]:
    cells, steps = (int(x) for x in text.lower().split("x"))
    return cells, steps


def measure(cells: int, steps: int, problems: int, seed: int, repeat: int) -> dict:
    domain = learnheur.make("Highway-v0", goal_distance=cells, horizon=steps)
    t0 = time.perf_counter()
    made = [domain.sample_problem(np.random.default_rng([seed, i])) for i in range(problems)]
    sample_s = time.perf_counter() - t0
    forward, backward, nodes, edges = [], [], [], []
    for p in made:
        best = {"forward": np.inf, "backward": np.inf}
        for _ in range(repeat):
            for direction in ("forward", "backward"):
                p.cache.clear()  # the moves are shared by both directions: each build makes them anew
                t = time.perf_counter()
                graph = domain.array_graph(p, direction=direction)
                best[direction] = min(best[direction], time.perf_counter() - t)
        forward.append(best["forward"])
        backward.append(best["backward"])
        nodes.append(len(graph.indptr) - 1)
        edges.append(len(graph.indices))
    return {
        "road": f"{cells} x {steps}",
        "problems": problems,
        "nodes_mean": float(np.mean(nodes)),
        "edges_mean": float(np.mean(edges)),
        "sample_s_per_problem": sample_s / problems,
        "forward_graph_ms": 1e3 * float(np.mean(forward)),
        "backward_graph_ms": 1e3 * float(np.mean(backward)),
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100x30,400x80", help="road cells x time steps, comma-separated")
    ap.add_argument("--problems", type=int, default=6)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    ap.add_argument("--out-name", default="highway_lattice")
    args = ap.parse_args(argv)
    sizes = [_size(s) for s in args.sizes.split(",")]
    rows = [measure(c, t, args.problems, args.seed, args.repeat) for c, t in sizes]
    command = "python benchmarks/bench_highway_lattice.py " + shlex.join(
        sys.argv[1:] if argv is None else argv
    )
    result = write_rows(
        args.out,
        args.out_name,
        command,
        rows,
        cell=lambda x: f"{x:,.3g}" if isinstance(x, float) else str(x),
        notes="sample_s_per_problem: sampling's wall-clock over the problems (its failed tries included); "
        "*_graph_ms: the mean over the problems of each build's fastest round, from an empty cache.",
    )
    return result


if __name__ == "__main__":
    main()

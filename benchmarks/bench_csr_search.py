"""Searches on the largest CSR graphs: exhaustive backward Dijkstra and A* with ``h_adm``.

The domains whose graphs are not grid lattices (``DoubleIntegrator-v0``, ``Highway-v0``) search on
the general CSR loops. The exhaustive backward search is what the clipped oracle and Dijkstra labels
cost, A* with ``h_adm`` is the baseline every learned row is timed against, so both are timed here,
per domain of ``--domains``, on ``--problems`` sampled problems (seeded by ``--seed``): each search's
fastest and median of ``--repeat`` rounds, after one untimed round (graph, workspace, JIT), through
the public ``best_first``/``astar`` calls, so the same command runs on an older tree
(``PYTHONPATH=old/tree:old/tree/plugins``) for a side-by-side comparison.

Usage::

    python benchmarks/bench_csr_search.py [--domains di256,highway400] [--problems 3] [--repeat 5]

Writes ``csr_search.json``/``.md`` (``--out-name``) to ``--out``.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import ZeroHeuristic
from learnheur.search.astar import best_first

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_rows  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

#: name -> (registered domain, its parameters)
DOMAINS = {
    "di256": ("DoubleIntegrator-v0", {"size": (256, 256), "density": 0.2}),
    "di30": ("DoubleIntegrator-v0", {"size": (30, 30), "density": 0.2}),
    "highway400": ("Highway-v0", {"goal_distance": 400, "horizon": 80}),
    "highway30": ("Highway-v0", {"goal_distance": 30, "horizon": 10}),
}


def _timed(fn, repeat: int) -> tuple[float, float, object]:
    fn()  # graph, workspace and JIT warm-up
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times)), out


def measure(name: str, problems: int, seed: int, repeat: int) -> dict:
    env_id, params = DOMAINS[name]
    domain = learnheur.make(env_id, **params)
    made = [domain.sample_problem(np.random.default_rng([seed, i])) for i in range(problems)]
    row = {
        "domain": name,
        "env": env_id,
        "params": {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()},
    }
    cols = {"dijkstra": [], "astar_h_adm": []}
    expanded = {"dijkstra": [], "astar_h_adm": []}
    for p in made:
        runs = {
            "dijkstra": lambda p=p: best_first(
                domain, p, ZeroHeuristic(), direction="backward", prolong=math.inf
            ),
            "astar_h_adm": lambda p=p: learnheur.astar(domain, p, engine="compiled"),
        }
        for k, fn in runs.items():
            fastest, median, out = _timed(fn, repeat)
            cols[k].append((fastest, median))
            expanded[k].append(out.expanded)
    for k, v in cols.items():
        row[f"{k}_expanded_mean"] = float(np.mean(expanded[k]))
        row[f"{k}_fastest_ms"] = 1e3 * float(np.mean([a for a, _ in v]))
        row[f"{k}_median_ms"] = 1e3 * float(np.mean([b for _, b in v]))
        row[f"{k}_ns_per_expansion"] = 1e9 * float(np.sum([a for a, _ in v]) / max(1, np.sum(expanded[k])))
    return row


def _cell(x) -> str:
    if not isinstance(x, float):
        return str(x)
    return f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.4g}"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domains", default="di256,highway400", help=f"comma-separated, of {', '.join(DOMAINS)}")
    ap.add_argument("--problems", type=int, default=3)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    ap.add_argument("--out-name", default="csr_search")
    args = ap.parse_args(argv)
    names = args.domains.split(",")
    unknown = [n for n in names if n not in DOMAINS]
    if unknown:
        ap.error(f"unknown domain(s) {', '.join(unknown)}; choose from {', '.join(DOMAINS)}")
    rows = [measure(n, args.problems, args.seed, args.repeat) for n in names]
    command = "python benchmarks/bench_csr_search.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    result = write_rows(
        args.out,
        args.out_name,
        command,
        rows,
        cols=[c for c in rows[0] if c not in ("env", "params")],
        cell=_cell,
        notes="Per problem, each search's fastest and median of the rounds, then the mean over the problems; "
        "ns_per_expansion: the fastest rounds' total over the expansions. dijkstra: exhaustive backward "
        "search from the goal (zero heuristic); astar_h_adm: the domain's admissible heuristic, forward.",
    )
    return result


if __name__ == "__main__":
    main()

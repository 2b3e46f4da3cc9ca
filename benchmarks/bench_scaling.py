"""How search, exploration, training and dataset generation scale: map size and workers.

For random maps of 30x30, 512x512 and 1024x1024 (the grid world's density, 4-connected), on the
same problems: compiled A* with Manhattan (time per query and per expansion, costs checked against
``scipy.sparse.csgraph`` breadth-first search), backward PHS at ``k_expl = 4.25`` (samples per
second), and a ``field-cnn`` training step on one map labelled everywhere (labelled cells per
second) and its inference (one forward pass per map). Then dataset generation (backward PHS, the
compiled engine) with one worker against two on the same scenarios: the throughput ratio.

Usage::

    python benchmarks/bench_scaling.py [--queries 8] [--sizes 30,512,1024] [--out benchmarks/results]

Writes ``scaling.json`` and ``scaling.md`` to ``--out``. Needs ``scipy`` (``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.sparse import csgraph, csr_matrix

import learnheur
from learnheur.data import generate
from learnheur.explore import BackwardPHS

REPO = Path(__file__).resolve().parents[1]


def _csr(graph):
    """An array graph as a scipy sparse matrix (built once per map)."""
    return csr_matrix((graph.costs, graph.indices, graph.indptr), shape=(len(graph.indptr) - 1,) * 2)


def _exact(sp, start, goal) -> float:
    """The BFS distance from ``start`` to ``goal`` (unit costs) with scipy."""
    order, pred = csgraph.breadth_first_order(sp, start, return_predecessors=True)
    d, v = 0.0, goal
    while v != start:
        v, d = pred[v], d + 1.0
    return d


def search_rows(sizes, queries, k_expl, seed):
    rows = []
    for size in sizes:
        grid = learnheur.make("GridWorld-v0", size=size)
        rng = np.random.default_rng(seed)
        occ_problem = grid.sample_problem(rng)  # one map per size; queries are endpoint pairs on it
        free = np.argwhere(~occ_problem.context["occupancy"])
        problems = []
        while len(problems) < queries:
            a, b = free[rng.choice(len(free), 2, replace=False)]
            p = occ_problem.with_endpoints(tuple(map(int, a)), tuple(map(int, b)))
            if learnheur.astar(grid, p, engine="compiled").path is not None:  # also JIT and graph warm-up
                problems.append(p)
        graph = grid.array_graph(problems[0])
        sp = _csr(graph)
        t_astar = t_phs = 0.0
        expansions = samples = 0
        for p in problems:
            t0 = time.perf_counter()
            res = learnheur.astar(grid, p, engine="compiled")
            t1 = time.perf_counter()
            x = BackwardPHS(k_expl).explore(grid, p)
            t2 = time.perf_counter()
            t_astar += t1 - t0
            t_phs += t2 - t1
            expansions += res.expanded
            samples += len(x)
            exact = _exact(sp, graph.node_of(p.start), graph.node_of(p.goal))
            assert res.cost == exact, (size, p.start, p.goal, res.cost, exact)
        row = {
            "size": size,
            "free_cells": int(len(free)),
            "queries": queries,
            "astar_ms_per_query": round(1e3 * t_astar / queries, 3),
            "astar_ns_per_expansion": round(1e9 * t_astar / expansions, 1),
            "astar_expansions_per_query": round(expansions / queries),
            "phs_samples_per_s": round(samples / t_phs),
            "phs_ms_per_scenario": round(1e3 * t_phs / queries, 3),
        }
        row.update(training_row(grid, problems[0], sp))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def training_row(grid, problem, sp, steps: int = 3):
    """A field-cnn step on one map labelled at every reachable cell, and its inference time."""
    import torch

    from learnheur.models import asymmetric_loss
    from learnheur.models.field import FieldCNN

    torch.manual_seed(0)
    ctx = {k: np.asarray(v)[None] for k, v in problem.context.items()}
    goal = np.asarray([problem.goal])
    x = torch.from_numpy(np.ascontiguousarray(grid.encode_fields(ctx, goal), dtype=np.float32))
    h = torch.from_numpy(np.ascontiguousarray(grid.lower_bound_fields(ctx, goal), dtype=np.float32))
    graph = grid.array_graph(problem, direction="backward")  # moves are symmetric: the same graph as ``sp``
    dist = csgraph.dijkstra(sp, indices=graph.node_of(problem.goal))
    y = torch.zeros_like(h)
    mask = torch.zeros(h.shape, dtype=torch.bool)
    ok = np.isfinite(dist)
    rc = graph.coords[ok].astype(int)
    y[0, 0, rc[:, 0], rc[:, 1]] = torch.from_numpy(dist[ok].astype(np.float32))
    mask[0, 0, rc[:, 0], rc[:, 1]] = True
    model = FieldCNN(x.shape[1]).to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    xs = x.to(memory_format=torch.channels_last)
    times = []
    for _ in range(steps + 1):  # the first step warms up
        t0 = time.perf_counter()
        pred = model(xs, h)
        loss = asymmetric_loss(pred[mask], y[mask])
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    step = float(np.median(times[1:]))
    with torch.no_grad():
        model(xs, h)
        t0 = time.perf_counter()
        model(xs, h)
        infer = time.perf_counter() - t0
    labels = int(mask.sum())
    return {
        "field_train_step_s": round(step, 4),
        "field_train_labels_per_s": round(labels / step),
        "field_inference_ms_per_map": round(1e3 * infer, 2),
    }


def worker_rows(scenarios, size, k_expl):
    grid = learnheur.make("GridWorld-v0", size=size)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        generate(
            grid,
            BackwardPHS(k_expl),
            scenarios=64,
            seed=99,
            out=Path(tmp) / "warm",
            workers=1,
            progress=False,
        )
        for workers in (1, 2):
            t0 = time.perf_counter()
            m = generate(
                grid,
                BackwardPHS(k_expl),
                scenarios=scenarios,
                seed=7,
                out=Path(tmp) / f"w{workers}",
                workers=workers,
                progress=False,
            )
            dt = time.perf_counter() - t0
            out[workers] = {
                "seconds": round(dt, 3),
                "samples": m["samples"],
                "samples_per_s": round(m["samples"] / dt),
            }
            print(json.dumps({"workers": workers, **out[workers]}), flush=True)
    assert out[1]["samples"] == out[2]["samples"]
    return {
        "size": size,
        "scenarios": scenarios,
        "one_worker": out[1],
        "two_workers": out[2],
        "speedup": round(out[1]["seconds"] / out[2]["seconds"], 2),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=8)
    ap.add_argument("--sizes", default="30,512,1024")
    ap.add_argument("--k-expl", type=float, default=4.25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--worker-scenarios", type=int, default=4096)
    ap.add_argument("--worker-size", type=int, default=64)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = search_rows(sizes, args.queries, args.k_expl, args.seed)
    workers = worker_rows(args.worker_scenarios, args.worker_size, args.k_expl)
    import torch

    meta = {
        "command": "python benchmarks/bench_scaling.py " + " ".join(argv or sys.argv[1:]),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling.json").write_text(
        json.dumps({"meta": meta, "rows": rows, "workers": workers}, indent=2) + "\n"
    )
    cols = list(rows[0])
    lines = [f"Command: `{meta['command']}` ({meta['date']}, {meta['cpus']} CPUs, torch {meta['torch']})", ""]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for r in rows:
        lines.append(
            "| " + " | ".join(f"{r[c]:,}" if isinstance(r[c], int) else str(r[c]) for c in cols) + " |"
        )
    base = rows[0]
    lines += ["", "Growth against the smallest size (per unit of work, so 1.0 is perfect scaling):", ""]
    lines.append("| size | A* ns/expansion | PHS samples/s | field-cnn labels/s |")
    lines.append("|---|---|---|---|")
    for r in rows:
        lines.append(
            f"| {r['size']} | {r['astar_ns_per_expansion'] / base['astar_ns_per_expansion']:.2f}x "
            f"| {r['phs_samples_per_s'] / base['phs_samples_per_s']:.2f}x "
            f"| {r['field_train_labels_per_s'] / base['field_train_labels_per_s']:.2f}x |"
        )
    w = workers
    lines += [
        "",
        f"Dataset generation, {w['scenarios']} scenarios of {w['size']}x{w['size']}, backward PHS: "
        f"one worker {w['one_worker']['samples_per_s']:,} samples/s ({w['one_worker']['seconds']} s), "
        f"two workers {w['two_workers']['samples_per_s']:,} samples/s ({w['two_workers']['seconds']} s): "
        f"**{w['speedup']}x** (identical datasets, {w['one_worker']['samples']:,} samples).",
    ]
    (out / "scaling.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

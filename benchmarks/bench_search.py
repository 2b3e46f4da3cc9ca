"""Search throughput on the shared MovingAI maps, side by side with the compiled grid planners.

For each map the same 4-connected (or 8-connected octile, ``--connectivity 8``) queries (``--queries``
spread over the map's ``.scen`` file, plus as many random connected free-cell pairs) run through

* learnheur's A*, one query per call (``learnheur.astar``, compiled engine, ``h_adm``);
* learnheur's batch API, all queries of the map in one call (``learnheur.astar_many``, the
  queries given as arrays: ``base.queries(starts, goals)``, made before timing), on one thread and,
  as ``batch_threads``, split over ``--threads`` threads (0: not run);
* ``nano-astar`` and ``pyastar2d`` (``pip install -e ".[bench]"``), given a prepared grid;
* ``networkx.astar_path_length`` (graph built beforehand, not timed) and learnheur's Python engine,
  on the ``.scen`` queries only (they are slow);

checking every cost against an exact breadth-first search (4-connected) or the ``.scen`` optimum
(8-connected) and every peer's cost against learnheur's. Each planner runs its queries in a loop of
its own, the loops alternating for ``--repeat`` rounds; a query's time is its fastest round, so a
noisy neighbour on a shared machine slows a round, not the ratio. (An earlier version interleaved the
planners query by query, behind the Python engine and networkx, which slows every planner:
``benchmarks/bench_interleaving.py``.) Reported per map: totals, the median time per query, and
the fixed cost of one call (a query whose goal neighbours its start). Backward PHS throughput is
timed on the ``.scen`` queries with both engines.

Usage::

    python benchmarks/bench_search.py [--queries 32] [--connectivity 4] [--out benchmarks/results]

Writes ``search.json``/``search.md`` (``search8.*`` for 8-connected) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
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
    "cities/Berlin_0_256.map",
    "random/random512-25-0.map",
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


def planners(grid, eight, occ):
    """name -> function(problem) -> cost, for the one-query-per-call planners available here."""
    out = {"learnheur": lambda p: learnheur.astar(grid, p, engine="compiled").cost}
    try:
        import nano_astar

        u8 = occ.astype(np.uint8)
        hname = "octile" if eight else "manhattan"
        out["nano_astar"] = lambda p: float(
            nano_astar.astar(u8, p.start, p.goal, heuristic=hname, diagonal=eight)[1]
        )
    except ImportError:
        pass
    if not eight:  # pyastar2d's diagonal move model is not MovingAI's: 4-connected only
        try:
            import pyastar2d

            weights = np.where(occ, np.inf, 1.0).astype(np.float32)
            out["pyastar2d"] = lambda p: float(
                len(pyastar2d.astar_path(weights, p.start, p.goal, allow_diagonal=False)) - 1
            )
        except ImportError:
            pass
    return out


def scen_queries(grid, m, n):
    """``n`` of map ``m``'s ``.scen`` queries, evenly spaced over the file, and their optimal lengths."""
    problems = grid.problems_from_scen(DATA / SCEN[m], DATA / m)
    reference = [q.optimal_length for q in load_movingai_scen(DATA / SCEN[m])]
    pick = np.linspace(0, len(problems) - 1, n).round().astype(int)
    return [problems[i] for i in pick], [reference[i] for i in pick]


def random_queries(grid, base, n, seed):
    """``n`` random pairs of free cells in one connected component of ``base``'s map."""
    rng = np.random.default_rng(seed)
    occ = base.context["occupancy"]
    free = np.argwhere(~occ)
    out = []
    while len(out) < n:
        a, b = (tuple(int(x) for x in free[i]) for i in rng.integers(len(free), size=2))
        if a != b and grid.connected(base, a, b):
            out.append(base.with_endpoints(a, b))
    return out


def timed_rounds(fns, problems, repeat):
    """Per planner: per-query fastest time over ``repeat`` rounds (planners alternate each round), and
    the total of one batch call per round, after one untimed call (``fns["batch"]`` takes the whole
    list)."""
    best = {k: np.full(len(problems), np.inf) for k in fns}
    answers = {}
    perf = time.perf_counter
    for r in range(repeat):
        order = list(fns) if r % 2 == 0 else list(fns)[::-1]
        for k in order:
            fn = fns[k]
            if k.startswith("batch"):
                # one untimed call first: the single-query loops run each query right after the
                # same planner's previous one (warm code and data), so the batch call gets the same
                res = fn(problems)
                t0 = perf()
                res = fn(problems)
                dt = perf() - t0
                best[k] = np.minimum(best[k], np.full(len(problems), dt / len(problems)))
                answers[k] = list(res.cost)
                continue
            got = []
            for i, p in enumerate(problems):
                t0 = perf()
                c = fn(p)
                dt = perf() - t0
                if dt < best[k][i]:
                    best[k][i] = dt
                got.append(c)
            answers[k] = got
    return best, answers


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=32, help=".scen queries per map (and as many random ones)")
    ap.add_argument("--repeat", type=int, default=5, help="rounds; each query's time is its fastest round")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    ap.add_argument("--k-expl", type=float, default=4.25)
    ap.add_argument("--connectivity", type=int, choices=[4, 8], default=4)
    ap.add_argument("--maps", help="comma-separated subset (paths under movingai/)")
    ap.add_argument("--threads", type=int, default=2, help="threads of the batch_threads column (0: none)")
    args = ap.parse_args(argv)
    if not DATA.exists():
        sys.exit(f"shared data not found at {DATA}")
    eight = args.connectivity == 8
    grid = learnheur.make("GridWorld-v0", connectivity=args.connectivity)
    rows = []
    for m in args.maps.split(",") if args.maps else MAPS:
        scen_problems, reference = scen_queries(grid, m, args.queries)
        base = scen_problems[0]
        occ = base.context["occupancy"]
        problems = scen_problems + random_queries(grid, base, args.queries, seed=len(rows))
        fns = planners(grid, eight, occ)
        # the batch columns take the queries as arrays (base.queries(starts, goals)), made before
        # timing as a user holding them would: every list timed below has its Queries here
        a = base.start
        nb = next(s for s, _ in grid.successors(base, a))
        tiny = [base.with_endpoints(a, nb)] * 200
        as_queries = {
            id(ps): base.queries([p.start for p in ps], [p.goal for p in ps]) for ps in (problems, tiny)
        }
        fns["batch"] = lambda ps, q=as_queries: learnheur.astar_many(grid, q[id(ps)])
        if args.threads:
            fns["batch_threads"] = lambda ps, q=as_queries: learnheur.astar_many(grid, q[id(ps)], threads=args.threads)
        # JIT, graph and workspace warm-up, not timed
        learnheur.astar(grid, base, engine="compiled")
        learnheur.astar_many(grid, problems[:2])
        learnheur.astar_many(grid, as_queries[id(problems)][:2])
        if args.threads:
            learnheur.astar_many(grid, problems, threads=args.threads)  # the threads' workspaces
        best, answers = timed_rounds(fns, problems, args.repeat)
        # every answer checked: learnheur's costs exact, every peer's equal to them
        ours = np.array(answers["learnheur"])
        if eight:
            exact = np.array(
                reference
                + [learnheur.astar(grid, p, engine="python").cost for p in problems[len(reference) :]]
            )
            assert np.allclose(ours[: len(reference)], exact[: len(reference)], rtol=1e-5, atol=1e-3), m
            assert np.allclose(ours[len(reference) :], exact[len(reference) :], rtol=0, atol=1e-9), m
        else:
            exact = np.array([bfs(occ, p.start)[p.goal] for p in problems], dtype=float)
            assert np.array_equal(ours, exact), m
        for k, got in answers.items():
            assert np.allclose(got, ours, rtol=0, atol=1e-6), (m, k)
        expansions = learnheur.astar_many(grid, problems).expanded
        # the fixed cost of one call: a query whose goal is next to its start (tiny, made above)
        tiny_best, _ = timed_rounds({k: v for k, v in fns.items()}, tiny, args.repeat)
        row = {
            "map": m,
            "shape": list(occ.shape),
            "queries": len(problems),
            "costs_checked": len(problems),
            "expansions_per_query_mean": float(expansions.mean()),
        }
        for k in fns:
            row[f"{k}_total_ms"] = round(1e3 * float(best[k].sum()), 3)
            row[f"{k}_median_us"] = round(1e6 * float(np.median(best[k])), 2)
            row[f"{k}_call_us"] = round(1e6 * float(np.median(tiny_best[k])), 2)
        for peer in ("nano_astar", "pyastar2d"):
            if peer in fns:
                row[f"over_{peer}_total"] = round(row["learnheur_total_ms"] / row[f"{peer}_total_ms"], 3)
                row[f"over_{peer}_median"] = round(row["learnheur_median_us"] / row[f"{peer}_median_us"], 3)
                for b in [k for k in fns if k.startswith("batch")]:
                    row[f"{b}_over_{peer}_total"] = round(row[f"{b}_total_ms"] / row[f"{peer}_total_ms"], 3)
                    # the wording: the batch's time per query against the peer's median query
                    per_query_us = 1e3 * row[f"{b}_total_ms"] / len(problems)
                    row[f"{b}_over_{peer}_median"] = round(per_query_us / row[f"{peer}_median_us"], 3)
        row.update(slow_peers(grid, eight, scen_problems, args.k_expl))
        rows.append(row)
        print(json.dumps(row), flush=True)
    write(args, argv, eight, rows)


def slow_peers(grid, eight, problems, k_expl):
    """networkx and the Python engine on the .scen queries (equal answers asserted), and PHS throughput."""
    occ = problems[0].context["occupancy"]
    graph = nx_graph8(occ) if eight else nx_graph(occ)
    t = dict.fromkeys(["python", "compiled", "networkx", "phs_python", "phs_compiled"], 0.0)
    expansions = samples = 0
    for p in problems:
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
        assert res.expanded == fast.expanded and res.path == fast.path and abs(nx_cost - res.cost) < 1e-6
        expansions += res.expanded
        for eng in ("python", "compiled"):
            t4 = time.perf_counter()
            x = BackwardPHS(k_expl).explore(grid, p) if eng == "compiled" else _phs_python(grid, p, k_expl)
            t[f"phs_{eng}"] += time.perf_counter() - t4
        samples += len(x)
    return {
        "scen_expansions": expansions,
        "python_us_per_expansion": round(1e6 * t["python"] / expansions, 3),
        "compiled_vs_python": round(t["python"] / t["compiled"], 1),
        "compiled_vs_networkx": round(t["networkx"] / t["compiled"], 1),
        "phs_samples_per_s_python": round(samples / t["phs_python"]),
        "phs_samples_per_s_compiled": round(samples / t["phs_compiled"]),
    }


def write(args, argv, eight, rows):
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "command": "python benchmarks/bench_search.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "learnheur": learnheur.__version__,
        "networkx": nx.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    stem = "search8" if eight else "search"
    (out / f"{stem}.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    peers = [k for k in ("nano_astar", "pyastar2d") if f"{k}_total_ms" in rows[0]]
    batches = [b for b in ("batch", "batch_threads") if f"{b}_total_ms" in rows[0]]
    cols = ["map", "queries", "expansions_per_query_mean", "learnheur_total_ms"] + [f"{b}_total_ms" for b in batches]
    cols += [f"{k}_total_ms" for k in peers]
    cols += ["learnheur_median_us"] + [f"{b}_median_us" for b in batches] + [f"{k}_median_us" for k in peers]
    cols += ["learnheur_call_us"] + [f"{b}_call_us" for b in batches] + [f"{k}_call_us" for k in peers]
    cols += [
        c
        for k in peers
        for c in [f"over_{k}_total", f"over_{k}_median"]
        + [f"{b}_over_{k}_{w}" for b in batches for w in ("total", "median")]
    ]
    cols += ["compiled_vs_python", "compiled_vs_networkx", "phs_samples_per_s_compiled"]
    lines = [
        f"Command: `{meta['command']}` ({meta['date']}, Python {meta['python']}, networkx {meta['networkx']})",
        "",
    ]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for r in rows:
        lines.append(
            "| "
            + " | ".join(
                f"{r[c]:,.1f}" if isinstance(r.get(c), float) and c.endswith("mean") else str(r.get(c, "-"))
                for c in cols
            )
            + " |"
        )
    tot = {k: sum(r[f"{k}_total_ms"] for r in rows) for k in ["learnheur", *batches, *peers]}
    lines += ["", "Totals over all maps (ms): " + ", ".join(f"{k} {v:.1f}" for k, v in tot.items()) + "."]
    for k in peers:
        lines.append(
            f"learnheur / {k}: total {tot['learnheur'] / tot[k]:.2f}, "
            + ", ".join(f"{b} {tot[b] / tot[k]:.2f}" for b in batches)
            + "; "
            f"median over maps of the per-map median-query ratio {statistics.median(r[f'over_{k}_median'] for r in rows):.2f}."
        )
    lines.append(
        "Columns: *_total_ms = sum over the map's queries of each query's fastest round; *_median_us = the "
        "median query; *_call_us = a one-step query (the fixed cost of a call); batch = astar_many, all "
        "queries of the map in one call, given as arrays (base.queries(starts, goals)) (its per-query time is the call over the queries; batch_over_*_median "
        "compares that with the peer's median query); batch_threads = the same split over "
        f"{args.threads} threads (this machine has {os.cpu_count()} cores)."
    )
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

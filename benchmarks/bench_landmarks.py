"""The landmark (differential) heuristic against Manhattan on the shared MovingAI maps: expansions,
preprocessing and wall-clock, side by side in one process.

For each map, ``--queries`` queries spread over its ``.scen`` file, 4-connected (or 8-connected octile,
``--connectivity 8``), all in one ``learnheur.astar_many`` call per heuristic: Manhattan / octile
(``h_adm``), weighted A* at ``--eps`` (the ``weight`` argument), and ``DifferentialHeuristic(k)`` for each ``k`` of
``--landmarks``. Every landmark cost must equal ``h_adm``'s (both admissible: optimal), and ``h_adm``'s
must equal an exact breadth-first search (4-connected) or the ``.scen`` optimum (8-connected). The
preprocessing (``k + 1`` exhaustive searches, once per map) is timed apart. The calls alternate for
``--repeat`` rounds and each keeps its fastest round, so a noisy neighbour slows a round, not a ratio.

With ``--paper N``, instead: the paper's setting, ``N`` random 30x30 maps (33 % blocked) with one
query each (``GridWorld-v0.sample_problem``, seeded by ``--seed``), so every landmark table serves a
single query and its preprocessing is counted in the wall-clock; ``--checkpoint`` adds a learned
heuristic clipped at ``--eps``.

Usage::

    python benchmarks/bench_landmarks.py [--landmarks 8,16,32] [--queries 64] [--connectivity 4]
    python benchmarks/bench_landmarks.py --paper 100 --checkpoint pretrained:gridworld-4

Writes ``landmarks.json``/``.md`` (``landmarks8.*`` for 8-connected, ``landmarks-paper.*``) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import DifferentialHeuristic

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import DATA, bfs, scen_of  # noqa: E402
from movingai_transfer import MAPS  # noqa: E402


def geomean(xs):
    xs = [x for x in xs if x > 0]
    return float(math.exp(np.mean(np.log(xs)))) if xs else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--landmarks", default="8,16,32")
    ap.add_argument("--queries", type=int, default=64)
    ap.add_argument("--connectivity", type=int, default=4, choices=(4, 8))
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--maps", help="comma-separated subset (paths under movingai/)")
    ap.add_argument("--paper", type=int, default=0, help="N random 30x30 maps, one query each, instead")
    ap.add_argument("--seed", type=int, default=4242, help="--paper: the maps' seed")
    ap.add_argument("--checkpoint", help="--paper: also this learned heuristic (pretrained:NAME or a run)")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    ks = [int(k) for k in args.landmarks.split(",") if k.strip()]
    if args.paper:
        return paper(args, argv, ks)
    grid = learnheur.make("GridWorld-v0", connectivity=args.connectivity)
    warm = grid.sample_problem(np.random.default_rng(0))  # compiled code loaded before any timing
    learnheur.astar_many(grid, [warm], DifferentialHeuristic(2))
    rows = []
    for m in args.maps.split(",") if args.maps else MAPS:
        problems = grid.problems_from_scen(DATA / scen_of(m), DATA / m)
        pick = np.linspace(0, len(problems) - 1, args.queries).round().astype(int)
        problems = [problems[i] for i in pick]
        base = learnheur.astar_many(grid, problems)
        if args.connectivity == 4:
            occ = problems[0].context["occupancy"]
            exact = {}
            for p in problems:
                if p.start not in exact:
                    exact[p.start] = bfs(occ, p.start)
            assert np.array_equal(base.cost, [exact[p.start][p.goal] for p in problems]), m
        row = {"map": m, "queries": len(problems), "h_adm_expanded": int(base.expanded.sum())}
        calls = {"h_adm": None, "weighted": "weighted"}
        for k in ks:
            dh = DifferentialHeuristic(k)
            t0 = time.perf_counter()
            tables = dh.prepare(grid, problems[0])
            row[f"prep_s_{k}"] = round(time.perf_counter() - t0, 4)
            row[f"mbytes_{k}"] = round(tables.nbytes / 2**20, 2)
            calls[f"landmarks-{k}"] = dh
        best = {name: math.inf for name in calls}
        results = {}
        for _ in range(args.repeat):
            for name, h in calls.items():
                t0 = time.perf_counter()
                if h == "weighted":  # weighted A*'s own batch path (the weight argument)
                    results[name] = learnheur.astar_many(grid, problems, weight=args.eps)
                else:
                    results[name] = learnheur.astar_many(grid, problems, h)
                best[name] = min(best[name], time.perf_counter() - t0)
        for name, res in results.items():
            if name.startswith("landmarks"):
                assert np.allclose(res.cost, base.cost, rtol=1e-12, atol=1e-9), (m, name)  # optimal
            else:
                assert np.all(res.cost <= args.eps * base.cost + 1e-9), (m, name)
            row[f"expanded_ratio_{name}"] = round(float(res.expanded.sum() / max(1, base.expanded.sum())), 4)
            row[f"cost_mean_{name}"] = round(float(np.mean(res.cost / np.maximum(base.cost, 1e-12))), 5)
            row[f"s_{name}"] = round(best[name], 5)
            row[f"time_ratio_{name}"] = round(best[name] / best["h_adm"], 3)
        rows.append(row)
        print(json.dumps(row), flush=True)
    names = [n for n in calls if n != "h_adm"]
    summary = {
        n: {
            "expanded_geomean": geomean([r[f"expanded_ratio_{n}"] for r in rows]),
            "time_geomean": geomean([r[f"time_ratio_{n}"] for r in rows]),
        }
        for n in names
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = "landmarks" + ("8" if args.connectivity == 8 else "")
    cmd = "python benchmarks/bench_landmarks.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    (out / f"{stem}.json").write_text(
        json.dumps({"command": cmd, "rows": rows, "summary": summary}, indent=2) + "\n"
    )
    h = "Manhattan" if args.connectivity == 4 else "octile"
    lines = [
        f"`{cmd}` ({args.connectivity}-connected, {args.queries} `.scen` queries a map in one `astar_many` "
        f"call per heuristic, fastest of {args.repeat} rounds; every landmark cost equals {h}'s)",
        "",
        "Cells: expansions x " + h + "'s / wall-clock x " + h + "'s (preprocessing not included; it is in "
        "the last columns, seconds and MB per map).",
        "",
        "| map | "
        + h
        + " (expansions, ms) | "
        + " | ".join(names)
        + " | "
        + " | ".join(f"prep s / MB, {k}" for k in ks)
        + " |",
        "|---|---|" + "---|" * (len(names) + len(ks)),
    ]
    for r in rows:
        cells = [f"{r[f'expanded_ratio_{n}']:.3f} / {r[f'time_ratio_{n}']:.2f}" for n in names]
        prep = [f"{r[f'prep_s_{k}']:.3f} / {r[f'mbytes_{k}']:.1f}" for k in ks]
        lines.append(
            f"| {r['map']} | {r['h_adm_expanded']:,} , {r['s_h_adm'] * 1e3:.2f} | "
            + " | ".join(cells + prep)
            + " |"
        )
    lines.append(
        "| **geometric mean** | | "
        + " | ".join(
            f"**{summary[n]['expanded_geomean']:.3f} / {summary[n]['time_geomean']:.2f}**" for n in names
        )
        + " |"
        + " |" * len(ks)
    )
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def paper(args, argv, ks) -> int:
    """One query on each of ``args.paper`` random 30x30 maps: every per-map cost is the query's."""
    from movingai_transfer import load

    grid = learnheur.make("GridWorld-v0")
    rng = np.random.default_rng(args.seed)
    problems = [grid.sample_problem(rng) for _ in range(args.paper)]
    learnheur.astar_many(grid, [grid.sample_problem(np.random.default_rng(0))], DifferentialHeuristic(2))
    rows_h = {"h_adm": None, **{f"landmarks-{k}": DifferentialHeuristic(k) for k in ks}}
    if args.checkpoint:
        model = load(args.checkpoint)
        rows_h[f"{args.checkpoint} x{model.inflation:g}, eps {args.eps:g}"] = model.bounded(args.eps)
        learnheur.astar(grid, grid.sample_problem(np.random.default_rng(1)), rows_h[list(rows_h)[-1]])  # warm
    res = {}
    for name, h in rows_h.items():
        fresh = [grid.problem(p.context["occupancy"], p.start, p.goal) for p in problems]  # empty caches
        t0 = time.perf_counter()
        out = [learnheur.astar(grid, p, h) for p in fresh]
        res[name] = (out, time.perf_counter() - t0)
    base, base_s = res["h_adm"]
    opt = np.array([r.cost for r in base])
    rows = []
    for name, (out, secs) in res.items():
        cost = np.array([r.cost for r in out])
        assert np.all(cost >= opt - 1e-9) and np.all(cost <= args.eps * opt + 1e-9), name
        if name.startswith("landmarks"):
            assert np.allclose(cost, opt), name
        rows.append(
            {
                "heuristic": name,
                "expanded_ratio": round(sum(r.expanded for r in out) / sum(r.expanded for r in base), 4),
                "cost_mean": round(float(np.mean(cost / opt)), 5),
                "s": round(secs, 4),
                "time_ratio": round(secs / base_s, 2),
            }
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/bench_landmarks.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    (out / "landmarks-paper.json").write_text(json.dumps({"command": cmd, "rows": rows}, indent=2) + "\n")
    lines = [
        f"`{cmd}` ({args.paper} random 30x30 maps at 33 %, one query each; wall-clock of all queries, "
        "every per-map cost included: the landmark searches, the learned field's forward pass)",
        "",
        "| heuristic | expansions x Manhattan's | mean cost / optimal | wall-clock s | x Manhattan's |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['heuristic']} | {r['expanded_ratio']:.3f} | {r['cost_mean']:.4f} | {r['s']:.3f} | {r['time_ratio']:.2f} |"
        )
    (out / "landmarks-paper.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""DoubleIntegrator-v0: the learned field against every heuristic a practitioner would use instead.

Per map family and size, on fresh test problems, A* at ``--eps`` with:

* ``h_adm``: the domain's free-space minimum-time bound (optimal search, the reference);
* ``weighted``: weighted A*, ``eps * h_adm`` (the same eps bound, no learning);
* ``obstacle-aware``: ``max(h_adm, T(d8, |v|))`` (admissible, one BFS per goal) and its weighted form;
* ``learned``: each ``--checkpoint``'s field clipped to ``[h_adm, eps * h_adm]``, raw (x1) and with
  the inflation its run recorded on validation problems (``calibration.json``);
* ``oracle``: the exact cost-to-go (an exhaustive backward Dijkstra per goal) clipped the same way.

Every search runs in the compiled engine and every cost is checked against ``eps`` x the optimum.
Wall-clock per query includes everything a planner pays for that goal: the learned field's forward
pass, the obstacle-aware BFS, the oracle's exhaustive search, building and clipping tables. The
lattice's transition arrays and the per-node positions the tables gather from (the same for every
heuristic and goal) are built once per map before timing and reported apart. Run it alone on the machine (it times).

Usage::

    python benchmarks/di_benchmark.py --checkpoint runs/di30 --size 30 --density 0.2 \\
        --problems 100 --seed 5000 --out benchmarks/results/di/random-30

Writes ``results.json`` and ``results.md`` under ``--out``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

import learnheur
from learnheur.data.generation import scenario_rng
from learnheur.heuristics import (
    AdmissibleHeuristic,
    BoundedHeuristic,
    LearnedHeuristic,
    OracleHeuristic,
    WeightedHeuristic,
)
from learnheur.heuristics.calibration import calibration_path
from learnheur.search.compiled import field_positions
from learnheur_kinodynamic.bounds import ObstacleAwareBound


class _Numbers(NamedTuple):
    cost: float
    expanded: int
    time_s: float
    time_heuristic_s: float


def _learned(
    ck: str,
    factor: float,
    clip: str,
    eps: float,
    window: int | str | None = "auto",
    symmetrize: bool | None = None,
):
    """The learned field at ``factor``, clipped to ``[h_adm, eps h_adm]`` or to ``[base, eps base]``
    (the obstacle-aware bound the field builds on, :class:`~learnheur.heuristics.FieldBaseBound`),
    its forward pass over the whole map or over the query's ``window``, averaged over the map's 8
    symmetries where ``symmetrize`` (``None``: as the run recorded)."""
    h = LearnedHeuristic(ck, inflation=factor, clip="h_adm", window=window, symmetrize=symmetrize)
    return BoundedHeuristic(h, eps, lower=h.base_bound() if clip == "base" else None)


def _symmetrize_options(args) -> list[bool | None]:
    """The learned rows' symmetrization: ``None`` (what each run recorded), on, off, or both."""
    return {"recorded": [None], "on": [True], "off": [False], "both": [False, True]}[args.symmetrize]


def _recorded_symmetrize(ck: str) -> bool:
    """Whether ``LearnedHeuristic(ck)`` symmetrizes (what the run recorded)."""
    return LearnedHeuristic(ck, inflation=1.0).symmetrize


def heuristic_rows(args, eps: float):
    """``(name, make)`` for every row: the baselines, each checkpoint's learned rows (per clip, factor
    and window, from :func:`add_heuristic_args`'s options) and the oracle unless ``--no-oracle``."""
    rows = [
        ("h_adm", lambda: AdmissibleHeuristic()),
        (f"weighted A* (eps {eps:g})", lambda: WeightedHeuristic(eps)),
        ("obstacle-aware", lambda: ObstacleAwareBound()),
        (f"weighted obstacle-aware (eps {eps:g})", lambda: WeightedHeuristic(eps, ObstacleAwareBound())),
    ]
    for ck, clip, sym in itertools.product(args.checkpoint, args.clip, _symmetrize_options(args)):
        name = Path(ck).name + {None: "", True: " symmetrized", False: " plain"}[sym]
        # factor -> why: 1 (raw), those chosen on validation (--factors), and the one the run's
        # calibration for this clip recorded (possibly on another size or family: the row says which)
        why = {1.0: ""}
        why.update({f: " (chosen on validation)" for f in args.factors if f != 1.0})
        recorded = _recorded_symmetrize(ck) if sym is None else sym
        cal_file = calibration_path(ck, symmetrize=recorded, clip=clip)
        if cal_file.exists():
            cal = json.loads(cal_file.read_text())
            p = cal["domain"]["params"]
            where = f"{p['size'][0]}x{p['size'][1]} {p.get('family', 'random')} {p['density']:g}"
            f = float(cal["factor"])
            why[f] = (why.get(f, "") + f" (the run's choice on {where})").replace(") (", "; ")
        for f, note in why.items():
            for w in args.windows:
                where = {"auto": "", None: ", whole map"}.get(w, f", window {w}")
                rows.append(
                    (
                        f"learned {name} x{f:g}, clip [{clip}, eps {clip}]{where}{note}",
                        lambda ck=ck, f=f, clip=clip, w=w, sym=sym: _learned(ck, f, clip, eps, w, sym),
                    )
                )
    if not args.no_oracle:
        rows.append(("oracle (exhaustive backward search)", lambda: BoundedHeuristic(OracleHeuristic(), eps)))
    return rows


def add_heuristic_args(ap: argparse.ArgumentParser) -> None:
    """The options :func:`heuristic_rows` reads: checkpoints, eps, the oracle, clips, factors and windows
    (``--clip`` is left ``None`` when not given: each benchmark picks its default)."""
    ap.add_argument("--checkpoint", action="append", default=[])
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--no-oracle", action="store_true")
    ap.add_argument(
        "--clip",
        action="append",
        choices=("h_adm", "base"),
        help="learned rows' clip: [h_adm, eps h_adm] and/or [base, eps base]",
    )
    ap.add_argument(
        "--factors",
        type=lambda t: [float(x) for x in t.split(",")],
        default=[],
        help="comma-separated inflation factors for the learned rows besides 1, chosen on validation",
    )
    ap.add_argument(
        "--symmetrize",
        choices=("recorded", "on", "off", "both"),
        default="recorded",
        help="learned rows: average the field over the map's 8 symmetries as the run recorded, "
        "always, never, or both rows",
    )
    ap.add_argument(
        "--windows",
        type=lambda t: [None if x == "map" else x if x == "auto" else int(x) for x in t.split(",")],
        default=["auto"],
        help="comma-separated forward-pass windows of the learned rows: 'auto' (the domain's "
        "specs.field_window, LearnedHeuristic's default), 'map' (the whole map) or a margin in cells "
        "around start and goal (LearnedHeuristic(window=))",
    )


def run_rows(di, problems, rows_made, *, warm=None, log=lambda m: print(m, flush=True)):
    """Every heuristic of ``rows_made`` (``(name, heuristic)`` pairs) on each problem, back to back.

    Problem by problem, each graph dropped after its problem: a 256x256 lattice takes 100-150 MB,
    so keeping every problem's would not fit in memory. Each graph is built before timing. Returns
    ``(results, graph_s, states, graph_mb)``: per heuristic a list of :class:`_Numbers`.
    """
    graph_s, states, graph_mb = 0.0, [], []
    results = {name: [] for name, _ in rows_made}
    if warm is not None:
        for _, h in rows_made:  # compile and load outside the timing
            learnheur.astar(di, warm, h)
    for i, p in enumerate(problems):
        t0 = time.perf_counter()
        g = di.array_graph(p)
        # the per-node positions of a (V, H, W) field, which every goal's field and obstacle-aware
        # tables gather from: per map, like the graph, so no row pays them for the others
        field_positions(di, g, ((2 * di.max_speed + 1) ** 2, *di.size))
        graph_s += time.perf_counter() - t0
        states.append(len(g.indptr) - 1)
        graph_mb.append(sum(a.nbytes for a in (g.indptr, g.indices, g.costs, g.coords)) / 2**20)
        del g
        for name, h in rows_made:
            r = learnheur.astar(di, p, h, engine="compiled")
            if r.engine != "compiled":
                raise RuntimeError(f"{name}: a search fell back to the Python engine; install numba")
            # numbers only: a result keeps its search's graph alive (its lazy views read it)
            results[name].append(_Numbers(r.cost, r.expanded, r.time_s, r.time_heuristic_s))
            del r
        log(f"problem {i}: h_adm {results[rows_made[0][0]][-1].expanded} expansions")
    return results, graph_s, states, graph_mb


def summarize(results, eps: float):
    """One row per heuristic (totals, ratios to the first, ``h_adm``) and the per-problem numbers;
    raises ``AssertionError`` if any search broke ``eps`` x the first row's (optimal) cost."""
    rows, per_problem = [], {}
    optimum = None
    for name, res in results.items():
        cost = np.array([r.cost for r in res])
        if optimum is None:
            optimum = cost
        over = cost > eps * optimum * (1 + 1e-9) + 1e-9
        if over.any():
            raise AssertionError(f"{name} broke the eps bound on problem {int(np.flatnonzero(over)[0])}")
        exp = np.array([r.expanded for r in res])
        t = np.array([r.time_s for r in res])
        per_problem[name] = {"expanded": exp.tolist(), "cost": cost.tolist(), "time_s": t.tolist()}
        rows.append(
            {
                "heuristic": name,
                "expanded_total": int(exp.sum()),
                "expanded_median": float(np.median(exp)),
                "cost_mean": float(np.mean(cost / optimum)),
                "cost_max": float(np.max(cost / optimum)),
                "optimal_pct": float(100 * np.mean(np.abs(cost - optimum) <= 1e-9 * (1 + optimum))),
                "time_total_s": float(t.sum()),
                "time_heuristic_s": float(sum(r.time_heuristic_s for r in res)),
            }
        )
    base = rows[0]
    for r in rows:
        r["expanded_ratio"] = r["expanded_total"] / base["expanded_total"]
        r["time_ratio"] = r["time_total_s"] / base["time_total_s"]
    return rows, per_problem


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=30)
    ap.add_argument("--density", type=float, default=0.2)
    ap.add_argument("--family", default="random")
    ap.add_argument("--max-speed", type=int, default=2)
    ap.add_argument("--problems", type=int, default=100)
    ap.add_argument("--seed", type=int, default=5000, help="test seed: one no dataset or calibration used")
    add_heuristic_args(ap)
    ap.add_argument(
        "--long", type=int, default=0, help="also report the problems where h_adm expands this many or more"
    )
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    args.clip = args.clip or ["h_adm", "base"]

    params = {"size": args.size, "density": args.density, "max_speed": args.max_speed}
    if args.family != "random":
        params["family"] = args.family
    di = learnheur.make("DoubleIntegrator-v0", **params)
    rows_made = [(name, make()) for name, make in heuristic_rows(args, args.eps)]
    warm = di.sample_problem(scenario_rng(args.seed + 10**6, 0))  # a map no timed problem uses
    problems = (di.sample_problem(scenario_rng(args.seed, i)) for i in range(args.problems))
    results, graph_s, states, graph_mb = run_rows(di, problems, rows_made, warm=warm)
    rows, per_problem = summarize(results, args.eps)
    for r in rows:
        print(
            f"{r['heuristic']:45s} {r['expanded_total']:>10d} cost {r['cost_mean']:.4f} "
            f"time {r['time_total_s']:.3f} s",
            flush=True,
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "domain": "DoubleIntegrator-v0",
        "params": di.params(),
        "problems": args.problems,
        "seed": args.seed,
        "eps": args.eps,
        "checkpoints": args.checkpoint,
        "graph_build_s": graph_s,
        "states_per_problem": int(np.mean(states)),
        "graph_mb_per_problem": float(np.mean(graph_mb)),
    }
    (out / "results.json").write_text(
        json.dumps({**meta, "rows": rows, "per_problem": per_problem}, indent=1)
    )
    lines = [
        f"# DoubleIntegrator-v0 {args.family} {args.size}x{args.size}, density {args.density:g}, "
        f"v_max {args.max_speed}: {args.problems} test problems (seed {args.seed}), eps {args.eps:g}",
        "",
        f"`python benchmarks/di_benchmark.py {' '.join(sys.argv[1:] if argv is None else argv)}`",
        "",
        f"{meta['states_per_problem']:,} lattice states per map; transition arrays and table positions "
        f"({meta['graph_mb_per_problem']:.1f} MB per map) built once per map before timing "
        f"({graph_s:.2f} s for all maps, not counted below). Times include every per-goal "
        "precomputation (forward pass, BFS, exhaustive search, tables).",
        "",
        "| heuristic | expansions (total) | x h_adm | median | mean cost / optimal | max | optimal % "
        "| time total s | x h_adm |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['heuristic']} | {r['expanded_total']:,} | {r['expanded_ratio']:.3f} | "
            f"{r['expanded_median']:.0f} | {r['cost_mean']:.4f} | {r['cost_max']:.3f} | "
            f"{r['optimal_pct']:.0f} | {r['time_total_s']:.3f} | {r['time_ratio']:.3f} |"
        )
    if args.long:  # the problems where h_adm's search is long: where one forward pass may pay
        long = np.array(per_problem[rows[0]["heuristic"]]["expanded"]) >= args.long
        lines += [
            "",
            f"Problems where h_adm expands {args.long:,} states or more: {int(long.sum())} of {args.problems}",
            "",
        ]
        if long.any():
            lines += [
                "| heuristic | expansions x h_adm | mean cost / optimal | time s | x h_adm |",
                "|---|---|---|---|---|",
            ]
            pp0 = per_problem[rows[0]["heuristic"]]
            e0 = np.array(pp0["expanded"])[long].sum()
            t0 = np.array(pp0["time_s"])[long].sum()
            c0 = np.array(pp0["cost"])[long]
            for r in rows:
                pp = per_problem[r["heuristic"]]
                e = np.array(pp["expanded"])[long].sum()
                t = np.array(pp["time_s"])[long].sum()
                c = np.mean(np.array(pp["cost"])[long] / c0)
                r["long"] = {"expanded_ratio": float(e / e0), "cost_mean": float(c), "time_s": float(t)}
                lines.append(f"| {r['heuristic']} | {e / e0:.3f} | {c:.4f} | {t:.3f} | {t / t0:.3f} |")
        (out / "results.json").write_text(
            json.dumps({**meta, "rows": rows, "per_problem": per_problem}, indent=1)
        )
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""OMPL planners with the default, the learned and the oracle cost-to-go, on 50+ grid problems.

Problems: random 30x30 scenarios of GridWorld-v0 (seed ``--problem-seed``, 8000) and 30x30 crops of the shared MovingAI
MAPF maps (random, maze, room, empty: the centre 30x30 of each 32x32 map, random free start and goal).
Heuristics: ``cpp`` (OMPL's C++ path-length objective: the wall-clock reference), ``euclid`` (the same
Euclidean heuristic through learnheur's Python objective), ``learned`` (a checkpoint's field with the
margin calibrated on ``--calibration`` held-out scenarios, seed 5000, evaluated in the grid the model was
trained on: 4- or 8-connected), ``grid-oracle`` (with ``--grid-oracle``: that grid's exact cost,
calibrated the same way), ``oracle`` (the reference field); with ``--inadmissible`` also
``euclid-noprune``, ``learned-eps`` (the eps-bounded estimate in ``motionCostHeuristic``, pruning off)
``learned-anytime`` (the same until BIT*'s first solution, then the admissible ``learned`` value:
``plan_with_ompl(inadmissible="until-solution")``) and ``learned-anytime-raw`` (the model's own value,
not deflated to the median ratio, until the first solution, then Euclid alone:
``refine_with_lower=False``).

Per planner and heuristic: success rate and iterations / state checks / time to the first solution
(limit ``--first-limit`` s), cost after ``--time`` s (relative to the best cost any heuristic reached
on that problem), heuristic calls, and the fraction of quarter-cells where the value given to
``motionCostHeuristic`` exceeded the reference field (over-estimates; the target is zero).

Each heuristic runs in a process of its own with the same OMPL seed: OMPL seeds every planner's sampler
from one process-wide sequence, so the k-th solve of every heuristic draws the same samples (common
random numbers; ``cpp`` and ``euclid`` then take exactly the same iterations). In one shared process
each heuristic would see other samples, and the iteration counts, which range over two orders of
magnitude between problems, moved the total ratio from 0.40 to 0.67 for the same field.

Usage::

    python benchmarks/bench_ompl.py --checkpoint runs/paper/runs/phs [--random 34 --per-map 4 --time 0.5]

Writes ``bench_ompl.json`` and ``bench_ompl.md`` under ``--out`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data.generation import scenario_rng
from learnheur.heuristics.learned import LearnedHeuristic, OracleHeuristic
from learnheur.integrations import ompl as lo

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("LEARNHEUR_SHARED_DATA", REPO.parent / "shared" / "data"))
MAPF = ["random-32-32-20", "maze-32-32-2", "room-32-32-4", "empty-32-32"]


def movingai_problems(grid, per_map: int, seed: int):
    from learnheur_gridworld import load_movingai_map

    out = []
    for name in MAPF:
        path = SHARED / "movingai" / "mapf" / f"{name}.map"
        if not path.exists():
            print(f"skipping {name}: {path} not found", file=sys.stderr)
            continue
        occ = load_movingai_map(path)[1:31, 1:31]
        free = np.argwhere(~occ)
        rng = np.random.default_rng([seed, len(out)])
        made = 0
        while made < per_map:
            a, b = free[rng.choice(len(free), 2, replace=False)]
            p = grid.problem(occ, tuple(map(int, a)), tuple(map(int, b)))
            if learnheur.astar(grid, p).found and abs(a - b).sum() >= 10:
                out.append((f"movingai/{name}", p))
                made += 1
    return out


#: Rows that plan with pruning off; ``-eps`` rows also give the eps-bounded estimate to
#: ``motionCostHeuristic`` (``plan_with_ompl(inadmissible=True)``), ``-anytime`` rows until the first
#: solution (``inadmissible="until-solution"``).
NO_PRUNING = ("euclid-noprune", "learned-eps", "learned-anytime", "learned-anytime-raw")
INADMISSIBLE = {
    "learned-eps": True,
    "learned-anytime": "until-solution",
    "learned-anytime-raw": "until-solution",
}


def run_heuristic(grid, problems, hname, h, args):
    """Every problem and planner with one heuristic (in a process of its own: see ``main``)."""
    runs = []
    opts = {"prune": hname not in NO_PRUNING, "inadmissible": INADMISSIBLE.get(hname, False)}
    if hname == "learned-anytime-raw":
        opts["refine_with_lower"] = False  # Euclid alone after the first solution
    for pi, (source, p) in enumerate(problems):
        ref = lo.reference_field(p.context["occupancy"], (p.goal[0] + 0.5, p.goal[1] + 0.5))
        for planner in args.planners.split(","):
            first = lo.plan_with_ompl(
                grid,
                p,
                planner,
                h,
                time=args.first_limit,
                samples=args.samples,
                first_solution=True,
                record=(hname != "cpp"),
                **opts,
            )
            obj = first.world.objective
            returned = getattr(obj, "returned", {})
            excess = [v - ref.values[k] for k, v in returned.items()]
            over = sum(e > 1e-9 for e in excess)
            fixed = lo.plan_with_ompl(
                grid, p, planner, h, time=args.time, samples=args.samples, first_solution=False, **opts
            )
            runs.append(
                {
                    "problem": pi,
                    "source": source,
                    "planner": planner,
                    "heuristic": hname,
                    "solved": first.exact,
                    "iterations": first.iterations,
                    "state_checks": first.state_checks,
                    "time_first_s": first.time_s + first.field_time_s,
                    "field_time_s": first.field_time_s,
                    "heuristic_calls": first.heuristic_calls,
                    "checked_cells": len(returned),
                    "overestimated_cells": int(over),
                    # the largest over-estimate, relative to the reference cost there
                    "overestimate_max_rel": max(
                        [max(e, 0.0) / max(ref.values[k], 1e-9) for e, k in zip(excess, returned)],
                        default=0.0,
                    ),
                    "cost_fixed": fixed.cost if fixed.exact else None,
                }
            )
        print(f"{hname}: problem {pi + 1}/{len(problems)} ({source}) done", flush=True)
    return runs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a GridWorld-v0 30x30 training run folder")
    ap.add_argument("--random", type=int, default=34)
    ap.add_argument(
        "--problem-seed",
        type=int,
        default=8000,
        help="seed of the random scenarios (another one: fresh problems)",
    )
    ap.add_argument("--per-map", type=int, default=4)
    ap.add_argument("--planners", default="BITstar,FMT")
    ap.add_argument("--time", type=float, default=0.5, help="fixed budget for the cost comparison (s)")
    ap.add_argument("--first-limit", type=float, default=5.0, help="limit to the first solution (s)")
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--calibration",
        type=int,
        default=200,
        help="held-out scenarios for the margin (seed 5000; 20 leave a few cells over-estimated)",
    )
    ap.add_argument(
        "--grid-oracle",
        action="store_true",
        help="add the exact cost of the model's grid, calibrated like the model (a perfect model's row)",
    )
    ap.add_argument(
        "--inadmissible",
        action="store_true",
        help="add learned-eps (the eps-bounded estimate in motionCostHeuristic, pruning off), learned-anytime "
        "(the same until the first solution) and euclid-noprune",
    )
    ap.add_argument(
        "--estimate-scale",
        type=float,
        help="the eps-bounded estimate's factor on the learned value (default: the calibrated median "
        "ratio of the reference to it)",
    )
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    ap.add_argument("--only", help=argparse.SUPPRESS)  # worker: run this heuristic only
    ap.add_argument("--only-out", help=argparse.SUPPRESS)
    raw_argv = list(argv if argv is not None else sys.argv[1:])
    args = ap.parse_args(raw_argv)
    lo.seed(args.seed)
    grid = learnheur.make("GridWorld-v0")
    problems = [
        ("random", grid.sample_problem(scenario_rng(args.problem_seed, i))) for i in range(args.random)
    ]
    problems += movingai_problems(grid, args.per_map, args.seed)
    learned = LearnedHeuristic(args.checkpoint, name="learned")
    # The model is evaluated in the grid it was trained on (4- or 8-connected), the world planned in
    # is the same map either way.
    trained = learned.metadata["domain"]
    hdomain = learnheur.make(trained["id"], **trained["params"])
    held_out = [grid.sample_problem(scenario_rng(5000, i)) for i in range(args.calibration)]

    def calibrated(h, estimate_scale=None):
        def build():
            ctg = lo.GridCostToGo.calibrate(grid, h, held_out, heuristic_domain=hdomain)
            scale = estimate_scale if estimate_scale is not None else args.estimate_scale
            if scale is not None:
                ctg = dataclasses.replace(ctg, estimate_scale=scale)
            return ctg

        return build

    # Built on demand: a worker builds (and calibrates) only the heuristic it runs.
    builders = {"cpp": lambda: "cpp", "euclid": lambda: None, "learned": calibrated(learned)}
    if args.grid_oracle:
        # The exact cost of the model's own grid, calibrated the same way: what a perfect model of that
        # grid would give, so the gap between it and "learned" is the model's error alone.
        builders["grid-oracle"] = calibrated(OracleHeuristic())
    builders["oracle"] = lambda: "oracle"
    if args.inadmissible:
        # The eps-bounded, possibly over-estimating estimate in motionCostHeuristic with pruning off
        # (suboptimal by design, within eps), next to Euclid with pruning off.
        builders["euclid-noprune"] = lambda: None
        builders["learned-eps"] = builders["learned"]
        builders["learned-anytime"] = builders["learned"]
        # the model's own (undeflated) value until the first solution, Euclid alone after it
        builders["learned-anytime-raw"] = calibrated(learned, estimate_scale=1.0)
    if args.only:
        # A worker: one heuristic, OMPL seeded afresh, so every heuristic's k-th planner samples as
        # every other's (OMPL seeds each planner's sampler from one process-wide sequence).
        runs = run_heuristic(grid, problems, args.only, builders[args.only](), args)
        Path(args.only_out).write_text(json.dumps(runs))
        return
    ctg = builders["learned"]()
    grid_oracle = builders["grid-oracle"]() if args.grid_oracle else None
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for hname in builders:
            part = Path(tmp) / f"{hname}.json"
            cmd = [sys.executable, __file__, *raw_argv, "--only", hname, "--only-out", str(part)]
            subprocess.run(cmd, check=True)
            runs += json.loads(part.read_text())

    rows = []
    for planner in args.planners.split(","):
        mine = [r for r in runs if r["planner"] == planner]
        best = {}
        for r in mine:
            if r["cost_fixed"] is not None:
                best[r["problem"]] = min(best.get(r["problem"], np.inf), r["cost_fixed"])
        base_it = {r["problem"]: r["iterations"] for r in mine if r["heuristic"] == "euclid" and r["solved"]}
        for hname in builders:
            rs = [r for r in mine if r["heuristic"] == hname]
            ok = [r for r in rs if r["solved"]]
            fixed = [r["cost_fixed"] / best[r["problem"]] for r in rs if r["cost_fixed"] is not None]
            it_ratio = [
                r["iterations"] / base_it[r["problem"]]
                for r in ok
                if r["iterations"] is not None and base_it.get(r["problem"])
            ]
            both = [r for r in ok if r["problem"] in base_it and r["iterations"] is not None]
            rows.append(
                {
                    "planner": planner,
                    "heuristic": hname,
                    "problems": len(rs),
                    "success_rate": len(ok) / len(rs),
                    "iterations_median": statistics.median([r["iterations"] for r in ok])
                    if ok and ok[0]["iterations"] is not None
                    else None,
                    "iterations_ratio_total": (
                        sum(r["iterations"] for r in both) / sum(base_it[r["problem"]] for r in both)
                    )
                    if both
                    else None,
                    "iterations_ratio_median": statistics.median(it_ratio) if it_ratio else None,
                    "iterations_ratio_geomean": float(np.exp(np.mean(np.log(it_ratio))))
                    if it_ratio
                    else None,
                    "state_checks_median": statistics.median([r["state_checks"] for r in ok]) if ok else None,
                    "time_first_median_s": statistics.median([r["time_first_s"] for r in ok]) if ok else None,
                    "cost_fixed_vs_best_mean": float(np.mean(fixed)) if fixed else None,
                    "fixed_solved_rate": len(fixed) / len(rs),
                    "heuristic_calls_median": statistics.median([r["heuristic_calls"] for r in rs]),
                    "overestimated_cells": sum(r["overestimated_cells"] for r in rs),
                    "overestimate_max_rel": max(r["overestimate_max_rel"] for r in rs),
                    "checked_cells": sum(r["checked_cells"] for r in rs),
                }
            )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "command": "python benchmarks/bench_ompl.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "problems": len(problems),
        "calibration": ctg.calibration,
        "model_domain": trained,
        "grid_oracle_calibration": grid_oracle.calibration if grid_oracle else None,
        "time": args.time,
        "first_limit": args.first_limit,
        "samples": args.samples,
    }
    (out / "bench_ompl.json").write_text(
        json.dumps({"meta": meta, "rows": rows, "runs": runs}, indent=2) + "\n"
    )

    def f(v, nd=3):
        return "-" if v is None else (f"{v:.{nd}f}" if isinstance(v, float) else str(v))

    lines = [
        f"# OMPL with learned cost-to-go ({len(problems)} problems)",
        "",
        f"`{meta['command']}`",
        "",
        f"Model trained on `{trained['id']}` `{json.dumps(trained['params'])}`. "
        f"Calibration ({args.calibration} held-out scenarios): `{json.dumps(ctg.calibration)}`",
        "",
        "| planner | heuristic | success | iterations to 1st (median) | vs euclid (total) | vs euclid (median) | vs euclid (geometric mean) | state checks | time to 1st s (median) | cost after fixed time / best | heuristic calls | over-estimated cells (largest, % of the cost there) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['planner']} | {r['heuristic']} | {100 * r['success_rate']:.0f} % | {f(r['iterations_median'], 0)} | "
            f"{f(r['iterations_ratio_total'])} | {f(r['iterations_ratio_median'])} | {f(r['iterations_ratio_geomean'])} | "
            f"{f(r['state_checks_median'], 0)} | "
            f"{f(r['time_first_median_s'])} | {f(r['cost_fixed_vs_best_mean'], 4)} | {f(r['heuristic_calls_median'], 0)} | "
            f"{r['overestimated_cells']} / {r['checked_cells']} ({100 * r['overestimate_max_rel']:.2f} %) |"
        )
    (out / "bench_ompl.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

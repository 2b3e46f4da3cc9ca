"""Learning one large map: train on windows of one half of it, plan the ``.scen`` queries of the other half.

The issue's "held-back regions" protocol for the MovingAI maps, per map (``W`` its width, ``H`` its
height):

* **training region**, columns ``[0, W/2)`` (rows ``[0, H/2)`` where the column split leaves fewer
  than ``--queries`` queries on a side, see :func:`split_queries`): a D_PHS on ``--scenarios`` random ``--crop`` x ``--crop``
  windows lying in it (``GridWorld(map_file=..., crop=..., crop_region=...)``), start and goal inside
  each window; one ``field-unet`` trained on it (``--steps`` steps of ``--batch`` windows, cosine lr);
* **calibration**: the map's ``.scen`` queries with both endpoints in the training region (up to
  ``--queries`` of them, spread over the file), full map, ``learnheur calibrate``'s rule (fewest
  expansions at mean cost <= ``--target-cost`` x optimal at ``--eps``);
* **test**: the ``.scen`` queries with both endpoints in the other half, never seen by training or
  calibration, planned on the whole map (a path may cross into the training half).

Rows, all in the compiled engine on the same test queries: Manhattan A*, weighted A* on Manhattan at
``w = eps`` (the bound's own baseline), the procedural model ``--baseline`` (random 30x30 maps, never
this map) calibrated on the same calibration queries, and the map's own model raw and calibrated.
Every cost is checked against a breadth-first search and against the eps bound; the learned rows'
wall-clock includes the forward pass (one per query: every query has its own goal).

Usage::

    python benchmarks/movingai_heldout.py --baseline runs/u-phs40000-3600 [--maps mazes/maze512-8-0.map]

Datasets and models go to ``--work`` (default ``runs/movingai-heldout``) and resume when rerun;
results go to ``movingai_heldout.json`` / ``.md`` in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data.generation import generate
from learnheur.experiments.calibrate import calibrate_inflation
from learnheur.explore import BackwardPHS
from learnheur.heuristics import BoundedHeuristic
from learnheur.heuristics.learned import LearnedHeuristic
from learnheur.models.training import TrainConfig, train

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import DATA, bfs, scen_of  # noqa: E402 - the sibling script's map helpers

MAPS = ["mazes/maze512-8-0.map", "dao/arena2.map", "cities/Berlin_0_256.map", "random/random512-25-0.map"]


def split_queries(problems, shape: tuple[int, int], count: int):
    """Split the map in half across its columns (left: training, right: test), or across its rows
    (top: training, bottom: test) when either side of the column split has fewer than ``count``
    queries with both endpoints in it; returns ``(training region, calibration queries, test queries)``.

    The training half's queries calibrate, the other half's test. Each list is thinned to ``count``
    queries spread evenly over the file (the file orders them by length)."""

    def spread(ps):
        if len(ps) <= count:
            return ps
        return [ps[i] for i in np.linspace(0, len(ps) - 1, count).round().astype(int)]

    h, w = shape
    for axis, half in ((1, w // 2), (0, h // 2)):
        first = [p for p in problems if p.start[axis] < half and p.goal[axis] < half]
        second = [p for p in problems if p.start[axis] >= half and p.goal[axis] >= half]
        if min(len(first), len(second)) >= count:
            break
    region = [0, 0, h, half] if axis == 1 else [0, 0, half, w]
    return region, spread(first), spread(second)


def run_rows(grid, problems, optimal, eps, rows_spec):
    """One row per ``(label, heuristic, weight)``: expansions against Manhattan's, cost, ms/query."""
    rows = []
    base_expanded = None
    for label, heuristic, weight, extra in rows_spec:
        expanded, ratios, seconds, heuristic_s = 0, [], 0.0, 0.0
        for p, opt in zip(problems, optimal):
            # The map's search graph is shared (built once, before timing); a field is cached per
            # heuristic object, and each row has its own, so no row reuses another's forward pass.
            q = p.with_endpoints(p.start, p.goal)
            t0 = time.perf_counter()
            r = learnheur.astar(grid, q, heuristic=heuristic, weight=weight, engine="compiled")
            seconds += time.perf_counter() - t0
            heuristic_s += r.time_heuristic_s
            if not r.found or r.cost > eps * opt + 1e-9:
                raise AssertionError(f"{label}: cost {r.cost} against optimal {opt} at {p.start} -> {p.goal}")
            if heuristic is None and weight == 1.0 and r.cost != opt:
                raise AssertionError(f"Manhattan A* not optimal at {p.start} -> {p.goal}: {r.cost} vs {opt}")
            expanded += r.expanded
            ratios.append(r.cost / opt if opt > 0 else 1.0)
        if base_expanded is None:
            base_expanded = max(1, expanded)
        rows.append(
            {
                "heuristic": label,
                **extra,
                "expanded_mean": expanded / len(problems),
                "expanded_ratio_total": expanded / base_expanded,
                "cost_ratio_mean": float(np.mean(ratios)),
                "cost_ratio_max": float(np.max(ratios)),
                "ms_per_query": 1e3 * seconds / len(problems),
                "heuristic_ms_per_query": 1e3 * heuristic_s / len(problems),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="a procedural (random 30x30) GridWorld-v0 field model to compare with")
    ap.add_argument("--maps", default=",".join(MAPS), help="comma-separated maps under movingai/")
    ap.add_argument("--crop", type=int, default=64)
    ap.add_argument("--scenarios", type=int, default=6000)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--queries", type=int, default=24)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--target-cost", type=float, default=1.01)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--work", default=str(REPO / "runs" / "movingai-heldout"))
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    eps = args.eps
    results = []
    for m in args.maps.split(","):
        if not (DATA / m).exists():
            print(f"skipping {m}: not in {DATA}", file=sys.stderr)
            continue
        name = Path(m).stem
        work = Path(args.work) / name
        full = learnheur.make("GridWorld-v0")
        problems = full.problems_from_scen(DATA / scen_of(m), DATA / m)
        occ = problems[0].context["occupancy"]
        h, w = occ.shape
        region, calib, test = split_queries(problems, (h, w), args.queries)
        if len(test) < 4 or len(calib) < 4:
            print(f"skipping {m}: fewer than 4 queries on one side of either split", file=sys.stderr)
            continue
        work = work / f"rows-{region[2]}-cols-{region[3]}"
        windows = learnheur.make("GridWorld-v0", map_file=str(DATA / m), crop=args.crop, crop_region=region)

        summary = generate(
            windows,
            BackwardPHS(k_expl=4.25),
            scenarios=args.scenarios,
            seed=41,
            out=work / "data",
            workers=args.workers,
            progress=False,
        )
        config = TrainConfig(
            model="field-unet",
            steps=args.steps,
            batch_size=args.batch,
            lr_schedule="cosine",
            eval_every=250,
            augment=False,  # the settings its tracked results were measured with
            calibrate=False,
            symmetrize=False,
        )
        run = train(work / "data", work / "model", config, progress=False)

        learnheur.astar(full, problems[0], engine="compiled")  # JIT warm-up and graph build, not timed
        optimal = [bfs(occ, p.start)[p.goal] for p in test]
        factors = {}
        models = [("map", str(work / "model"))] + ([("baseline", args.baseline)] if args.baseline else [])
        for key, ckpt in models:
            cal = calibrate_inflation(
                full, ckpt, eps=eps, target_cost=args.target_cost, problems=calib, progress=False
            )
            factors[key] = cal["factor"]
            print(f"{m}: {key} calibrated to x{cal['factor']:g} on {len(calib)} queries (met {cal['met']})")
        spec = [
            ("Manhattan", None, 1.0, {}),
            (f"weighted A*, w = {eps:g}", None, eps, {}),
        ]
        if args.baseline:
            base = LearnedHeuristic(args.baseline, inflation=factors["baseline"])
            spec.append(
                (
                    f"random-30x30 model, x{factors['baseline']:g}",
                    BoundedHeuristic(base, eps),
                    1.0,
                    {"factor": factors["baseline"]},
                )
            )
        mine = LearnedHeuristic(work / "model")
        spec.append(("this map's model, raw", BoundedHeuristic(mine, eps), 1.0, {"factor": 1.0}))
        if factors["map"] != 1.0:
            mine_cal = LearnedHeuristic(work / "model", inflation=factors["map"])
            spec.append(
                (
                    f"this map's model, x{factors['map']:g}",
                    BoundedHeuristic(mine_cal, eps),
                    1.0,
                    {"factor": factors["map"]},
                )
            )
        rows = run_rows(full, test, optimal, eps, spec)
        results.append(
            {
                "map": m,
                "size": [h, w],
                "region": region,
                "test_queries": len(test),
                "calibration_queries": len(calib),
                "windows": args.scenarios,
                "samples": summary.get("samples"),
                # compute spent on them, also when this call found them done and only resumed
                "generate_s": round(sum(sh.get("seconds") or 0.0 for sh in summary["shards"]), 1),
                "train_s": run["train_seconds"],
                "train_test_loss": run["final"]["test_loss"],
                "rows": rows,
            }
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/movingai_heldout.py " + " ".join(argv if argv is not None else sys.argv[1:])
    (out / "movingai_heldout.json").write_text(json.dumps({"command": cmd, "maps": results}, indent=2) + "\n")
    lines = [
        f"`{cmd}` (eps {eps:g}; {args.scenarios} windows of {args.crop}x{args.crop} in the training half, "
        f"{args.steps} steps of {args.batch}; test queries in the other half; compiled engine)",
        "",
    ]
    for r in results:
        lines += [
            f"**{r['map']}** ({r['size'][0]}x{r['size'][1]}, trained on rows < {r['region'][2]} and columns < "
            f"{r['region'][3]}; {r['test_queries']} test and "
            f"{r['calibration_queries']} calibration queries; data {r['generate_s']:.0f} s of exploration, training "
            f"{r['train_s']:.0f} s)",
            "",
            "| heuristic | expansions (mean) | vs Manhattan | cost / optimal mean (max) | ms/query (of which field) |",
            "|---|---|---|---|---|",
        ]
        for row in r["rows"]:
            lines.append(
                f"| {row['heuristic']} | {row['expanded_mean']:,.0f} | {row['expanded_ratio_total']:.3f} | "
                f"{row['cost_ratio_mean']:.4f} ({row['cost_ratio_max']:.3f}) | {row['ms_per_query']:.2f} "
                f"({row['heuristic_ms_per_query']:.2f}) |"
            )
        lines.append("")
    (out / "movingai_heldout.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""The map-shaped model on the MP dataset (Neural A*'s protocol): train on train, calibrate on val, test on test.

For each MP class (``../shared/data/mpd/<class>_032_moore_c8.npz``): a dataset from problems on the
train split's maps (``--explorer``: PHS by default; 8-connected, every move costs 1, corner cutting:
the dataset's own model, whose stored distances GridWorld reproduces exactly), one map-shaped model
(``--model``), then:

* **calibration on the val split**: for each eps, the inflation factor with the fewest expansions
  among those that keep at least ``--min-optimal`` (95 %) of the val paths optimal
  (:func:`~learnheur.experiments.calibrate.calibrate_inflation` with ``min_optimal``);
* **test on the test split**, with the factor chosen on val: A* with the learned value clipped to
  ``[h_adm, eps * h_adm]``, next to ``h_adm`` and the clipped oracle in the same engine.

Problems follow Neural A*'s protocol (``--protocol neural-astar``): each map keeps its stored goal and
gets ``--starts`` starts in each of three bands of distance to the goal, [55 %, 70 %), [70 %, 85 %)
and [85 %, 100 %] of the map's largest (``GridWorld.problems_from_mpd``, after Neural A*'s ``get_hard_medium_easy_masks``;
our own draws, seeded). ``--protocol random``: ``--starts`` uniformly random connected starts per map instead.

Reported per class, eps and heuristic, and pooled over all classes: Neural A*'s Opt (% optimal
paths), Exp (mean % of expansions saved against A* with h_adm in the same engine) and Hmean, plus
expansions and wall-clock including inference. Neural A* reports Opt 87.7 %, Exp 40.1 %, Hmean 52.0
on MP against its own A* (our baseline is A* with the Chebyshev bound in learnheur's engine, so the
Exp column compares like with like only here).

Usage::

    python benchmarks/mpd_benchmark.py [--classes mazes,forest,...] [--steps 2400] [--eps 1,1.5,2,3]

By default the model trains with the map's 8 turns (``augment``) and plans with the mean field over
them (``symmetrize``); ``--no-augment`` and ``--no-symmetrize`` switch either off.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur._io import write_json_atomic
from learnheur.data import generate
from learnheur.experiments.calibrate import calibrate_inflation, save_calibration
from learnheur.experiments.evaluate import evaluate, neural_astar_metrics
from learnheur.explore import make_explorer
from learnheur.heuristics.calibration import HEURISTIC_FILE
from learnheur.heuristics.learned import LearnedHeuristic
from learnheur.models import TrainConfig, train

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("LEARNHEUR_SHARED_DATA", REPO.parent / "shared" / "data"))
MP_MODEL = dict(connectivity=8, diagonal_cost=1.0, corner_cutting=True)
#: Neural A*'s bands of distance to the goal, as fractions of the map's largest distance.
BANDS = (1.0, 0.85, 0.70, 0.55)
FACTORS = (1.05, 1.1, 1.15, 1.2, 1.25, 1.3, 1.4, 1.5, 1.75, 2.0)


def pooled(per: dict, name: str, eps: float) -> dict:
    """Opt / Exp / Hmean over the problems of every class together (the same formulas as one class)."""
    exp, base, cost, opt = [], [], [], []
    for cls in per.values():
        runs = cls[name][f"{eps:g}"] if name != "h_adm" else cls["h_adm"]
        exp += runs["expanded"]
        cost += runs["cost"]
        base += cls["h_adm"]["expanded"]
        opt += cls["h_adm"]["cost"]
    return {
        "problems": len(exp),
        **neural_astar_metrics(exp, cost, base, opt),
        "expanded_ratio_total": float(np.sum(exp) / np.sum(base)),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--classes", default="mazes,forest,single_bugtrap,gaps_and_forest")
    ap.add_argument("--explorer", default="phs", help="phs, dijkstra or optimal-path")
    ap.add_argument("--k-expl", type=float, default=4.25, help="PHS prolongation")
    ap.add_argument("--scenarios", type=int, default=2400, help="training problems drawn on the train split")
    ap.add_argument("--steps", type=int, default=2400)
    ap.add_argument("--model", default="field-unet", help="field-unet or field-cnn")
    ap.add_argument("--no-augment", action="store_true", help="train without the 8 turns of the map")
    ap.add_argument(
        "--no-symmetrize", action="store_true", help="one field per goal, not the mean over the map's 8 turns"
    )
    ap.add_argument("--protocol", default="neural-astar", choices=("neural-astar", "random"))
    ap.add_argument(
        "--starts", type=int, default=5, help="starts per band (neural-astar) or per map (random)"
    )
    ap.add_argument("--eps", default="1,1.5,2,3")
    ap.add_argument("--min-optimal", type=float, default=0.95, help="share of optimal val paths to keep")
    ap.add_argument(
        "--checkpoint",
        help="evaluate this run (trained elsewhere, e.g. on procedural maps) on every class instead of "
        "training per class; results go to mpd_transfer.*",
    )
    ap.add_argument("--work", default="runs/mpd")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    eps = [float(e) for e in args.eps.split(",")]
    work = Path(args.work)
    symmetrize = not args.no_symmetrize
    name = args.model + ("-d4" if symmetrize else "")
    report, per = {}, {}
    explorer = make_explorer(args.explorer, **({"k_expl": args.k_expl} if args.explorer == "phs" else {}))
    for cls in args.classes.split(","):
        path = SHARED / "mpd" / f"{cls}_032_moore_c8.npz"
        if not path.exists():
            print(f"skipping {cls}: {path} not found", file=sys.stderr)
            continue
        t0 = time.perf_counter()
        if args.checkpoint:
            run = Path(args.checkpoint)
            t1 = t0
        else:
            run = work / cls / "run"
            train_domain = learnheur.make("GridWorld-v0", map_file=str(path), map_split="train", **MP_MODEL)
            generate(
                train_domain,
                explorer,
                scenarios=args.scenarios,
                seed=1,
                out=work / cls / "data",
                progress=False,
            )
            t1 = time.perf_counter()
            cfg = TrainConfig(
                model=args.model,
                steps=args.steps,
                batch_size=32,
                lr_schedule="cosine",
                augment=not args.no_augment,
                calibrate=False,  # calibrated below, on the val split
                symmetrize=False,
            )
            train(work / cls / "data", run, cfg, progress=False)
        t2 = time.perf_counter()
        grid = learnheur.make("GridWorld-v0", size=32, **MP_MODEL)
        kw = dict(protocol=args.protocol, starts=args.starts)
        val = grid.problems_from_mpd(path, "val", seed=3, **kw)
        test = grid.problems_from_mpd(path, "test", seed=2, **kw)
        calib = {}
        for e in eps:
            if e > 1:
                calib[e] = calibrate_inflation(
                    grid,
                    run,
                    eps=e,
                    target_cost=math.inf,
                    min_optimal=args.min_optimal,
                    factors=FACTORS,
                    problems=val,
                    symmetrize=symmetrize,
                    progress=False,
                )
        raw = LearnedHeuristic(run, name=name, symmetrize=symmetrize, inflation=1.0)
        res = evaluate(grid, {name: raw}, problems=test, eps=eps, progress=False)
        rows, scen = list(res["rows"]), dict(res["per_scenario"])
        scen["calibrated"] = {}
        for e, c in calib.items():
            h = LearnedHeuristic(run, symmetrize=symmetrize, inflation=c["factor"])
            r = evaluate(grid, {"calibrated": h}, problems=test, eps=[e], oracle=False, progress=False)
            row = next(x for x in r["rows"] if x["heuristic"] == "calibrated")
            rows.append({**row, "factor": c["factor"], "val_met": c["met"]})
            scen["calibrated"].update(r["per_scenario"]["calibrated"])
        if (
            2.0 in calib and not args.checkpoint
        ):  # the run records its eps-2 choice, so LearnedHeuristic(run) applies it
            save_calibration(run, calib[2.0])
            write_json_atomic(
                run / HEURISTIC_FILE,
                {"inflation": "calibrated", "symmetrize": symmetrize, "factor": calib[2.0]["factor"]},
            )
        report[cls] = {
            "problems": len(test),
            "val_problems": len(val),
            "generate_s_this_run": t1 - t0,
            "train_s_this_run": t2 - t1,
            # the run's own record, also when this invocation only resumed a finished run
            "train_s": json.loads((run / "summary.json").read_text())["train_seconds"],
            "calibration": {f"{e:g}": c for e, c in calib.items()},
            "rows": rows,
        }
        per[cls] = scen
        print(
            json.dumps(
                {
                    cls: [
                        (
                            r["heuristic"],
                            r["eps"],
                            r.get("factor"),
                            round(r["neural_astar_opt"], 1),
                            round(r["neural_astar_exp"], 1),
                            round(r["neural_astar_hmean"], 1),
                        )
                        for r in rows
                    ]
                }
            ),
            flush=True,
        )
    overall = {
        h: {f"{e:g}": pooled(per, h, e) for e in (eps if h != "calibrated" else [x for x in eps if x > 1])}
        for h in ("h_adm", "oracle", name, "calibrated")
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/mpd_benchmark.py " + " ".join(argv if argv is not None else sys.argv[1:])
    stem = "mpd_transfer" if args.checkpoint else "mpd"
    (out / f"{stem}.json").write_text(
        json.dumps({"command": cmd, "classes": report, "pooled": overall}, indent=2) + "\n"
    )
    lines = [
        "# MP dataset, Neural A*'s protocol (Opt / Exp / Hmean; Neural A*: 87.7 / 40.1 / 52.0)",
        "",
        f"`{cmd}`",
        "",
        (
            f"One model for every class, trained without MP maps: `{args.checkpoint}`; symmetrize {symmetrize}; problems"
            if args.checkpoint
            else f"Explorer {args.explorer}, {args.scenarios} training problems per class, {args.steps} steps, "
            f"augment {not args.no_augment}, symmetrize {symmetrize}; problems"
        )
        + f": {args.protocol} protocol, "
        f"{args.starts} starts per {'band' if args.protocol == 'neural-astar' else 'map'}. `calibrated`: "
        f"the inflation factor chosen on the val split to keep >= {100 * args.min_optimal:g} % of val paths "
        "optimal, with the fewest val expansions.",
        "",
        "## Pooled over the classes",
        "",
        "| heuristic | eps | factor | Opt % | Exp % | Hmean | expanded vs h_adm (total) |",
        "|---|---|---|---|---|---|---|",
    ]
    for h, by in overall.items():
        for e, r in by.items():
            if h == "h_adm" and float(e) != eps[0]:
                continue
            lines.append(
                f"| {h} | {e} | {'val' if h == 'calibrated' else '-'} | {r['opt']:.1f} | {r['exp']:.1f} | "
                f"{r['hmean']:.1f} | {r['expanded_ratio_total']:.3f} |"
            )
    lines += [
        "",
        "## Per class",
        "",
        "| class | heuristic | eps | factor | Opt % | Exp % | Hmean | expanded vs h_adm (total) | search s | heuristic s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cls, rep in report.items():
        for r in rep["rows"]:
            if r["heuristic"] == "h_adm" and r["eps"] != eps[0]:
                continue
            f = r.get("factor")
            lines.append(
                f"| {cls} | {r['heuristic']} | {r['eps']:g} | {'-' if f is None else format(f, 'g')} | "
                f"{r['neural_astar_opt']:.1f} | {r['neural_astar_exp']:.1f} | {r['neural_astar_hmean']:.1f} | "
                f"{r['expanded_ratio_total']:.3f} | {r['time_search_s']:.2f} | {r['time_heuristic_s']:.2f} |"
            )
    lines += [
        "",
        "Training per class (the run's own `summary.json`): "
        + ", ".join(f"{c} {rep['train_s']:.0f} s" for c, rep in report.items())
        + ".",
    ]
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""The map-shaped model on the MP dataset (Neural A*'s protocol): train on the train split, test on the test split.

For each MP class (``../shared/data/mpd/<class>_032_moore_c8.npz``): a PHS dataset from problems on
the train split's maps (8-connected, every move costs 1, corner cutting: the dataset's own model,
whose stored distances GridWorld reproduces exactly), one map-shaped model (``--model``), then A* on the test split:
each test map with its stored goal and ``--starts`` random connected starts (seeded). Reported per
class and eps: Neural A*'s Opt (% optimal paths), Exp (mean % of expansions saved against A* with
h_adm in the same engine) and Hmean, plus expansions and wall-clock including inference.

Neural A* reports Opt 87.7 %, Exp 40.1 %, Hmean 52.0 on MP (against its own A*; our baseline is A*
with the Chebyshev bound in learnheur's engine, so the Exp column compares like with like only here).

Usage::

    python benchmarks/mpd_benchmark.py [--classes mazes,forest,...] [--steps 1000] [--eps 1,1.5,2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data import generate
from learnheur.experiments.evaluate import evaluate
from learnheur.explore import BackwardPHS
from learnheur.heuristics import ZeroHeuristic
from learnheur.heuristics.learned import LearnedHeuristic
from learnheur.models import TrainConfig, train
from learnheur.search.astar import best_first
from learnheur_gridworld import load_mpd

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("LEARNHEUR_SHARED_DATA", REPO.parent / "shared" / "data"))
MP_MODEL = dict(connectivity=8, diagonal_cost=1.0, corner_cutting=True)


def test_problems(grid, path: Path, starts: int, seed: int):
    maps, goals = load_mpd(path, "test")
    rng = np.random.default_rng(seed)
    out = []
    for occ, goal in zip(maps, goals):
        g = (int(goal[0]), int(goal[1]))
        if occ[g]:
            continue
        base = grid.problem(occ, g, g)
        reach = best_first(grid, base, ZeroHeuristic(), direction="backward", prolong=float("inf")).g
        cells = [s for s in reach if s != g]
        if not cells:
            continue
        for i in rng.choice(len(cells), size=min(starts, len(cells)), replace=False):
            out.append(base.with_endpoints(cells[int(i)], g))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--classes", default="mazes,forest,single_bugtrap,gaps_and_forest")
    ap.add_argument("--scenarios", type=int, default=800, help="training problems drawn on the train split")
    ap.add_argument("--k-expl", type=float, default=4.25)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--model", default="field-unet", help="field-unet or field-cnn")
    ap.add_argument("--starts", type=int, default=1, help="random starts per test map")
    ap.add_argument("--eps", default="1,1.5,2")
    ap.add_argument("--work", default="runs/mpd")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    eps = [float(e) for e in args.eps.split(",")]
    work = Path(args.work)
    report = {}
    for cls in args.classes.split(","):
        path = SHARED / "mpd" / f"{cls}_032_moore_c8.npz"
        if not path.exists():
            print(f"skipping {cls}: {path} not found", file=sys.stderr)
            continue
        train_domain = learnheur.make("GridWorld-v0", map_file=str(path), map_split="train", **MP_MODEL)
        generate(
            train_domain,
            BackwardPHS(args.k_expl),
            scenarios=args.scenarios,
            seed=1,
            out=work / cls / "data",
            progress=False,
        )
        train(
            work / cls / "data",
            work / cls / "run",
            TrainConfig(model=args.model, steps=args.steps, batch_size=32, lr_schedule="cosine"),
            progress=False,
        )
        grid = learnheur.make("GridWorld-v0", size=32, **MP_MODEL)
        problems = test_problems(grid, path, args.starts, seed=2)
        h = LearnedHeuristic(work / cls / "run", name=args.model)
        res = evaluate(grid, {args.model: h}, problems=problems, eps=eps, progress=False)
        report[cls] = {"problems": len(problems), "rows": res["rows"]}
        print(
            json.dumps(
                {
                    cls: [
                        (
                            r["heuristic"],
                            r["eps"],
                            round(r["neural_astar_opt"], 1),
                            round(r["neural_astar_exp"], 1),
                            round(r["neural_astar_hmean"], 1),
                        )
                        for r in res["rows"]
                    ]
                }
            ),
            flush=True,
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/mpd_benchmark.py " + " ".join(argv if argv is not None else sys.argv[1:])
    (out / "mpd.json").write_text(json.dumps({"command": cmd, "classes": report}, indent=2) + "\n")
    lines = [
        "# MP dataset, Neural A*'s protocol (Opt / Exp / Hmean; Neural A*: 87.7 / 40.1 / 52.0)",
        "",
        f"`{cmd}`",
        "",
        "| class | heuristic | eps | Opt % | Exp % | Hmean | expanded vs h_adm (total) | search s | heuristic s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for cls, rep in report.items():
        for r in rep["rows"]:
            if r["heuristic"] == "h_adm" and r["eps"] != eps[0]:
                continue
            lines.append(
                f"| {cls} | {r['heuristic']} | {r['eps']:g} | {r['neural_astar_opt']:.1f} | {r['neural_astar_exp']:.1f} | "
                f"{r['neural_astar_hmean']:.1f} | {r['expanded_ratio_total']:.3f} | {r['time_search_s']:.2f} | {r['time_heuristic_s']:.2f} |"
            )
    (out / "mpd.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Does PHS data beat optimal-path data, and at what k_expl? The map-shaped model at equal compute.

From the same scenarios (531 by default, the paper's setting), datasets from: optimal paths (D_VAN),
backward PHS at each ``--k-expl`` (with and without OPEN upper-bound labels) and exhaustive backward
Dijkstra. One ``field-cnn`` per dataset, all with the same steps, batch and seed (equal training
compute: the map-shaped model costs the same per step whatever the number of labels), then A* on
100 fresh scenarios clipped at each eps. Also the ``--param`` ablation on D_PHS.

Usage::

    python benchmarks/field_ablation.py [--steps 1000] [--scenarios 531] [--out benchmarks/results]

Writes ``field_ablation.json`` and ``field_ablation.md``. Each training run lives under ``--work``
and resumes if interrupted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import learnheur
from learnheur.data import generate
from learnheur.experiments.evaluate import evaluate
from learnheur.explore import BackwardDijkstra, BackwardPHS, OptimalPath
from learnheur.heuristics.learned import LearnedHeuristic
from learnheur.models import TrainConfig, train

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=531)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--k-expl", default="1,2,4.25,8")
    ap.add_argument("--params", default="factor,ratio,absolute")
    ap.add_argument("--model", default="field-unet", help="field-unet or field-cnn")
    ap.add_argument("--lr-schedule", default="cosine")
    ap.add_argument("--norm", help="the model's normalisation, none/batch/group (default: the model's own)")
    ap.add_argument(
        "--closed-only-k",
        default="4.25",
        help="k_expl values also trained without OPEN labels (comma-separated)",
    )
    ap.add_argument("--test-scenarios", type=int, default=100)
    ap.add_argument("--test-seed", type=int, default=1000)
    ap.add_argument("--eps", default="1.5,2,3")
    ap.add_argument("--work", default="runs/field_ablation")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    grid = learnheur.make("GridWorld-v0")
    work = Path(args.work)
    ks = [float(k) for k in args.k_expl.split(",")]
    explorers = {"D_VAN": OptimalPath()}
    closed_only = {float(k) for k in args.closed_only_k.split(",") if k}
    for k in ks:
        explorers[f"D_PHS k={k:g}"] = BackwardPHS(k)
        if k in closed_only:
            explorers[f"D_PHS k={k:g} closed only"] = BackwardPHS(k, include_open=False)
    explorers["D_Dijkstra"] = BackwardDijkstra()
    runs = {}
    sizes = {}
    for name, ex in explorers.items():
        slug = name.replace(" ", "_").replace("=", "")
        m = generate(
            grid, ex, scenarios=args.scenarios, seed=args.seed, out=work / "data" / slug, progress=False
        )
        sizes[name] = m["samples"]
        params = args.params.split(",") if name == "D_PHS k=4.25" else ["factor"]
        for prm in params:
            label = name if prm == "factor" else f"{name} param={prm}"
            cfg = TrainConfig(
                model=args.model,
                steps=args.steps,
                batch_size=args.batch_size,
                param=prm,
                lr_schedule=args.lr_schedule,
                eval_every=max(1, args.steps // 4),
                model_params={"norm": args.norm} if args.norm else {},
                augment=False,  # the settings its tracked results were measured with
                calibrate=False,
                symmetrize=False,
            )
            t0 = time.perf_counter()
            summary = train(work / "data" / slug, work / "runs" / f"{slug}-{prm}", cfg, progress=False)
            runs[label] = {
                "run": str(work / "runs" / f"{slug}-{prm}"),
                "samples": m["samples"],
                "train_seconds": summary["train_seconds"],
                "final": summary["final"],
                "wall_s": round(time.perf_counter() - t0, 1),
            }
            print(json.dumps({label: runs[label]}), flush=True)
    heuristics = {label: LearnedHeuristic(r["run"], name=label) for label, r in runs.items()}
    eps = [float(e) for e in args.eps.split(",")]
    res = evaluate(
        grid, heuristics, scenarios=args.test_scenarios, seed=args.test_seed, eps=eps, progress=False
    )
    rows = [r for r in res["rows"] if r["heuristic"] != "h_adm" or r["eps"] == eps[0]]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/field_ablation.py " + " ".join(argv if argv is not None else sys.argv[1:])
    (out / "field_ablation.json").write_text(
        json.dumps({"command": cmd, "runs": runs, "sizes": sizes, "rows": rows}, indent=2) + "\n"
    )
    lines = [
        f"# Map-shaped model ({args.model}): data and parametrisation ablation ({args.steps} steps of {args.batch_size} maps each)",
        "",
        f"`{cmd}`",
        "",
        "Every model: same scenarios, same steps, batch and seed (equal training compute). Held-out loss is on",
        "held-out scenarios of the model's *own* dataset, so it does not compare across datasets; the search",
        "columns (100 fresh scenarios) do.",
        "",
        "| training data | samples | held-out loss | eps | expanded vs Manhattan (total) | cost / optimal (mean) | max |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        info = runs.get(r["heuristic"], {})
        loss = info.get("final", {}).get("test_loss")
        lines.append(
            f"| {r['heuristic']} | {info.get('samples', '-')} | {'-' if loss is None else f'{loss:.1f}'} | {r['eps']:g} | "
            f"{r['expanded_ratio_total']:.3f} | {r['cost_ratio_mean']:.4f} | {r['cost_ratio_max']:.3f} |"
        )
    (out / "field_ablation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

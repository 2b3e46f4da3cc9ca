"""Train, check and package the shipped ``gridworld-4`` model with nothing but the defaults.

The short path a user takes, measured end to end:

1. ``learnheur generate`` D_PHS (``k_expl = 4.25``) of ``--scenarios`` random 30x30 maps (seed 1);
2. ``learnheur train --data D --out R`` with no other flag (the ``auto`` preset: field-unet, 3600
   steps, symmetry augmentation, calibration on 100 validation problems of seed 2000, symmetrised);
3. ``learnheur evaluate --checkpoint R --scenarios 100 --seed 4242 --eps 2`` on a fresh test seed;
4. with ``--install``, copy the run into ``learnheur/pretrained/gridworld-4`` with its model card.

Usage::

    python benchmarks/pretrained_gridworld.py --work runs/pretrained [--scenarios 40000] [--install]

Writes ``benchmarks/results/pretrained_gridworld.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET = REPO / "learnheur" / "pretrained" / "gridworld-4"


def sh(*args: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "learnheur.cli", *args], check=True)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="runs/pretrained")
    ap.add_argument("--scenarios", type=int, default=40000)
    ap.add_argument("--test-seed", type=int, default=4242)
    ap.add_argument("--install", action="store_true")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    work = Path(args.work)
    data, run, ev = work / "data", work / "run", work / "eval"
    t_gen = sh("generate", "--scenarios", str(args.scenarios), "--seed", "1", "--out", str(data), "--quiet")
    t_train = sh("train", "--data", str(data), "--out", str(run), "--quiet")
    t_eval = sh(
        "evaluate", "--checkpoint", str(run), "--scenarios", "100", "--seed", str(args.test_seed),
        "--eps", "2", "--out", str(ev), "--quiet",
    )  # fmt: skip
    summary = json.loads((run / "summary.json").read_text())
    rows = json.loads((ev / "results.json").read_text())["rows"]
    learned = next(r for r in rows if r["heuristic"] not in ("h_adm", "oracle") and r["eps"] == 2)
    oracle = next((r for r in rows if r["heuristic"] == "oracle" and r["eps"] == 2), None)
    result = {
        "scenarios": args.scenarios,
        "generate_s": round(t_gen, 1),
        "train_s": round(t_train, 1),
        "train_seconds_in_loop": summary["train_seconds"],
        "calibration": summary.get("calibration"),
        "test_seed": args.test_seed,
        "evaluate_s": round(t_eval, 1),
        "heuristic": learned["heuristic"],
        "expanded_ratio_total": learned["expanded_ratio_total"],
        "cost_ratio_mean": learned["cost_ratio_mean"],
        "cost_ratio_max": learned["cost_ratio_max"],
        "optimal_fraction": learned["optimal_fraction"],
        "oracle_expanded_ratio_total": oracle["expanded_ratio_total"] if oracle else None,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "pretrained_gridworld.json").write_text(json.dumps(result, indent=1) + "\n")
    md = [
        "# The default path on GridWorld-v0 (random 30x30, 33 %, 4-connected), eps 2",
        "",
        f"`python benchmarks/pretrained_gridworld.py --work {args.work} --scenarios {args.scenarios}`",
        "",
        "| step | result |",
        "|---|---|",
        f"| generate D_PHS, {args.scenarios:,} maps | {t_gen:.0f} s |",
        f"| `learnheur train --data D --out R` (no flag) | {t_train:.0f} s in all, {summary['train_seconds']:.0f} s of it "
        f"training; calibrated x{(summary.get('calibration') or {}).get('factor', 1):g} on 100 validation problems |",
        f"| evaluate, 100 fresh problems (seed {args.test_seed}) | {learned['heuristic']}: "
        f"**{learned['expanded_ratio_total']:.3f}** of Manhattan's expansions, mean cost "
        f"{learned['cost_ratio_mean']:.4f} (max {learned['cost_ratio_max']:.3f}), "
        f"{100 * learned['optimal_fraction']:.0f} % optimal |",
    ]
    if oracle:
        md.append(f"| clipped oracle, same problems | {oracle['expanded_ratio_total']:.3f} |")
    (out / "pretrained_gridworld.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    if args.install:
        TARGET.mkdir(parents=True, exist_ok=True)
        for name in ("model.pt", "model.pt.sha256", "heuristic.json", "calibration-d4.json", "summary.json"):
            if (run / name).exists():
                shutil.copy2(run / name, TARGET / name)
        print(f"installed into {TARGET}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Can a model trained on the continuous cost-to-go give OMPL an admissible value above Euclid?

The OMPL adapter needs a value below the true continuous cost on every cell (``motionCostHeuristic``).
``bench_ompl.py`` deflates a grid model by a calibrated margin, and the margin erases it. This script
tries the direct route: a ``field-unet`` trained on the continuous reference cost-to-go itself
(:func:`learnheur.integrations.ompl.reference_field`, cell minimum), its output a factor >= 1 on the
Euclidean bound, with a *quantile* (pinball) loss on the relative error at level ``--tau``, so that it
predicts a low quantile rather than a central value. The margin is then the smallest offset that leaves
no cell of ``--calibration`` held-out maps over-estimated (as ``GridCostToGo.calibrate`` does), and the
test maps report what fraction of the reference the deflated field reaches, how many cells it lifts
above Euclid (BIT* gains only there) and how many it over-estimates (the target is zero).

Maps: GridWorld-v0 scenarios (30x30, 33 %), seed 9000, the first ``--maps`` for training, the next
for calibration and test. Writes ``ompl_quantile_model.json`` / ``.md`` under ``--out``.

Usage::

    python benchmarks/ompl_quantile_model.py [--maps 6000 --steps 2000 --tau 0.05,0.3]
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import torch

import learnheur
from learnheur.data.generation import scenario_rng
from learnheur.integrations import ompl as lo
from learnheur.models.field import FieldUNet

REPO = Path(__file__).resolve().parents[1]
SEED = 9000


@functools.cache
def _grid():
    """The domain, made once per worker process."""
    return learnheur.make("GridWorld-v0")


def _map(i: int):
    """Inputs (obstacles, goal, Euclid / 32), the Euclidean bound and the reference of scenario ``i``."""
    p = _grid().sample_problem(scenario_rng(SEED, i))
    occ = p.context["occupancy"]
    gr, gc = (v + 0.5 for v in p.goal)
    rr, cc = np.indices(occ.shape)
    # below the distance from any point of the cell to the goal point (a cell's value serves all its points)
    euclid = np.maximum(np.hypot(rr + 0.5 - gr, cc + 0.5 - gc) - math.sqrt(2) / 2, 0.0)
    x = np.zeros((3, *occ.shape), np.float32)
    x[0], x[1][p.goal], x[2] = occ, 1.0, euclid / 32
    ref = lo.reference_field(occ, (gr, gc)).at_cells(4)
    return x, euclid.astype(np.float32), ref.astype(np.float32)


def run(tau: float, data, args) -> dict:
    x, euclid, ref = data
    usable = torch.isfinite(ref) & (euclid > 0.5)
    n = args.maps
    torch.manual_seed(0)
    net = FieldUNet(3, 1, param="factor", norm=args.norm)  # euclid * (1 + softplus): never below Euclid
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for step in range(args.steps):
        for group in opt.param_groups:
            group["lr"] = 1e-3 * 0.5 * (1 + math.cos(math.pi * step / args.steps))
        idx = torch.from_numpy(rng.integers(0, n, args.batch))
        m = usable[idx]
        y = ref[idx][m]
        err = (y - net(x[idx], euclid[idx])[m]) / y
        loss = torch.mean(torch.maximum(tau * err, (tau - 1) * err))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    seconds = time.perf_counter() - t0
    net.eval()
    with torch.no_grad():
        pred = net(x[n:], euclid[n:])
    c = args.calibration
    m_cal, m_test = usable[n : n + c], usable[n + c :]
    offset = max(0.0, float(torch.max((pred[:c] - ref[n : n + c])[m_cal])))
    low = torch.maximum(pred[c:] - offset, euclid[n + c :])[m_test]
    truth, eu, raw = ref[n + c :][m_test], euclid[n + c :][m_test], pred[c:][m_test]
    return {
        "tau": tau,
        "train_seconds": round(seconds, 1),
        "offset": offset,
        "raw_over_reference_p05_p50_p95": [
            float(q) for q in np.quantile((raw / truth).numpy(), [0.05, 0.5, 0.95])
        ],
        "mean_fraction_of_reference": float((low / truth).mean()),
        "euclid_mean_fraction_of_reference": float((eu / truth).mean()),
        "cells_above_euclid": float((low > eu + 1e-6).float().mean()),
        "overestimated_cells": int((low > truth + 1e-9).sum()),
        "test_cells": int(m_test.sum()),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=int, default=6000, help="training maps")
    ap.add_argument("--calibration", type=int, default=20)
    ap.add_argument("--test", type=int, default=30)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--norm", default="none", help="the U-Net's normalisation (the tracked results: none)")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--tau", default="0.05,0.3", help="comma-separated quantile levels")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    total = args.maps + args.calibration + args.test
    with Pool(2) as pool:
        maps = pool.map(_map, range(total), chunksize=64)
    data = tuple(torch.from_numpy(np.stack([m[k] for m in maps])) for k in range(3))
    data = (data[0], data[1][:, None], data[2][:, None])
    rows = []
    for tau in (float(t) for t in args.tau.split(",")):
        rows.append(run(tau, data, args))
        print(json.dumps(rows[-1]), flush=True)
    cmd = "python benchmarks/ompl_quantile_model.py " + " ".join(argv if argv is not None else sys.argv[1:])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ompl_quantile_model.json").write_text(json.dumps({"command": cmd, "rows": rows}, indent=2) + "\n")
    lines = [
        "# A field-unet trained on the continuous cost-to-go with a quantile loss, deflated to zero over-estimates",
        "",
        f"`{cmd}` ({args.maps} training maps, {args.steps} steps of {args.batch}; margin from "
        f"{args.calibration} held-out maps; {args.test} test maps)",
        "",
        "| tau | train s | raw / reference p5, p50, p95 | margin | mean fraction of reference (Euclid alone) | cells above Euclid | over-estimated cells |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        q = ", ".join(f"{v:.2f}" for v in r["raw_over_reference_p05_p50_p95"])
        lines.append(
            f"| {r['tau']:g} | {r['train_seconds']:.0f} | {q} | {r['offset']:.2f} | "
            f"{r['mean_fraction_of_reference']:.3f} ({r['euclid_mean_fraction_of_reference']:.3f}) | "
            f"{100 * r['cells_above_euclid']:.1f} % | {r['overestimated_cells']} / {r['test_cells']} |"
        )
    (out / "ompl_quantile_model.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

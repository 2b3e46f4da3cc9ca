"""Training steps in float32 and in bfloat16 autocast (``--precision``), side by side.

Trains the shipped double-integrator U-Net (``pretrained:double-integrator-30``, fine-tuning as the
64x64 runs do, with the map's symmetries) on a small 64x64 dataset with exhaustive labels, in rounds
that alternate the two precisions, so that both see the same machine; reports each round's seconds a
step (``train``'s own clock: drawing, turning, forward, backward and the optimizer, evaluation and
checkpoints excluded by their intervals) and the median ratio. This machine is shared and noisy: read
the ratio, not the seconds.

Usage::

    python benchmarks/bench_precision.py [--rounds 5] [--steps 150] [--out benchmarks/results]

Writes ``training-precision.json`` and ``training-precision.md``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import tempfile
from pathlib import Path

import torch

import learnheur
from learnheur.data import generate
from learnheur.explore import BackwardDijkstra
from learnheur.models import TrainConfig, train

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_rows  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=150, help="steps a run (each round runs both precisions)")
    ap.add_argument("--scenarios", type=int, default=60)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)

    domain = learnheur.make("DoubleIntegrator-v0", size=64, density=0.3)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        generate(
            domain, BackwardDijkstra(), scenarios=args.scenarios, seed=1, out=data, workers=1, progress=False
        )
        for r in range(args.rounds):
            order = ("fp32", "bf16") if r % 2 == 0 else ("bf16", "fp32")
            got = {}
            for precision in order:
                cfg = TrainConfig(
                    init="pretrained:double-integrator-30",
                    steps=args.steps,
                    batch_size=8,
                    eval_every=args.steps,
                    checkpoint_every=10**9,
                    augment=True,
                    calibrate=False,
                    symmetrize=False,
                    precision=precision,
                )
                summary = train(data, Path(tmp) / f"{precision}-{r}", cfg, progress=False)
                got[precision] = summary["train_seconds"] / args.steps
            rows.append(
                {
                    "round": r,
                    "fp32 ms/step": 1000 * got["fp32"],
                    "bf16 ms/step": 1000 * got["bf16"],
                    "bf16 / fp32": got["bf16"] / got["fp32"],
                }
            )
    ratio = statistics.median(row["bf16 / fp32"] for row in rows)
    cpu = platform.processor() or platform.machine()
    write_rows(
        args.out,
        "training-precision",
        "python benchmarks/bench_precision.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        rows,
        cell=lambda v: f"{v:.3f}" if isinstance(v, float) else str(v),
        notes=f"Median bf16 / fp32 time a step: **{ratio:.3f}** ({args.rounds} rounds of {args.steps} "
        f"steps of 8 maps, 64x64, {torch.get_num_threads()} threads, torch {torch.__version__}, {cpu}). "
        "Each round's first precision alternates.",
    )


if __name__ == "__main__":
    main()

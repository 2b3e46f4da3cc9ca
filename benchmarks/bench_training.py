"""Training and inference throughput of the paper's CNN on this machine.

Times optimizer steps of ``paper-cnn`` at the paper's batch size on real PHS batches (encoding
included), in both memory layouts, and a whole-map field evaluation (every free cell of a 30x30 map
in one batch), all in one process.

Usage::

    python benchmarks/bench_training.py [--steps 8] [--batch-size 1024] [--out benchmarks/results]

Writes ``training.json`` and ``training.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import learnheur
from learnheur.data import generate, load_dataset
from learnheur.explore import BackwardPHS
from learnheur.models import PaperCNN, asymmetric_loss

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--batch-size", type=int, default=1024)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    torch.set_num_threads(os.cpu_count() or 1)
    grid = learnheur.make("GridWorld-v0")
    with tempfile.TemporaryDirectory() as tmp:
        generate(grid, BackwardPHS(4.25), scenarios=64, seed=1, out=tmp, workers=1, progress=False)
        data = load_dataset(tmp)
    rng = np.random.default_rng(0)

    def batch():
        idx = rng.integers(0, len(data), args.batch_size)
        sp = data.sample_problem[idx]
        x = grid.encode_arrays({k: v[sp] for k, v in data.context.items()}, data.goal[sp], data.state[idx])
        return torch.from_numpy(x), torch.from_numpy(data.cost_to_go[idx].astype(np.float32))

    rows = []
    for layout in ("channels_last", "contiguous"):
        fmt = torch.channels_last if layout == "channels_last" else torch.contiguous_format
        torch.manual_seed(0)
        model = PaperCNN().to(memory_format=fmt)
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        times = []
        for step in range(args.steps + 2):
            t0 = time.perf_counter()
            x, y = batch()
            opt.zero_grad()
            asymmetric_loss(model(x.contiguous(memory_format=fmt)), y).backward()
            opt.step()
            if step >= 2:  # the first steps warm up the kernels
                times.append(time.perf_counter() - t0)
        step_s = float(np.median(times))
        rows.append(
            {
                "what": f"train step, {layout}",
                "seconds": round(step_s, 4),
                "samples_per_s": round(args.batch_size / step_s),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    model.eval()
    p = grid.sample_problem(np.random.default_rng(3))
    states = grid.enumerate_states(p)
    with torch.no_grad():
        x = torch.from_numpy(grid.encode(p, states))
        model(x)
        t0 = time.perf_counter()
        for _ in range(5):
            model(x)
        field_s = (time.perf_counter() - t0) / 5
    rows.append(
        {
            "what": f"whole-map field, {len(states)} free cells, one batch",
            "seconds": round(field_s, 4),
            "samples_per_s": round(len(states) / field_s),
        }
    )
    print(json.dumps(rows[-1]), flush=True)
    full = rows[0]["seconds"] * 4096
    cmd = "python benchmarks/bench_training.py " + " ".join(argv or sys.argv[1:])
    meta = {
        "command": cmd,
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "python": platform.python_version(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "paper_budget_minutes_per_network": round(full / 60, 1),
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "training.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    lines = [
        f"Command: `{cmd}` (torch {meta['torch']}, {meta['threads']} threads, {meta['date']})",
        "",
        "| what | seconds | samples/s |",
        "|---|---|---|",
    ]
    lines += [f"| {r['what']} | {r['seconds']} | {r['samples_per_s']:,} |" for r in rows]
    lines += [
        "",
        f"The paper's 4096 steps of {args.batch_size} would take about {meta['paper_budget_minutes_per_network']} "
        "minutes per network at the channels-last rate.",
    ]
    (out / "training.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""How fast one forward pass of a map-shaped model can be on this machine, by map size and mode.

The wall-clock question of the MovingAI table (a learned field per goal against Manhattan's whole
compiled search) hangs on this number. For each size, the same random input through the model
as learnheur runs it (eager, inference mode), in channels-last memory layout, and traced and frozen
by TorchScript (which folds batch norm into the convolutions); median of ``--repeat`` passes after a
warm-up, and the largest difference from the eager output.

Usage::

    python benchmarks/field_inference.py --checkpoint runs/uba-phs40000-3600 [--sizes 32,128,256,512]

Writes ``field_inference.json`` and ``field_inference.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import torch

from learnheur.models.training import load_model

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import median_time  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _median_ms(repeat: int, fn, *inputs) -> float:
    return 1e3 * median_time(repeat, fn, *inputs, warmup=True)[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a map-shaped model's run folder")
    ap.add_argument("--sizes", default="32,128,256,512")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    model, meta = load_model(args.checkpoint)
    if meta["model"].get("kind") != "field":
        raise SystemExit(f"{args.checkpoint}: not a map-shaped model")
    model.eval()
    rows = []
    gen = torch.Generator().manual_seed(0)
    for n in (int(v) for v in args.sizes.split(",")):
        x = (torch.rand(1, model.in_channels, n, n, generator=gen) < 0.3).float()
        h = torch.rand(1, 1, n, n, generator=gen) * n
        with torch.inference_mode():
            ref = model(x, h)
            eager = _median_ms(args.repeat, model, x, h)
            xc, hc = (t.contiguous(memory_format=torch.channels_last) for t in (x, h))
            model.to(memory_format=torch.channels_last)
            last = _median_ms(args.repeat, model, xc, hc)
            diff_last = float((model(xc, hc) - ref).abs().max())
            model.to(memory_format=torch.contiguous_format)
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # tracing warns about the shape checks in forward
            frozen = torch.jit.freeze(torch.jit.trace(model, (x, h)))
            jit = _median_ms(args.repeat, frozen, x, h)
            diff_jit = float((frozen(x, h) - ref).abs().max())
        rows.append(
            {
                "size": n,
                "eager_ms": eager,
                "channels_last_ms": last,
                "jit_freeze_ms": jit,
                "channels_last_max_diff": diff_last,
                "jit_freeze_max_diff": diff_jit,
                "value_scale": float(ref.abs().mean()),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/field_inference.py " + " ".join(argv if argv is not None else sys.argv[1:])
    info = {"command": cmd, "threads": torch.get_num_threads(), "torch": torch.__version__}
    (out / "field_inference.json").write_text(json.dumps({**info, "rows": rows}, indent=2) + "\n")
    lines = [
        f"`{cmd}` ({info['threads']} threads, torch {info['torch']}; median of {args.repeat} passes, one map)",
        "",
        "| map size | eager ms | channels-last ms | TorchScript frozen ms | largest difference from eager (mean value) |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['size']}x{r['size']} | {r['eager_ms']:.1f} | {r['channels_last_ms']:.1f} | {r['jit_freeze_ms']:.1f} | "
            f"{max(r['channels_last_max_diff'], r['jit_freeze_max_diff']):.1e} ({r['value_scale']:.0f}) |"
        )
    (out / "field_inference.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Dataset size against k_expl on the paper's setting (531 scenarios, 30x30, 33 %, 4-connected).

Usage::

    python benchmarks/dataset_sizes.py [--scenarios 531] [--seed 1] [--out benchmarks/results]

Writes ``dataset_sizes.json`` and ``dataset_sizes.md``. The paper reports 12,007 optimal-path and
122,449 PHS samples (its k_expl is not stated).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import learnheur
from learnheur.data import generate
from learnheur.explore import BackwardDijkstra, BackwardPHS, OptimalPath

REPO = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=531)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    domain = learnheur.make("GridWorld-v0")
    explorers = (
        [OptimalPath()] + [BackwardPHS(k) for k in (1, 1.5, 2, 3, 4, 4.25, 5, 8)] + [BackwardDijkstra()]
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, ex in enumerate(explorers):
            t0 = time.perf_counter()
            m = generate(
                domain,
                ex,
                scenarios=args.scenarios,
                seed=args.seed,
                out=Path(tmp) / str(i),
                workers=args.workers,
                progress=False,
            )
            rows.append(
                {
                    "explorer": repr(ex),
                    "samples": m["samples"],
                    "exact_samples": m["exact_samples"],
                    "seconds": round(time.perf_counter() - t0, 2),
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    base = rows[0]["samples"]
    for r in rows:
        r["ratio_to_optimal_path"] = round(r["samples"] / base, 2)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/dataset_sizes.py " + " ".join(argv or sys.argv[1:])
    (out / "dataset_sizes.json").write_text(json.dumps({"command": cmd, "rows": rows}, indent=2) + "\n")
    lines = [
        f"Command: `{cmd}`; GridWorld-v0 defaults, {args.scenarios} scenarios, seed {args.seed}.",
        "",
        "| explorer | samples | exact (CLOSED) | x optimal-path | seconds |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['explorer']} | {r['samples']:,} | {r['exact_samples']:,} | {r['ratio_to_optimal_path']} | {r['seconds']} |"
        for r in rows
    ]
    (out / "dataset_sizes.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Choose each learned model's inflation factor from ``di_benchmark.py`` validation runs.

The rule of ``docs/studies/double-integrator.md``: among a model's factors, those whose mean cost
ratio to the optimum has its one-sided 90 % upper bound (mean + 1.28 standard errors over the
problems, the library's :func:`~learnheur.experiments.calibrate.cost_ratio_bound`) within
``--budget``; of those, the one with the fewest total expansions. Run it on
validation results only (the test problems are evaluated once, with the factor chosen here).

Usage::

    python benchmarks/di_choose.py VAL_DIR_OR_JSON [...] [--budget 1.01]

Prints, per results file and model, every factor's expansions (x ``h_adm``), mean cost, its bound,
wall-clock on all and on the long problems (x ``h_adm``), and the choice.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

from learnheur.experiments.calibrate import choose_factor, cost_ratio_bound

#: The one-sided confidence of the cost bound (the study's 90 %).
CONFIDENCE = 0.9

_ROW = re.compile(r"^learned (?P<model>\S+) x(?P<factor>[0-9.]+), clip \[(?P<clip>[^\]]+)\]")


def factor_rows(result: dict) -> list[dict]:
    """One row per learned row, in :func:`~learnheur.experiments.calibrate.calibrate_inflation`'s
    table keys (``factor``, ``expanded_total``, ``cost_ratio_mean``, ``cost_ratio_bound`` at 90 %) and
    model, clip, expansions and wall-clock as ratios to ``h_adm`` (all problems, and the long ones
    where the run reported them)."""
    pp = result["per_problem"]
    opt = np.asarray(pp["h_adm"]["cost"], dtype=float)
    h_exp = float(np.sum(pp["h_adm"]["expanded"]))
    h_time = float(np.sum(pp["h_adm"]["time_s"]))
    long_s = {r["heuristic"]: (r.get("long") or {}).get("time_s") for r in result["rows"]}
    out = []
    for name, v in pp.items():
        m = _ROW.match(name)
        if not m:
            continue
        mean, _, bound = cost_ratio_bound((np.asarray(v["cost"], dtype=float) / opt).tolist(), CONFIDENCE)
        out.append(
            {
                "model": m["model"],
                "factor": float(m["factor"]),
                "clip": m["clip"],
                "expanded_total": int(np.sum(v["expanded"])),
                "expanded": float(np.sum(v["expanded"])) / h_exp,
                "cost_ratio_mean": mean,
                "cost_ratio_bound": bound,
                "time": float(np.sum(v["time_s"])) / h_time,
                "time_long": None if long_s.get(name) is None else long_s[name] / long_s["h_adm"],
            }
        )
    return out


def choose(rows: list[dict], budget: float) -> dict[str, dict | None]:
    """Per model (and clip): the row :func:`~learnheur.experiments.calibrate.choose_factor` picks, or
    None where no factor keeps the bound."""
    chosen: dict[str, dict | None] = {}
    for key in sorted({(r["model"], r["clip"]) for r in rows}):
        best, met = choose_factor([r for r in rows if (r["model"], r["clip"]) == key], budget)
        chosen[f"{key[0]} [{key[1]}]"] = best if met else None
    return chosen


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", help="di_benchmark.py --out folders or their results.json")
    ap.add_argument("--budget", type=float, default=1.01)
    args = ap.parse_args(argv)
    for path in args.results:
        p = Path(path)
        result = json.loads((p / "results.json" if p.is_dir() else p).read_text())
        rows = factor_rows(result)
        print(
            f"## {path} ({result['params'].get('family')}, {result['problems']} problems, seed {result['seed']})"
        )
        for r in sorted(rows, key=lambda r: (r["model"], r["clip"], r["factor"])):
            long = "" if r["time_long"] is None else f", long {r['time_long']:.3f}"
            print(
                f"  {r['model']} x{r['factor']:g} [{r['clip']}]: expansions {r['expanded']:.3f}, cost "
                f"{r['cost_ratio_mean']:.4f} (bound {r['cost_ratio_bound']:.4f}), wall {r['time']:.3f}{long}"
            )
        for key, r in choose(rows, args.budget).items():
            print(f"  chosen for {key}: " + (f"x{r['factor']:g}" if r else "none within the budget"))


if __name__ == "__main__":
    main()

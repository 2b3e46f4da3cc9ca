"""Highway-v0 baselines: what a learned heuristic has to beat on procedural traffic.

On ``--problems`` fresh scenarios (seed ``--seed``), A* in the compiled engine with ``h_adm`` (the
traffic-blind minimum time), weighted A* at eps 2, the traffic-aware any-lane bound
(:class:`learnheur_driving.bounds.AnyLaneBound`) and its weighted form, Dijkstra, the clipped oracle
(exhaustive backward search from the goal region, whose time is reported) and, per
``--checkpoint``, the learned field clipped to ``[h_adm, eps * h_adm]``, raw (x1) and with the
factor its run chose on validation problems (``calibration.json``): total expansions against
``h_adm``'s, mean and worst cost over the optimum, and wall-clock including each heuristic's set-up
(the field's forward pass, the oracle's search). Every cost is checked against Dijkstra's. The
lattice's transition arrays, the same for every heuristic, are built before timing, one problem at
a time: each is built, timed with every row and dropped.

Usage::

    python benchmarks/highway_benchmark.py [--problems 100] [--seed 5000] [--density 1.5] \
        [--checkpoint runs/highway] [--goal-distance 100 --horizon 30]

Writes ``highway.json`` and ``highway.md`` (``--out-name``) to ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data.generation import scenario_rng
from learnheur.heuristics import (
    BoundedHeuristic,
    LearnedHeuristic,
    OracleHeuristic,
    WeightedHeuristic,
    ZeroHeuristic,
)

REPO = Path(__file__).resolve().parents[1]
from learnheur_driving.bounds import CACHE_KEY as ANY_LANE_CACHE  # noqa: E402
from learnheur_driving.bounds import AnyLaneBound  # noqa: E402

_LEARNED: dict = {}


@dataclasses.dataclass(frozen=True)
class _Done:
    """What the tables read of a search (a result would keep its problem's lattice alive)."""

    cost: float
    expanded: int


def _learned(ck: str, factor: float, clip: str = "h_adm") -> LearnedHeuristic:
    """One heuristic per run, factor and clip: its fields are cached per problem, each made once and
    timed."""
    key = (ck, factor, clip)
    if key not in _LEARNED:
        _LEARNED[key] = LearnedHeuristic(ck, inflation=factor, clip=clip)
    return _LEARNED[key]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=100)
    ap.add_argument("--seed", type=int, default=5000)
    ap.add_argument("--density", type=float, default=1.0)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--goal-distance", type=int, default=100)
    ap.add_argument("--horizon", type=int, default=30)
    ap.add_argument("--checkpoint", action="append", default=[])
    ap.add_argument(
        "--long", type=int, default=0, help="also report the problems where h_adm expands this many"
    )
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    ap.add_argument("--out-name", default="highway", help="file stem of the results")
    args = ap.parse_args(argv)
    hw = learnheur.make(
        "Highway-v0", density=args.density, goal_distance=args.goal_distance, horizon=args.horizon
    )
    problems = [hw.sample_problem(scenario_rng(args.seed, i)) for i in range(args.problems)]
    runs = {
        "dijkstra": lambda p: learnheur.astar(hw, p, ZeroHeuristic()),
        "h_adm": lambda p: learnheur.astar(hw, p),
        f"weighted A* (w = {args.eps:g})": lambda p: learnheur.astar(hw, p, weight=args.eps),
        "any-lane bound (traffic-aware, admissible)": lambda p: learnheur.astar(hw, p, AnyLaneBound()),
        f"weighted any-lane bound (w = {args.eps:g})": lambda p: learnheur.astar(
            hw, p, WeightedHeuristic(args.eps, AnyLaneBound())
        ),
        "oracle (clipped, backward search included)": lambda p: learnheur.astar(
            hw, p, BoundedHeuristic(OracleHeuristic(), args.eps)
        ),
    }
    for ck in args.checkpoint:
        name = Path(ck).name
        # the run's field builds on the bound its encoder names: the same lattice, that field base
        base = _learned(ck, 1.0).metadata["encoder"].get("base", "h_adm")
        dom = learnheur.make("Highway-v0", **{**hw.params(), "field_base": base})
        # the clip [h_adm, eps h_adm], and where the field builds on a stronger bound also the clip
        # [base, eps base] (LearnedHeuristic(clip="base")), each at x1 and at its validation factor
        for clip in ("h_adm", "base") if base != "h_adm" else ("h_adm",):
            tag = "" if clip == "h_adm" else ", clip [base, eps base]"
            cal = Path(ck) / ("calibration.json" if clip == "h_adm" else "calibration-base.json")
            factors = {1.0: ""}
            if cal.is_file():
                f = float(json.loads(cal.read_text())["factor"])
                factors[f] = (factors.get(f, "") + " (chosen on validation)").strip()
            for f, why in factors.items():
                label = f"learned {name} x{f:g}{tag}" + (f" {why}" if why else "")
                runs[label] = lambda p, ck=ck, f=f, clip=clip, dom=dom: learnheur.astar(
                    dom, p, BoundedHeuristic(_learned(ck, f, clip), args.eps)
                )
    warm = hw.sample_problem(scenario_rng(args.seed + 1_000_000, 0))  # torch and numba warm up here
    for fn in runs.values():
        fn(warm)
    del warm
    out = {name: {"s": 0.0, "res": [], "per": []} for name in runs}
    for p in problems:
        # One problem held at a time, as a planner holds its scenario: both lattices built before
        # timing, every row timed on it, then the problem and its caches dropped. (Holding all of
        # them, several GB of graphs, made every fresh array's page faults cost more as the process
        # grew, and most for the rows that allocate per problem.)
        hw.array_graph(p)
        hw.array_graph(p, direction="backward")
        for name, fn in runs.items():
            p.cache.pop(ANY_LANE_CACHE, None)  # each row pays for its own any-lane table
            t0 = time.perf_counter()
            r = fn(p)
            secs = time.perf_counter() - t0
            out[name]["res"].append(_Done(r.cost, r.expanded))
            out[name]["per"].append(secs)
            out[name]["s"] += secs
        p.cache.clear()
    opt = np.array([r.cost for r in out["dijkstra"]["res"]])
    base = sum(r.expanded for r in out["h_adm"]["res"])
    rows = []
    for name, o in out.items():
        cost = np.array([r.cost for r in o["res"]])
        assert np.all(cost >= opt - 1e-9) and np.all(cost <= args.eps * opt + 1e-9), name
        ratio = cost / opt
        rows.append(
            {
                "heuristic": name,
                "expanded_total": int(sum(r.expanded for r in o["res"])),
                "expanded_vs_h_adm": sum(r.expanded for r in o["res"]) / base,
                "cost_mean": float(ratio.mean()),
                "cost_max": float(ratio.max()),
                "optimal_pct": float(100 * np.mean(ratio <= 1 + 1e-9)),
                "seconds": o["s"],
                "per_problem": {"expanded": [r.expanded for r in o["res"]], "seconds": o["per"]},
            }
        )
    t_h = next(r["seconds"] for r in rows if r["heuristic"] == "h_adm")
    cmd = (
        "python benchmarks/highway_benchmark.py " + " ".join(argv if argv is not None else sys.argv[1:])
    ).strip()
    path = Path(args.out)
    path.mkdir(parents=True, exist_ok=True)
    stem = args.out_name
    (path / f"{stem}.json").write_text(
        json.dumps({"command": cmd, "params": hw.params(), "rows": rows}, indent=2) + "\n"
    )
    lines = [
        f"# Highway-v0: {args.problems} procedural scenarios (seed {args.seed}), eps {args.eps:g}, "
        f"road {args.goal_distance} cells, horizon {args.horizon}, density {args.density:g}",
        "",
        f"`{cmd}`",
        "",
        "| heuristic | expansions (total) | x h_adm | mean cost / optimal | max | optimal % | wall-clock s | x h_adm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['heuristic']} | {r['expanded_total']:,} | {r['expanded_vs_h_adm']:.3f} | {r['cost_mean']:.4f} | "
            f"{r['cost_max']:.3f} | {r['optimal_pct']:.0f} | {r['seconds']:.3f} | {r['seconds'] / t_h:.2f} |"
        )
    if args.long:  # the problems where h_adm's search is long: where the field's one pass may pay
        h_row = next(r for r in rows if r["heuristic"] == "h_adm")["per_problem"]
        long = np.array(h_row["expanded"]) >= args.long
        lines += [
            "",
            f"Problems where h_adm expands {args.long:,} states or more: {int(long.sum())} of {len(problems)}",
            "",
            "| heuristic | expansions x h_adm | wall-clock s | x h_adm |",
            "|---|---|---|---|",
        ]
        if long.any():
            h_e = np.array(h_row["expanded"])[long].sum()
            h_s = np.array(h_row["seconds"])[long].sum()
            for r in rows:
                e = np.array(r["per_problem"]["expanded"])[long].sum()
                sec = np.array(r["per_problem"]["seconds"])[long].sum()
                lines.append(f"| {r['heuristic']} | {e / h_e:.3f} | {sec:.3f} | {sec / h_s:.2f} |")
    (path / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

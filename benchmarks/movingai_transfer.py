"""Transfer to maps never trained on: a learned field with and without its per-map safeguard, on the
shared MovingAI maps, against Manhattan and weighted A* at the same eps.

For each map, ``--queries`` queries spread over its ``.scen`` file (the test: neither training nor the
safeguard ever sees them), 4-connected, A* in the compiled engine with

* ``manhattan``: ``h_adm``; its costs are checked against an exact breadth-first search;
* ``weighted``: weighted A* with weight ``eps`` (the practitioner's baseline at the same bound);
* ``learned``: ``clip(s * field, h_adm, eps * h_adm)``, ``s`` the model's recorded inflation;
* ``safeguard``: :class:`learnheur.heuristics.Safeguarded` at ``eps``: a trial of random queries of
  the map (seeded by its hash) picks the inflation, a weighted Manhattan (``--weights``) or Manhattan
  itself; its time is reported;
* with ``--landmarks K``: ``landmarks``, the differential heuristic on ``K`` landmarks (admissible,
  the best hand-made bound on a fixed map; its per-map preprocessing is reported apart),
  ``weighted_landmarks`` (weighted A* on it at ``eps``) and ``safeguard_landmarks`` (the safeguard
  built on it: factors clipped to ``[landmarks, eps * landmarks]``, the bound and its weights as
  candidates).

Every cost is checked to be within eps of the optimum. Ratios are total expansions over Manhattan's
on the same queries; the last rows are geometric means over the maps.

Usage::

    python benchmarks/movingai_transfer.py --checkpoint pretrained:gridworld-4 [--queries 64 --eps 2]

Writes ``movingai_transfer-<name>.json`` and ``.md`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import DifferentialHeuristic, LearnedHeuristic, Safeguarded, WeightedHeuristic
from learnheur.heuristics.safeguard import DEFAULT_WEIGHTS

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import DATA, bfs, scen_of  # noqa: E402
from bench_search import MAPS as SEARCH_MAPS  # noqa: E402

#: Every shared map: the empty one (where Manhattan is exact), then bench_search's, smallest first.
MAPS = ["mapf/empty-32-32.map", *SEARCH_MAPS]


def load(spec: str) -> LearnedHeuristic:
    return LearnedHeuristic(spec)  # a run folder, or "pretrained:NAME" (named so)


def exact_costs(occ, problems):
    """Optimal 4-connected costs by breadth-first search from each distinct start."""
    by_start: dict = {}
    out = []
    for p in problems:
        if p.start not in by_start:
            by_start[p.start] = bfs(occ, p.start)
        out.append(float(by_start[p.start][p.goal]))
    return np.array(out)


def geomean(xs):
    xs = [x for x in xs if x > 0]
    return float(math.exp(np.mean(np.log(xs)))) if xs else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--checkpoint", required=True, help="a run folder or pretrained:NAME (GridWorld-v0, 4-connected)"
    )
    ap.add_argument("--queries", type=int, default=64)
    ap.add_argument("--eps", type=float, default=2.0)
    ap.add_argument("--target-cost", type=float, default=1.01, help="the safeguard's mean-cost budget")
    ap.add_argument("--maps", help="comma-separated subset (paths under movingai/)")
    ap.add_argument(
        "--weights",
        default=",".join(f"{w:g}" for w in DEFAULT_WEIGHTS),
        help="weights of weighted Manhattan the safeguard's trial also tries ('' for none)",
    )
    ap.add_argument("--landmarks", type=int, default=0, help="also the differential heuristic on K landmarks")
    ap.add_argument("--tag", default="", help="suffix of the output files")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    args = ap.parse_args(argv)
    grid = learnheur.make("GridWorld-v0")
    learned = load(args.checkpoint)
    weights = tuple(float(w) for w in args.weights.split(",") if w.strip())
    # the safeguard on Manhattan (bound=None), as first built; the landmark rows build it on landmarks
    guard = Safeguarded(learned, args.eps, target_cost=args.target_cost, weights=weights, bound=None)
    bounded = learned.bounded(args.eps)
    dh = DifferentialHeuristic(args.landmarks) if args.landmarks else None
    if dh is not None:
        guard_dh = Safeguarded(learned, args.eps, target_cost=args.target_cost, weights=weights, bound=dh)
    rows = []
    for m in args.maps.split(",") if args.maps else MAPS:
        problems = grid.problems_from_scen(DATA / scen_of(m), DATA / m)
        pick = np.linspace(0, len(problems) - 1, args.queries).round().astype(int)
        problems = [problems[i] for i in pick]
        occ = problems[0].context["occupancy"]
        opt = exact_costs(occ, problems)
        base = learnheur.astar_many(grid, problems)
        assert np.array_equal(base.cost, opt), m
        weighted = learnheur.astar_many(grid, problems, weight=args.eps)
        t0 = time.perf_counter()
        decision = guard.decision(grid, problems[0])
        trial_s = time.perf_counter() - t0
        mine = [learnheur.astar(grid, p, bounded) for p in problems]
        safe = [learnheur.astar(grid, p, guard) for p in problems]
        row = {"map": m, "size": list(occ.shape), "queries": len(problems)}
        row["manhattan_expanded_mean"] = float(base.expanded.mean())
        made = [
            ("weighted", weighted.cost, weighted.expanded),
            ("learned", np.array([r.cost for r in mine]), np.array([r.expanded for r in mine])),
            ("safeguard", np.array([r.cost for r in safe]), np.array([r.expanded for r in safe])),
        ]
        if dh is not None:
            t0 = time.perf_counter()
            dh.prepare(grid, problems[0])
            row["landmarks_prep_s"] = round(time.perf_counter() - t0, 3)
            t0 = time.perf_counter()
            marks = learnheur.astar_many(grid, problems, dh)  # per-goal tables included
            row["landmarks_s"] = round(time.perf_counter() - t0, 4)
            t0 = time.perf_counter()
            learnheur.astar_many(grid, problems)
            row["manhattan_s"] = round(time.perf_counter() - t0, 4)
            wmarks = learnheur.astar_many(grid, problems, WeightedHeuristic(args.eps, dh))
            t0 = time.perf_counter()
            decision_dh = guard_dh.decision(grid, problems[0])
            row["safeguard_landmarks_trial_s"] = round(time.perf_counter() - t0, 2)
            row["safeguard_landmarks_choice"] = decision_dh["choice"]
            safe_dh = [learnheur.astar(grid, p, guard_dh) for p in problems]
            made += [
                ("landmarks", marks.cost, marks.expanded),
                ("weighted_landmarks", wmarks.cost, wmarks.expanded),
                (
                    "safeguard_landmarks",
                    np.array([r.cost for r in safe_dh]),
                    np.array([r.expanded for r in safe_dh]),
                ),
            ]
            assert np.array_equal(marks.cost, opt), m  # admissible: optimal
        for name, costs, expanded in made:
            assert np.all(costs <= args.eps * opt + 1e-9) and np.all(costs >= opt - 1e-9), (m, name)
            ratio = np.where(opt > 0, costs / np.maximum(opt, 1e-12), 1.0)
            row[f"{name}_ratio"] = float(expanded.sum() / base.expanded.sum())
            row[f"{name}_cost_mean"] = float(ratio.mean())
            row[f"{name}_cost_max"] = float(ratio.max())
        row["safeguard_factor"] = decision["factor"]
        row["safeguard_weight"] = decision.get("weight")
        row["safeguard_trial_ratio"] = decision["expansion_ratio"]
        row["safeguard_trial_s"] = round(trial_s, 2)
        rows.append(row)
        print(json.dumps(row), flush=True)
    kinds = ("weighted", "learned", "safeguard") + (
        ("landmarks", "weighted_landmarks", "safeguard_landmarks") if dh is not None else ()
    )
    summary = {k: geomean([r[f"{k}_ratio"] for r in rows]) for k in kinds}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/movingai_transfer.py " + " ".join(argv if argv is not None else sys.argv[1:])
    tag = Path(args.checkpoint.split(":", 1)[-1]).name + (f"-{args.tag}" if args.tag else "")
    meta = {
        "command": cmd,
        "eps": args.eps,
        "checkpoint": args.checkpoint,
        "inflation": learned.inflation,
        "safeguard": guard.settings(),
        "landmarks": args.landmarks,
    }
    (out / f"movingai_transfer-{tag}.json").write_text(
        json.dumps({"meta": meta, "rows": rows, "geomean": summary}, indent=2) + "\n"
    )
    lines = [
        f"`{cmd}` (eps {args.eps:g}, 4-connected, {args.queries} `.scen` queries per map, every cost checked "
        f"against BFS; learned = recorded inflation x{learned.inflation:g})",
        "",
        "| map | size | Manhattan expansions (mean) | weighted A* (w = eps) | learned | learned + safeguard "
        "| safeguard's choice (trial ratio, s) |",
        "|---|---|---|---|---|---|---|",
    ]

    def cell(r, k):
        return f"{r[f'{k}_ratio']:.3f} @ {r[f'{k}_cost_mean']:.4f} ({r[f'{k}_cost_max']:.3f})"

    for r in rows:
        choice = "h_adm" if r["safeguard_factor"] is None else f"x{r['safeguard_factor']:g}"
        if r.get("safeguard_weight") is not None:
            choice = f"h_adm w{r['safeguard_weight']:g}"
        lines.append(
            f"| {r['map']} | {r['size'][0]}x{r['size'][1]} | {r['manhattan_expanded_mean']:,.0f} | {cell(r, 'weighted')} "
            f"| {cell(r, 'learned')} | {cell(r, 'safeguard')} | {choice} ({r['safeguard_trial_ratio']:.3f}, {r['safeguard_trial_s']:.1f}) |"
        )
    lines += [
        "",
        "Cells: total expansions / Manhattan's @ mean cost / optimal (max). Geometric mean of the expansion "
        f"ratios over {len(rows)} maps: weighted A* {summary['weighted']:.3f}, learned {summary['learned']:.3f}, "
        f"learned + safeguard {summary['safeguard']:.3f}.",
    ]
    if dh is not None:
        lines += [
            "",
            f"With the differential heuristic on {args.landmarks} landmarks (cells as above; preprocessing per "
            "map, then wall-clock of all the map's queries in one `astar_many` call, per-goal tables included, "
            "against Manhattan's):",
            "",
            "| map | landmarks | weighted landmarks (w = eps) | safeguard on landmarks | its choice (trial s) "
            "| preprocessing s | wall-clock s, landmarks / Manhattan |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            lines.append(
                f"| {r['map']} | {cell(r, 'landmarks')} | {cell(r, 'weighted_landmarks')} | {cell(r, 'safeguard_landmarks')} "
                f"| {r['safeguard_landmarks_choice']} ({r['safeguard_landmarks_trial_s']:.1f}) | {r['landmarks_prep_s']:.2f} "
                f"| {r['landmarks_s']:.3f} / {r['manhattan_s']:.3f} |"
            )
        lines += [
            "",
            f"Geometric means: landmarks {summary['landmarks']:.3f}, weighted landmarks "
            f"{summary['weighted_landmarks']:.3f}, safeguard on landmarks {summary['safeguard_landmarks']:.3f}.",
        ]
    (out / f"movingai_transfer-{tag}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

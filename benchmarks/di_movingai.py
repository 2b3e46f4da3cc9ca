"""DoubleIntegrator-v0 on windows of the shared MovingAI maps: test problems only.

Models are trained on procedural maps (``learnheur generate --domain DoubleIntegrator-v0 -p
family=...``); the real maps are never trained or tuned on. Each shared map at least ``--size`` cells
in both directions gives ``--crops`` square windows of that size (offsets drawn from ``--seed``; one
for a map of exactly that size) and ``--problems`` problems shared among its windows: two free
cells, 4-connected, both at rest (as ``sample_problem`` draws them). Every heuristic of ``di_benchmark.py`` runs on every problem in the compiled engine;
every cost is checked against ``eps`` times the optimum (``h_adm``'s). With ``--landmarks K``, a
window's problems share one map (one graph, one landmark table) and two rows more run: the landmark
bound on ``K`` landmarks over the obstacle-aware bound (``DifferentialHeuristic(K,
lower=ObstacleAwareBound())``, admissible) and weighted A* on it at ``eps``; its per-window
preprocessing (``2K + 1`` exhaustive searches) runs before timing and is reported apart.

Usage::

    python benchmarks/di_movingai.py --checkpoint runs/di128-mixed-ft-2400 --size 256 \\
        --crops 2 --problems 20 --seed 7000 --out benchmarks/results/di/movingai-256

Writes ``results.json`` and ``results.md`` under ``--out``. Run it alone on the machine (it times).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import learnheur
from learnheur.heuristics import DifferentialHeuristic, LearnedHeuristic, Safeguarded, WeightedHeuristic
from learnheur_gridworld.maps import load_movingai_map
from learnheur_kinodynamic.bounds import ObstacleAwareBound

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import DATA  # noqa: E402
from di_benchmark import add_heuristic_args, heuristic_rows, run_rows, summarize  # noqa: E402

#: Every shared MovingAI map, smallest first (by file size, then name).
MAPS = [
    str(p.relative_to(DATA)) for p in sorted(DATA.glob("*/*.map"), key=lambda p: (p.stat().st_size, p.name))
]


def crops(occ: np.ndarray, size: int, count: int, rng: np.random.Generator):
    """``count`` windows ``size`` x ``size`` of ``occ`` at random offsets (the whole map if it fits)."""
    h, w = occ.shape
    for _ in range(count if (h, w) != (size, size) else 1):
        r0, c0 = int(rng.integers(0, h - size + 1)), int(rng.integers(0, w - size + 1))
        yield (r0, c0), occ[r0 : r0 + size, c0 : c0 + size]


def problems_on(di, occ: np.ndarray, count: int, rng: np.random.Generator, tries: int = 10_000, share=False):
    """``count`` problems on ``occ``: free start and goal cells, 4-connected, both at rest (with
    ``share``, made from the first by ``with_endpoints``: one problem cache, so one graph)."""
    from learnheur_kinodynamic.double_integrator import _connected4

    free = np.argwhere(~occ)
    made = []
    for _ in range(tries):
        if len(made) == count or len(free) < 2:
            break
        i, j = rng.choice(len(free), size=2, replace=False)
        a, b = tuple(map(int, free[i])), tuple(map(int, free[j]))
        if _connected4(occ, a, b):
            p = di.problem(occ, a, b)
            made.append(made[0].with_endpoints(p.start, p.goal) if share and made else p)
    return made


def _choice(d: dict) -> str:
    """A safeguard decision in words: ``x1.1``, ``base``, ``w1.05 on base`` or ``h_adm``."""
    if d["factor"] is not None:
        return f"x{d['factor']:g}"
    if d.get("weight") is not None:
        return f"w{d['weight']:g} on {d['bound']}"
    return d["bound"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--crops", type=int, default=2, help="windows per map larger than --size")
    ap.add_argument("--problems", type=int, default=20, help="problems per map, shared among its windows")
    ap.add_argument("--max-speed", type=int, default=2)
    ap.add_argument("--seed", type=int, default=7000)
    ap.add_argument("--maps", help="comma-separated subset of the maps (paths under movingai/)")
    add_heuristic_args(ap)
    ap.add_argument(
        "--safeguard",
        type=lambda t: [float(x) for x in t.split(",")],
        help="also each checkpoint behind a per-map safeguard (Safeguarded, clip base) trying these "
        "factors; its trial runs once per window before timing and is reported apart",
    )
    ap.add_argument(
        "--landmarks",
        type=int,
        default=0,
        help="also the landmark bound on K landmarks over the obstacle-aware bound",
    )
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    args.clip = args.clip or ["base"]

    di = learnheur.make("DoubleIntegrator-v0", size=args.size, max_speed=args.max_speed)
    rows_made = [(name, make()) for name, make in heuristic_rows(args, args.eps)]
    marks = None
    if args.landmarks:
        marks = DifferentialHeuristic(args.landmarks, lower=ObstacleAwareBound())
        rows_made += [
            (f"landmarks ({args.landmarks}) on obstacle-aware", marks),
            (f"weighted landmarks on obstacle-aware (eps {args.eps:g})", WeightedHeuristic(args.eps, marks)),
        ]
    guards = []
    for ck in args.checkpoint if args.safeguard else []:
        inner = LearnedHeuristic(ck, inflation=1.0, clip="base")
        guard = Safeguarded(inner, args.eps, factors=args.safeguard)
        guards.append(guard)
        rows_made.append((f"learned {Path(ck).name} + safeguard (factors {args.safeguard})", guard))
    rng = np.random.default_rng(args.seed)
    per_map, warm = [], di.sample_problem(np.random.default_rng(args.seed + 10**6))
    for m in args.maps.split(",") if args.maps else MAPS:
        occ = load_movingai_map(DATA / m)
        if min(occ.shape) < args.size:
            continue
        problems, where = [], []
        windows = list(crops(occ, args.size, args.crops, rng))
        for k, (at, crop) in enumerate(windows):
            share = args.problems // len(windows) + (k < args.problems % len(windows))
            made = problems_on(di, crop, share, rng, share=marks is not None)
            problems += made
            where += [at] * len(made)
        print(f"{m}: {len(problems)} problems", flush=True)
        prep = []
        for at in sorted(set(where)) if marks is not None else []:  # each window's tables, before timing
            t0 = time.perf_counter()
            tables = marks.prepare(di, problems[where.index(at)])
            prep.append(
                {
                    "window": at,
                    "s": round(time.perf_counter() - t0, 2),
                    "mbytes": round(tables.nbytes / 2**20),
                }
            )
            print(f"  landmarks at {at}: {prep[-1]['s']} s, {prep[-1]['mbytes']} MB", flush=True)
        decisions = []
        for guard in guards:  # each window's trial, once, before timing
            for at in sorted(set(where)):
                first = problems[where.index(at)]
                t0 = time.perf_counter()
                d = guard.decision(di, first)
                decisions.append(
                    {
                        "heuristic": guard.name,
                        "window": at,
                        "choice": _choice(d),
                        "trial_s": round(time.perf_counter() - t0, 2),
                        "tried": d["tried"],
                    }
                )
                print(f"  {guard.name} at {at}: {decisions[-1]['choice']} ({decisions[-1]['trial_s']} s)")
        results, _, states, _ = run_rows(di, problems, rows_made, warm=warm, log=lambda _: None)
        warm = None
        rows, per_problem = summarize(results, args.eps)
        per_map.append(
            {
                "map": m,
                "windows": sorted(set(where)),
                "states": int(np.mean(states)),
                "rows": rows,
                "per_problem": per_problem,
                "safeguard": decisions,
                "landmarks": prep,
            }
        )
        for r in rows:
            print(
                f"  {r['heuristic']:60s} {r['expanded_ratio']:.3f} cost {r['cost_mean']:.4f} "
                f"wall {r['time_ratio']:.3f}",
                flush=True,
            )
    names = [r["heuristic"] for r in per_map[0]["rows"]]
    summary = []
    for k, name in enumerate(names):
        e = np.array([pm["rows"][k]["expanded_ratio"] for pm in per_map])
        t = np.array([pm["rows"][k]["time_ratio"] for pm in per_map])
        c = np.array([pm["rows"][k]["cost_mean"] for pm in per_map])
        summary.append(
            {
                "heuristic": name,
                "expanded_geomean": float(np.exp(np.log(e).mean())),
                "time_geomean": float(np.exp(np.log(t).mean())),
                "cost_mean_worst": float(c.max()),
                "maps_fewer_expansions": int((e < 1).sum()),
                "maps_faster": int((t < 1).sum()),
            }
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python benchmarks/di_movingai.py " + " ".join(sys.argv[1:] if argv is None else argv)
    meta = {
        "domain": "DoubleIntegrator-v0",
        "params": di.params(),
        "seed": args.seed,
        "eps": args.eps,
        "crops": args.crops,
        "problems_per_crop": args.problems,
        "checkpoints": args.checkpoint,
        "command": cmd,
    }
    (out / "results.json").write_text(json.dumps({**meta, "maps": per_map, "summary": summary}, indent=1))
    lines = [
        f"# DoubleIntegrator-v0 on {args.size}x{args.size} windows of the shared MovingAI maps "
        f"(test problems, seed {args.seed}), v_max {args.max_speed}, eps {args.eps:g}",
        "",
        f"`{cmd}`",
        "",
        "Per map: expansions x h_adm / mean cost over the optimum / wall-clock x h_adm (every per-goal "
        "cost included; graphs built before timing).",
        "",
        "| heuristic | "
        + " | ".join(f"{pm['map']} ({len(pm['per_problem'][names[0]]['cost'])})" for pm in per_map)
        + " | geomean expansions | geomean wall | worst mean cost |",
        "|---|" + "---|" * (len(per_map) + 3),
    ]
    for k, name in enumerate(names):
        cells = [
            f"{pm['rows'][k]['expanded_ratio']:.3f} / {pm['rows'][k]['cost_mean']:.4f} / "
            f"{pm['rows'][k]['time_ratio']:.2f}"
            for pm in per_map
        ]
        s = summary[k]
        lines.append(
            f"| {name} | " + " | ".join(cells) + f" | {s['expanded_geomean']:.3f} | "
            f"{s['time_geomean']:.2f} | {s['cost_mean_worst']:.4f} |"
        )
    made = [(pm["map"], d) for pm in per_map for d in pm["safeguard"]]
    if made:
        lines += ["", "Safeguard decisions (one trial per window, before timing; not counted above):", ""]
        lines += [
            f"- {m} at {tuple(d['window'])}, {d['heuristic']}: {d['choice']} ({d['trial_s']} s)"
            for m, d in made
        ]
    prepared = [(pm["map"], d) for pm in per_map for d in pm.get("landmarks", [])]
    if prepared:
        lines += ["", "Landmark tables (per window, before timing; not counted above):", ""]
        lines += [f"- {m} at {tuple(d['window'])}: {d['s']} s, {d['mbytes']} MB" for m, d in prepared]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

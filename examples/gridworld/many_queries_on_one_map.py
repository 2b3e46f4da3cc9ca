"""Many queries on one map: Manhattan, landmarks and the shipped model behind its safeguard, side by side.

python examples/gridworld/many_queries_on_one_map.py [--map MAP.map] [--queries 64] [--landmarks 32]
    [--out runs/landmarks.png]

A planner that serves one map for a long time can spend a moment on it first. The landmark bound
(``DifferentialHeuristic``) does: exhaustive searches from a few landmark cells, once, make a bound
that stays admissible (paths optimal) and sees the walls. The safeguarded model checks the learned
field on the map once and builds on that bound by default. Every query is planned with each, in one
``astar_many`` call, every cost checked against Manhattan's optimum, and the landmarks are drawn on
the map with the search of the hardest query.
"""

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import learnheur  # noqa: E402
from learnheur.heuristics import DifferentialHeuristic  # noqa: E402

DATA = Path(__file__).resolve().parents[2].parent / "shared/data/movingai"
ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--map", default=str(DATA / "dao/den312d.map"))
ap.add_argument("--queries", type=int, default=64)
ap.add_argument("--landmarks", type=int, default=32)
ap.add_argument("--out", default="runs/landmarks.png")
args = ap.parse_args()

grid = learnheur.make("GridWorld-v0")
scen = (
    Path(args.map + ".scen") if Path(args.map + ".scen").exists() else Path(args.map[:-4] + "-random-1.scen")
)
problems = grid.problems_from_scen(scen, args.map)
problems = [problems[i] for i in np.linspace(0, len(problems) - 1, args.queries).round().astype(int)]

marks = DifferentialHeuristic(args.landmarks)
learnheur.astar(
    grid, grid.sample_problem(np.random.default_rng(0)), DifferentialHeuristic(2)
)  # load the compiled code
t0 = time.perf_counter()
tables = marks.prepare(grid, problems[0])  # once per map: the queries share its cache
print(f"{args.landmarks} landmarks: {time.perf_counter() - t0:.3f} s, {tables.nbytes / 2**20:.1f} MB")
guard = learnheur.pretrained.load("gridworld-4").safeguarded(eps=2.0)
t0 = time.perf_counter()
decision = guard.decision(grid, problems[0])
print(f"safeguard trial: {time.perf_counter() - t0:.1f} s, chose {decision['choice']}")

results, wall = {}, {}
for name, h in (("Manhattan", None), (f"landmarks ({args.landmarks})", marks), ("model + safeguard", guard)):
    t0 = time.perf_counter()
    results[name] = learnheur.astar_many(grid, problems, h)
    wall[name] = time.perf_counter() - t0
base = results["Manhattan"]
print(f"{len(problems)} queries on {Path(args.map).name}")
for name, r in results.items():
    assert np.all(r.cost >= base.cost - 1e-9) and np.all(r.cost <= 2.0 * base.cost + 1e-9)
    print(
        f"  {name:22s} expansions {r.expanded.sum() / base.expanded.sum():.3f} x Manhattan's, "
        f"mean cost {np.mean(r.cost / base.cost):.4f} x optimal, {wall[name] * 1e3:.1f} ms"
    )

hard = int(np.argmax(base.expanded))
occ = problems[0].context["occupancy"]
fig, axes = plt.subplots(1, 2, figsize=(10, 5.2))
for ax, (name, h) in zip(axes, (("Manhattan", None), (f"landmarks ({args.landmarks})", marks))):
    one = learnheur.astar(grid, problems[hard], h)
    shown = np.ones(occ.shape + (3,))
    shown[occ] = 0.15
    closed = np.array([one.states[k] for k in one.closed])
    shown[closed[:, 0], closed[:, 1]] = (0.55, 0.75, 0.95)
    ax.imshow(shown, interpolation="nearest")
    path = np.array(one.path)
    ax.plot(path[:, 1], path[:, 0], color="tab:red", lw=1.5)
    if h is not None:
        cells = np.array(marks.landmark_states(grid, problems[0]))
        ax.plot(cells[:, 1], cells[:, 0], "^", color="tab:orange", ms=6, label="landmarks")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{name}: {one.expanded:,} expansions")
    ax.set_xticks([])
    ax.set_yticks([])
Path(args.out).parent.mkdir(parents=True, exist_ok=True)
fig.tight_layout()
fig.savefig(args.out, dpi=110)
print(f"figure: {args.out}")

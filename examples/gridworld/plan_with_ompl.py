"""BIT* and FMT* on a shared MovingAI map, with and without the learned cost-to-go; paths and samples to a PNG.

python examples/gridworld/plan_with_ompl.py [--checkpoint RUN] [--out runs/ompl_example.png]

Without ``--checkpoint`` it uses the model shipped with learnheur (``pretrained:gridworld-4``).
Needs ``pip install "learnheur[ompl,learn]"``.
"""

import argparse
import dataclasses
import math
import os
from pathlib import Path

import numpy as np
from ompl import base as ob

import learnheur
from learnheur.data.generation import scenario_rng
from learnheur.heuristics import ZeroHeuristic
from learnheur.heuristics.learned import LearnedHeuristic
from learnheur.integrations import ompl as lo
from learnheur.search.astar import best_first
from learnheur_gridworld import load_movingai_map

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--checkpoint", help="a GridWorld-v0 training run (default: the shipped gridworld-4 model)")
ap.add_argument(
    "--map",
    default=str(Path(__file__).resolve().parents[2].parent / "shared/data/movingai/mapf/room-32-32-4.map"),
)
ap.add_argument("--out", default="runs/ompl_example.png")
ap.add_argument("--time", type=float, default=1.0)
args = ap.parse_args()
lo.seed(3)
grid = learnheur.make("GridWorld-v0")

checkpoint = args.checkpoint or learnheur.pretrained.path("gridworld-4")

# The learned cost-to-go, deflated by a margin calibrated on held-out scenarios so that it stays
# below the true cost (what motionCostHeuristic must guarantee).
learned = lo.GridCostToGo.calibrate(
    grid, LearnedHeuristic(checkpoint), [grid.sample_problem(scenario_rng(5000, i)) for i in range(6)]
)
print("calibration:", learned.calibration)

# A 30x30 window of a real MovingAI map (the paper's network is tied to 30x30): from its first free
# cell to the cell farthest from it (an exhaustive Dijkstra from the start finds it).
occ = load_movingai_map(args.map)[1:31, 1:31]
start = tuple(map(int, np.argwhere(~occ)[0]))
reach = best_first(grid, grid.problem(occ, start, start), ZeroHeuristic(), prolong=math.inf)
goal = max(reach.g, key=reach.g.get)
problem = grid.problem(occ, start, goal)

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

# Three ways to plan: the default Euclidean heuristic; the calibrated, admissible learned value; and the
# anytime mode, the model's own (possibly over-estimating, eps-bounded) value until the first solution,
# pruning off, then Euclid alone (the README's OMPL benchmark: 0.35x BIT*'s iterations to the first
# solution, the same cost after a fixed time).
anytime = dataclasses.replace(learned, estimate_scale=1.0)
variants = (
    ("Euclidean (default)", None, {}),
    ("learned, calibrated", learned, {}),
    ("learned, anytime", anytime, {"inadmissible": "until-solution", "refine_with_lower": False}),
)
fig, axes = plt.subplots(2, 3, figsize=(15, 10))
for row, planner in enumerate(("BITstar", "FMT")):
    for col, (label, h, opts) in enumerate(variants):
        res = lo.plan_with_ompl(grid, problem, planner, h, time=args.time, samples=1000, **opts)
        data = ob.PlannerData(res.world.si)
        res.world.planner.getPlannerData(data)
        samples = np.array(
            [
                (data.getVertex(i).getState()[0], data.getVertex(i).getState()[1])
                for i in range(data.numVertices())
            ]
        )
        ax = axes[row, col]
        ax.imshow(occ, cmap="Greys", extent=(0, occ.shape[1], occ.shape[0], 0), interpolation="nearest")
        if len(samples):
            ax.plot(samples[:, 1], samples[:, 0], ".", ms=1.5, color="tab:blue", alpha=0.5)
        if res.path:
            path = np.asarray(res.path)
            ax.plot(path[:, 1], path[:, 0], "-", lw=2, color="tab:orange")
        ax.plot(start[1] + 0.5, start[0] + 0.5, "o", color="tab:green", ms=8)
        ax.plot(goal[1] + 0.5, goal[0] + 0.5, "*", color="tab:red", ms=12)
        it = f", {res.iterations} iterations" if res.iterations is not None else ""
        ax.set_title(
            f"{planner}, {label}\ncost {res.cost:.2f}{it}, {res.state_checks} checks, "
            f"{res.heuristic_calls} field reads",
            fontsize=9,
        )
        ax.set_xticks([])
        ax.set_yticks([])
        print(
            f"{planner:8s} {label:22s} cost {res.cost:.2f} checks {res.state_checks} time {res.time_s:.2f} s"
        )
fig.tight_layout()
os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
fig.savefig(args.out, dpi=110)
print("figure:", args.out)

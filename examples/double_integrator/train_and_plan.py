"""The kinodynamic domain top to bottom: generate, train, plan, and draw the trajectory with its velocity.

python examples/double_integrator/train_and_plan.py [--out runs/double_integrator] [--steps 300]

Every stage resumes: run it again after an interruption and finished stages are kept. The defaults
take a few minutes on 2 CPU cores; raise ``--scenarios`` and ``--steps`` for a better model.
"""

import argparse
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data import generate
from learnheur.data.generation import scenario_rng
from learnheur.explore import BackwardPHS
from learnheur.heuristics import BoundedHeuristic
from learnheur.heuristics.learned import LearnedHeuristic
from learnheur.models import TrainConfig, train

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", default="runs/double_integrator")
ap.add_argument("--scenarios", type=int, default=128)
ap.add_argument("--steps", type=int, default=300)
ap.add_argument("--eps", type=float, default=2.0)
args = ap.parse_args()
out = Path(args.out)

# 1. The domain: a point mass on a 30x30 map, |v| <= 2 and |a| <= 1 cells per step per axis, cost = time.
di = learnheur.make("DoubleIntegrator-v0")

# 2. Backward PHS from each goal over the inverse dynamics: every explored state is a training sample.
manifest = generate(di, BackwardPHS(k_expl=2.0), scenarios=args.scenarios, seed=1, out=out / "data")
print(f"D_PHS: {manifest['samples']:,} samples from {args.scenarios} scenarios")

# 3. The paper's CNN, unchanged: it reads the 5-channel encoding (map, position, goal, v_row, v_col).
train(out / "data", out / "run", TrainConfig(steps=args.steps, batch_size=256, eval_every=50))

# 4. Plan on a scenario no training set used, with h_adm and with the learned heuristic clipped
#    to [h_adm, eps * h_adm] (so the trajectory takes at most eps times the least time).
problem = di.sample_problem(scenario_rng(999, 0))
base = learnheur.astar(di, problem)
learned = LearnedHeuristic(out / "run")
fast = learnheur.astar(di, problem, heuristic=BoundedHeuristic(learned, eps=args.eps))
assert fast.cost <= args.eps * base.cost
print(f"h_adm:   {base.cost:g} steps, {base.expanded} expansions")
print(f"learned: {fast.cost:g} steps, {fast.expanded} expansions (eps = {args.eps:g})")

# 5. Draw both trajectories on the map and the learned one's velocity profile.
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

fig, (ax_map, ax_v) = plt.subplots(1, 2, figsize=(11, 4.8))
ax_map.imshow(problem.context["occupancy"], cmap="Greys", interpolation="nearest")
for label, res, color in (("h_adm", base, "tab:blue"), (f"learned, eps={args.eps:g}", fast, "tab:orange")):
    path = np.asarray(res.path)
    ax_map.plot(
        path[:, 1],
        path[:, 0],
        "-o",
        ms=3,
        color=color,
        label=f"{label}: {res.cost:g} steps, {res.expanded} exp.",
    )
ax_map.plot(problem.start[1], problem.start[0], "o", color="tab:green", ms=9)
ax_map.plot(problem.goal[1], problem.goal[0], "*", color="tab:red", ms=13)
ax_map.legend(fontsize=8, loc="lower left")
ax_map.set_title("trajectories (start at rest, stop at the goal)")
path = np.asarray(fast.path)
t = np.arange(len(path))
ax_v.step(t, path[:, 2], where="post", label="v_row")
ax_v.step(t, path[:, 3], where="post", label="v_col")
ax_v.step(t, np.abs(path[:, 2:]).max(axis=1), "k--", where="post", lw=1, label="speed (max norm)")
ax_v.axhline(di.max_speed, color="grey", lw=0.8)
ax_v.axhline(-di.max_speed, color="grey", lw=0.8)
ax_v.set_xlabel("step")
ax_v.set_ylabel("cells per step")
ax_v.set_title("velocity profile of the learned-heuristic trajectory")
ax_v.legend(fontsize=8)
fig.tight_layout()
fig.savefig(out / "trajectory.png", dpi=120)
print(f"figure: {out / 'trajectory.png'}")

"""The kinodynamic domain top to bottom: generate, train, plan, and draw both searches and the speed profile.

python examples/double_integrator/train_and_plan.py [--out runs/double_integrator] [--steps 300]

Every stage resumes: run it again after an interruption and finished stages are kept. The defaults
take a few minutes on 2 CPU cores; the model shipped as ``pretrained:double-integrator-30`` (planned
with too, for comparison) used 8,000 maps of exhaustive labels and 7200 steps
(docs/studies/double-integrator.md).
"""

import argparse
from pathlib import Path

import numpy as np

import learnheur
from learnheur.data import generate
from learnheur.data.generation import scenario_rng
from learnheur.explore import BackwardPHS
from learnheur.heuristics import LearnedHeuristic, WeightedHeuristic
from learnheur.models import TrainConfig, train
from learnheur_kinodynamic.bounds import ObstacleAwareBound

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", default="runs/double_integrator")
ap.add_argument("--scenarios", type=int, default=256)
ap.add_argument("--steps", type=int, default=300)
ap.add_argument("--eps", type=float, default=2.0)
args = ap.parse_args()
out = Path(args.out)

# 1. The domain: a point mass on a 30x30 map, |v| <= 2 and |a| <= 1 cells per step per axis, cost = time.
di = learnheur.make("DoubleIntegrator-v0")

# 2. Backward PHS from each goal over the inverse dynamics: every explored state is a training sample.
manifest = generate(di, BackwardPHS(k_expl=4.25), scenarios=args.scenarios, seed=1, out=out / "data")
print(f"D_PHS: {manifest['samples']:,} samples from {args.scenarios} scenarios")

# 3. The default model for a map-shaped domain: a U-Net that gives all 25 velocity slots of every cell
#    in one pass, built on the obstacle-aware bound, calibrated on validation problems at the end.
train(
    out / "data",
    out / "run",
    TrainConfig(steps=args.steps, eval_every=50, calibration_scenarios=20),
)

# 4. Plan on a scenario no training set used: h_adm (optimal), weighted A* and the obstacle-aware bound
#    (the practitioner's alternatives) and the learned field clipped to [h_adm, eps * h_adm].
problem = di.sample_problem(scenario_rng(999, 0))
base = learnheur.astar(di, problem)
weighted = learnheur.astar(di, problem, WeightedHeuristic(args.eps))
obstacle = learnheur.astar(di, problem, ObstacleAwareBound())
fast = learnheur.astar(di, problem, LearnedHeuristic(out / "run"), eps=args.eps)
shipped = learnheur.astar(di, problem, learnheur.pretrained.load("double-integrator-30"), eps=args.eps)
assert max(fast.cost, shipped.cost) <= args.eps * base.cost  # the clip guarantees it
for label, res in (
    ("h_adm", base),
    ("weighted A*", weighted),
    ("obstacle-aware", obstacle),
    ("learned", fast),
    ("shipped model", shipped),
):
    print(f"{label + ':':16s} {res.cost:g} steps, {res.expanded} expansions, {1000 * res.time_s:.1f} ms")

# 5. Draw both searches (every expanded state's cell) with their trajectories, and the learned
#    trajectory's velocity profile.
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
occ = problem.context["occupancy"]
for ax, (label, res, color) in zip(
    axes[:2], (("h_adm", base, "tab:blue"), (f"learned, eps={args.eps:g}", fast, "tab:orange"))
):
    shown = np.ones(occ.shape + (3,))
    shown[occ] = 0.15
    counts = np.zeros(occ.shape)
    for k in res.closed:
        s = res.states[k]
        counts[s[0], s[1]] += 1
    seen = counts > 0
    shown[seen] = np.array([0.55, 0.75, 0.95]) * (1 - 0.5 * counts[seen, None] / counts.max())
    ax.imshow(shown, interpolation="nearest")
    path = np.asarray(res.path)
    ax.plot(path[:, 1], path[:, 0], "-o", ms=3, color=color)
    ax.plot(problem.start[1], problem.start[0], "o", color="tab:green", ms=9)
    ax.plot(problem.goal[1], problem.goal[0], "*", color="tab:red", ms=13)
    ax.set_title(f"{label}: {res.cost:g} steps, {res.expanded} expanded states\n(darker: more velocities)")
    ax.set_xticks([])
    ax.set_yticks([])
ax_v = axes[2]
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

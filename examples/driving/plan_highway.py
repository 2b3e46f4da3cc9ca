"""Plan an ego car through procedural traffic on Highway-v0 and draw it (CommonRoad: plan_commonroad.py).

Plans with ``h_adm`` (the traffic-blind minimum-time bound), checks the trajectory against exact
Dijkstra, compares with weighted A* at eps 2, and draws the road at a few time steps: traffic (grey,
the safety margin included) and the ego (red), plus the ego's speed over time.

    python examples/driving/plan_highway.py [--seed 3] [--density 1.5] [--png highway.png]
"""

from __future__ import annotations

import argparse

import numpy as np
from learnheur_driving import GOAL

import learnheur
from learnheur.heuristics import ZeroHeuristic


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--density", type=float, default=1.5)
    ap.add_argument("--png", default="highway.png")
    args = ap.parse_args(argv)
    hw = learnheur.make("Highway-v0", density=args.density)
    problem = hw.sample_problem(np.random.default_rng(args.seed))
    best = learnheur.astar(hw, problem)
    exact = learnheur.astar(hw, problem, ZeroHeuristic())
    weighted = learnheur.astar(hw, problem, weight=2.0)
    assert best.cost == exact.cost and weighted.cost <= 2 * best.cost
    print(
        f"A*: arrival at step {best.cost:g}, {best.expanded} expansions; Dijkstra: {exact.expanded}; "
        f"weighted A* (w 2): step {weighted.cost:g}, {weighted.expanded} expansions"
    )

    import matplotlib.pyplot as plt

    occ = problem.context["occupancy"]
    states = [s for s in best.path if s != GOAL]
    shown = np.linspace(0, len(states) - 1, min(4, len(states))).round().astype(int)
    fig, axes = plt.subplots(len(shown) + 1, 1, figsize=(9, 1.1 * len(shown) + 2.2))
    for ax, i in zip(axes, shown):
        t, s, lane, _ = states[i]
        img = np.ones(occ[t].shape + (3,))
        img[occ[t]] = 0.6  # traffic with its safety margin: grey
        img[lane, max(0, s - hw.ego_length + 1) : s + 1] = (0.85, 0.1, 0.1)  # the ego: red
        ax.imshow(img, aspect="auto", origin="lower", interpolation="nearest")
        ax.axvline(hw.goal_distance - 0.5, color="green")
        ax.set_yticks(range(hw.lanes))
        ax.set_ylabel("lane")
        ax.set_title(f"t = {t}", fontsize=8, loc="left")
    axes[-1].plot([s[0] for s in states], [s[3] for s in states], marker="o")
    axes[-1].set_xlabel("time step")
    axes[-1].set_ylabel("speed (cells/step)")
    fig.tight_layout()
    fig.savefig(args.png, dpi=90)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()

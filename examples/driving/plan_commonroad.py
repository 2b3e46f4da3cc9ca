"""Plan on a real CommonRoad scenario, check the trajectory, write it back, draw it.

Reads a CommonRoad file (default: the US-101 highway scenario of the shared data, 22 recorded NGSIM
vehicles), maps it to the Highway-v0 lattice, plans with A* (``h_adm``), checks the trajectory with
``commonroad-drivability-checker`` (obstacles, road boundary, goal), writes a CommonRoad solution
file, and draws the road, the traffic at a few time steps and the ego's trajectory (a PNG, and an
animated GIF with ``--gif``). Needs ``pip install "learnheur[driving]"``.

    python examples/driving/plan_commonroad.py [SCENARIO.xml] [--png cr.png] [--gif cr.gif]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from learnheur_driving import commonroad as cr

import learnheur

SHARED = Path(
    os.environ.get("LEARNHEUR_SHARED_DATA", Path(__file__).resolve().parents[3] / "shared" / "data")
)


def _draw_road(ax, scenario) -> None:
    for lt in scenario.lanelet_network.lanelets:
        poly = np.concatenate([lt.left_vertices, lt.right_vertices[::-1]])
        ax.fill(poly[:, 0], poly[:, 1], color="0.92", ec="0.75", lw=0.4, zorder=0)


def _draw_box(ax, shape, **kw) -> None:
    v = np.asarray(shape.vertices)
    ax.fill(v[:, 0], v[:, 1], **kw)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(SHARED / "commonroad" / "USA_US101-4_1_T-1.xml"))
    ap.add_argument("--png", default="commonroad.png")
    ap.add_argument("--gif", default=None, help="also write an animation here")
    ap.add_argument("--solution-dir", default=".", help="where the CommonRoad solution file goes")
    args = ap.parse_args(argv)

    ls = cr.load_scenario(args.scenario)
    print(ls.summary())
    result = learnheur.astar(ls.domain, ls.problem)
    if not result.found:
        print(f"no trajectory on the lattice: the search exhausted it ({result.expanded} states)")
        return
    weighted = learnheur.astar(ls.domain, ls.problem, weight=2.0)
    states = cr.to_trajectory(ls, result.path)
    report = cr.check_trajectory(ls, states)
    print(
        f"A*: arrival after {result.cost:.2f} lattice steps, {result.expanded} expansions "
        f"(weighted A*, w 2: {weighted.expanded}); drivability checker: {report}"
    )
    print(f"wrote {cr.write_solution(ls, states, args.solution_dir)}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from commonroad.geometry.shape import Rectangle

    xy = np.array([s.position for s in states])
    pad = 25.0
    box = (xy[:, 0].min() - pad, xy[:, 0].max() + pad, xy[:, 1].min() - pad, xy[:, 1].max() + pad)

    def frame(ax, step: int, *, trail: bool) -> None:
        _draw_road(ax, ls.scenario)
        for ob in ls.scenario.obstacles:
            occ = ob.occupancy_at_time(step)
            if occ is not None and hasattr(occ.shape, "vertices"):
                _draw_box(ax, occ.shape, color="0.35", alpha=0.8, zorder=2)
        ego = states[min(step - states[0].time_step, len(states) - 1)]
        rect = Rectangle(
            cr.EGO_LENGTH, cr.EGO_WIDTH, center=np.asarray(ego.position), orientation=ego.orientation
        )
        _draw_box(ax, rect, color="tab:red", zorder=3)
        if trail:
            ax.plot(xy[:, 0], xy[:, 1], color="tab:red", lw=1, zorder=3)
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
        ax.set_aspect("equal")
        ax.set_title(f"{ls.name}, t = {step * ls.scenario.dt:.1f} s", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])

    shown = np.linspace(states[0].time_step, states[-1].time_step, 4).round().astype(int)
    fig, axes = plt.subplots(1, 4, figsize=(12, 3.6))
    for ax, step in zip(axes, shown):
        frame(ax, int(step), trail=True)
    fig.tight_layout()
    fig.savefig(args.png, dpi=90)
    plt.close(fig)
    print(f"wrote {args.png}")
    if args.gif:
        from matplotlib.animation import FuncAnimation, PillowWriter

        fig, ax = plt.subplots(figsize=(5, 4))

        def update(i):
            ax.clear()
            frame(ax, states[0].time_step + i, trail=True)

        anim = FuncAnimation(fig, update, frames=len(states), interval=100)
        anim.save(args.gif, writer=PillowWriter(fps=10))
        plt.close(fig)
        print(f"wrote {args.gif}")


if __name__ == "__main__":
    main()

"""Procedural traffic on a straight multi-lane road: the training scenarios of ``Highway-v0``.

Vehicles keep a base speed with random slowdowns and occasional lane changes; their trajectories are
known in advance (as a prediction would give them), and :func:`occupancy` turns them into a
space-time occupancy grid ``occ[t, lane, s]``: cell ``s`` of ``lane`` is taken at time step ``t`` when
some vehicle's footprint, stretched by the safety margin, covers it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Vehicle", "occupancy", "random_traffic", "substep_occupancy"]


@dataclasses.dataclass
class Vehicle:
    """One other road user: per time step, the cell of its front and its lane (two lanes while it
    changes: ``lane_to`` differs from ``lane`` for the steps of the change), and its length in cells."""

    front: np.ndarray  # int, (T,)
    lane: np.ndarray  # int, (T,)
    lane_to: np.ndarray  # int, (T,)
    length: int
    position: np.ndarray | None = None  # float, (T,): the front's exact position (front = its floor)


def random_traffic(
    rng: np.random.Generator,
    *,
    lanes: int,
    road: int,
    horizon: int,
    density: float,
    speed: tuple[int, int],
    slowdown: float = 0.3,
    lane_change: float = 0.3,
    length: tuple[int, int] = (2, 3),
) -> list[Vehicle]:
    """Vehicles on ``lanes`` lanes of a road ``road`` cells long, over ``horizon`` steps.

    Each lane gets vehicles ``density`` per 10 cells on average (gaps drawn exponentially, at least
    one vehicle length), placed from a quarter of the road behind the start to the road's end, so
    that traffic also enters from behind. A vehicle drives at a base speed drawn from ``speed``
    (cells per step, inclusive); with probability ``slowdown`` it brakes once to about a third of it
    for 3-8 steps; with probability ``lane_change`` it moves to a neighbouring lane at a random step,
    taking both lanes for 2 steps. Vehicle lengths are drawn from ``length`` (cells, inclusive).
    """
    out: list[Vehicle] = []
    lo, hi = speed
    length_lo, length_hi = length
    for lane in range(lanes):
        x = -road / 4 + rng.exponential(10.0 / max(density, 1e-9))
        while x < road:
            length = int(rng.integers(length_lo, length_hi + 1))
            base = float(rng.uniform(lo, hi))
            v = np.full(horizon, base)
            if rng.random() < slowdown:
                t0, dur = int(rng.integers(0, horizon)), int(rng.integers(3, 9))
                v[t0 : t0 + dur] = max(0.0, base / 3)
            pos = x + np.concatenate([[0.0], np.cumsum(v[:-1])])
            front = np.floor(pos).astype(np.int64)
            lanes_t = np.full(horizon, lane, dtype=np.int64)
            to = lanes_t.copy()
            if lanes > 1 and rng.random() < lane_change:
                t0 = int(rng.integers(1, horizon))
                new = lane + (1 if (lane == 0 or (lane < lanes - 1 and rng.random() < 0.5)) else -1)
                to[t0 : t0 + 2] = new
                lanes_t[t0 + 2 :] = new
                to[t0 + 2 :] = new
            out.append(Vehicle(front, lanes_t, to, length, pos))
            x += length + 1 + rng.exponential(10.0 / max(density, 1e-9))
    return out


def occupancy(vehicles: list[Vehicle], *, lanes: int, road: int, horizon: int, margin: int) -> np.ndarray:
    """``occ[t, lane, s]`` (bool, ``(horizon, lanes, road)``): covered by a vehicle's footprint
    ``[front - length + 1, front]`` stretched by ``margin`` cells at both ends, in its lane (both
    lanes while it changes)."""
    if not vehicles:
        return np.zeros((horizon, lanes, road), dtype=bool)
    short = [
        i for i, veh in enumerate(vehicles) if min(len(veh.front), len(veh.lane), len(veh.lane_to)) < horizon
    ]
    if short:
        raise ValueError(f"vehicle {short[0]}'s trajectory has fewer than horizon = {horizon} steps")
    # every vehicle's stretch at every step as +1 at its first cell and -1 after its last, summed
    # along the road: covered where the sum is positive (one pass for all vehicles)
    t = np.tile(np.arange(horizon), len(vehicles))
    front = np.concatenate([np.asarray(veh.front[:horizon], dtype=np.int64) for veh in vehicles])
    length = np.repeat([veh.length for veh in vehicles], horizon)
    a, b = front - length + 1 - margin, front + margin
    on = (b >= 0) & (a < road)
    t, a, b = t[on], np.maximum(a[on], 0), np.minimum(b[on], road - 1)
    edges = np.zeros((horizon, lanes, road + 1), dtype=np.int32)
    for key in ("lane", "lane_to"):
        lane = np.concatenate([np.asarray(getattr(veh, key)[:horizon], dtype=np.int64) for veh in vehicles])[
            on
        ]
        np.add.at(edges, (t, lane, a), 1)
        np.add.at(edges, (t, lane, b + 1), -1)
    return np.cumsum(edges, axis=2)[:, :, :road] > 0


def substep_occupancy(
    vehicles: list[Vehicle], *, lanes: int, road: int, horizon: int, margin: int, substeps: int
) -> np.ndarray:
    """``occ[t, j, lane, s]`` (bool, ``(horizon - 1, substeps + 1, lanes, road)``): the traffic at
    instant ``j / substeps`` of step ``t``, each vehicle's front moving linearly between its positions
    at ``t`` and ``t + 1`` (in its lanes of step ``t``, and of ``t + 1`` at the step's end)."""
    k = int(substeps)
    occ = np.zeros((horizon - 1, k + 1, lanes, road), dtype=bool)
    for veh in vehicles:
        pos = veh.front.astype(np.float64) if veh.position is None else veh.position
        for t in range(horizon - 1):
            for j in range(k + 1):
                f = int(np.floor(pos[t] + (pos[t + 1] - pos[t]) * j / k))
                a, b = f - veh.length + 1 - margin, f + margin
                if b < 0 or a >= road:
                    continue
                a, b = max(a, 0), min(b, road - 1)
                u = t if j < k else t + 1
                occ[t, j, veh.lane[u], a : b + 1] = True
                occ[t, j, veh.lane_to[u], a : b + 1] = True
    return occ

"""CommonRoad scenarios on the ``Highway-v0`` lattice: read, plan, check, write back.

A CommonRoad file holds a road network (lanelets), other road users with their trajectories, and a
planning problem (the ego's initial state and a goal region in position, time and speed). This
module maps it to the space-time lattice of :class:`~learnheur_driving.highway.Highway`:

* **The road frame.** A reference path follows the centre line of the ego's initial lanelet and its
  successors (towards the goal where the problem gives a position), extended straight at both ends.
  Arc length ``s`` along it and signed lateral offset ``d`` (left positive) are the frame. Lanes are
  the reference lane and its same-direction neighbours, at offsets ``d = i * W`` (``W``: the initial
  lanelet's width); cell ``c`` of the lattice covers ``(o + (c - 1) * ds, o + c * ds]``.
* **The grid.** A lattice step is ``k`` scenario steps (the largest ``k`` with ``k * dt <= 0.5 s``
  and a multiple in the goal's time window); the cell length ``ds`` makes one unit of acceleration about 4 m/s^2 and
  the ego's initial speed a whole number of cells per step.
* **Traffic.** Every obstacle's occupancy at every scenario step is projected to the frame and
  marks, stretched by the safety margins, each lane whose band it touches (the band is where the
  ego's body is while it keeps that lane; an obstacle in the gap between two bands marks both, as a
  lane change crosses the gap). The domain has
  ``substeps = k``: a move is checked at each of the ``k + 1`` scenario steps it spans, with the
  ego's footprint where it is at that instant. Cells of a lane that leave the road (the lane ends,
  or the drivable lanelets do not hold the ego's width there) are taken at every step.
* **Goal.** The goal's position (the ego's centre inside the goal shape), time window and speed
  interval become the problem's ``goal_cells`` and ``goal_window``.

The lattice is an abstraction; the package ``commonroad-drivability-checker`` has the last word.
:func:`check_trajectory` checks the planned trajectory (at the scenario's own time step) against
every obstacle and the road boundary, and whether it reaches the goal (``goal.is_reached``,
orientation included). :func:`write_solution` writes it as a CommonRoad solution file (point-mass
model). Install with ``pip install "learnheur[driving]"`` (``commonroad-io`` 2024.3 with
``commonroad-drivability-checker`` 2025.4.0: the checker does not import beside ``commonroad-io``
2026.1).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import learnheur
from learnheur.domain import Problem
from learnheur_driving.highway import GOAL, Highway

__all__ = [
    "CommonRoadError",
    "DrivabilityReport",
    "Frame",
    "LatticeScenario",
    "check_trajectory",
    "load_scenario",
    "procedural_twin",
    "to_trajectory",
    "write_solution",
]

#: The ego vehicle (CommonRoad's BMW 320i, vehicle type 2): length and width in metres.
EGO_LENGTH, EGO_WIDTH = 4.508, 1.61
#: The acceleration one lattice unit stands for (m/s^2), before the cell is fitted to the start speed.
NOMINAL_ACCEL = 4.0
#: The steepest heading a one-step lane change may take (rad): it sets the least lane-change speed.
MAX_LANE_CHANGE_YAW = 0.45
#: The comfort weight of CommonRoad lattices: among the fastest trajectories, the smoothest.
COMFORT = 0.01


class CommonRoadError(ValueError):
    """A CommonRoad file this module cannot map to the lattice, with the reason."""


def _require():
    try:
        import commonroad  # noqa: F401
        import commonroad_dc  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            'CommonRoad scenarios need the driving extra: pip install "learnheur[driving]" '
            "(commonroad-io 2024.3 and commonroad-drivability-checker 2025.4.0)"
        ) from exc


# ---------------------------------------------------------------------------------------- frame
@dataclasses.dataclass
class Frame:
    """A polyline reference path and the curvilinear coordinates ``(s, d)`` it defines."""

    points: np.ndarray  # (n, 2), densely resampled
    s: np.ndarray  # (n,), arc length at each point

    @classmethod
    def from_polyline(cls, xy: np.ndarray, *, extend: float = 150.0, spacing: float = 0.25) -> Frame:
        """The path through ``xy`` ``(m, 2)``, extended straight by ``extend`` metres at both ends
        (so that traffic behind the start and past the end projects to its true distance) and
        resampled every ``spacing`` metres. Arc length 0 is the polyline's first point."""
        xy = np.asarray(xy, dtype=np.float64)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-6])
        xy = xy[keep]
        if len(xy) < 2:
            raise CommonRoadError("the reference path has fewer than two distinct points")
        head = (xy[0] - xy[1]) / np.linalg.norm(xy[0] - xy[1])
        tail = (xy[-1] - xy[-2]) / np.linalg.norm(xy[-1] - xy[-2])
        path = np.concatenate([[xy[0] + extend * head], xy, [xy[-1] + extend * tail]])
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        at = np.arange(0.0, cum[-1], spacing)
        pts = np.stack([np.interp(at, cum, path[:, 0]), np.interp(at, cum, path[:, 1])], axis=1)
        return cls(pts, at - extend)

    def to_sd(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length and signed lateral offset (left positive) of points ``(m, 2)``."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        ll = np.einsum("ij,ij->i", ab, ab)
        s_out, d_out = np.empty(len(xy)), np.empty(len(xy))
        for lo in range(0, len(xy), 512):
            p = xy[lo : lo + 512, None, :]  # (m, 1, 2)
            t = np.clip(np.einsum("mij,ij->mi", p - a[None], ab) / ll, 0.0, 1.0)
            foot = a[None] + t[..., None] * ab[None]
            dist = np.einsum("mij,mij->mi", p - foot, p - foot)
            i = np.argmin(dist, axis=1)
            rows = np.arange(len(i))
            ti = t[rows, i]
            s_out[lo : lo + 512] = self.s[i] + ti * (self.s[i + 1] - self.s[i])
            rel = p[:, 0, :] - foot[rows, i]
            cross = ab[i, 0] * rel[:, 1] - ab[i, 1] * rel[:, 0]
            d_out[lo : lo + 512] = np.sign(cross) * np.sqrt(dist[rows, i])
        return s_out, d_out

    def to_xy(self, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points ``(m, 2)`` and headings (rad) at arc lengths ``s`` and lateral offsets ``d``."""
        s, d = np.asarray(s, dtype=np.float64), np.asarray(d, dtype=np.float64)
        x = np.interp(s, self.s, self.points[:, 0])
        y = np.interp(s, self.s, self.points[:, 1])
        i = np.clip(np.searchsorted(self.s, s) - 1, 0, len(self.s) - 2)
        tang = self.points[i + 1] - self.points[i]
        heading = np.arctan2(tang[:, 1], tang[:, 0]) if tang.ndim == 2 else np.arctan2(tang[1], tang[0])
        normal = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
        return np.stack([x, y], axis=-1) + d[..., None] * normal, heading


# ---------------------------------------------------------------------------------------- scenario
@dataclasses.dataclass
class LatticeScenario:
    """A CommonRoad scenario on the lattice: the domain, the problem, and how to map back."""

    domain: Highway
    problem: Problem
    frame: Frame
    scenario: Any  # commonroad.scenario.scenario.Scenario
    planning_problem: Any  # commonroad.planning.planning_problem.PlanningProblem
    steps_per_lattice_step: int  # k
    cell: float  # metres per cell
    origin: float  # arc length of cell 0's far end
    lane_width: float
    offsets: np.ndarray  # lattice lane -> lateral offset of its centre (m)
    name: str

    @property
    def dt(self) -> float:
        """Seconds per lattice step."""
        return self.steps_per_lattice_step * float(self.scenario.dt)

    def summary(self) -> dict[str, Any]:
        hw = self.domain
        return {
            "scenario": self.name,
            "lanes": hw.lanes,
            "cells": hw.goal_distance,
            "cell_m": round(self.cell, 4),
            "lattice_dt_s": round(self.dt, 3),
            "horizon": hw.horizon,
            "max_speed_cells": hw.max_speed,
            "max_speed_mps": round(hw.max_speed * self.cell / self.dt, 2),
            "accel_mps2": round(hw.max_accel * self.cell / self.dt**2, 2),
            "obstacles": len(self.scenario.obstacles),
            "start": list(self.problem.start),
            "goal_window": [int(x) for x in self.problem.context["goal_window"]],
        }


def _open(path: str | Path):
    _require()
    from commonroad.common.file_reader import CommonRoadFileReader

    if not Path(path).is_file():
        raise CommonRoadError(f"{path}: no such file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scenario, problems = CommonRoadFileReader(str(path)).open()
    except Exception as exc:  # noqa: BLE001 - the reader raises many kinds; name the file
        raise CommonRoadError(
            f"{path}: not a readable CommonRoad file ({type(exc).__name__}: {exc})"
        ) from exc
    return scenario, problems


def _route(network, start_id: int, goal_shape) -> list[int]:
    """Lanelet ids from the start lanelet along successors: through the farthest lanelet the goal
    lies on (or one of its same-direction neighbours), so the route covers the goal; then, as without
    a goal position, straight on (the successor turning least)."""
    import networkx as nx

    graph = nx.DiGraph()
    for lt in network.lanelets:
        for nxt in lt.successor:
            graph.add_edge(lt.lanelet_id, nxt, weight=float(lt.distance[-1]))
    graph.add_node(start_id)
    if goal_shape is not None:
        targets = set()
        for lt in network.lanelets:
            if lt.polygon.shapely_object.intersects(goal_shape):
                targets.add(lt.lanelet_id)
                for side in ("adj_left", "adj_right"):
                    if getattr(lt, side) is not None and getattr(lt, side + "_same_direction"):
                        targets.add(getattr(lt, side))
        lengths = nx.single_source_dijkstra_path_length(graph, start_id)
        reach = [t for t in targets if t in lengths]
        if reach:
            route = nx.shortest_path(graph, start_id, max(reach, key=lengths.get), weight="weight")
        else:
            route = [start_id]
    else:
        route = [start_id]
    total = sum(float(network.find_lanelet_by_id(i).distance[-1]) for i in route)
    while len(route) < 50 and total < 2000.0:
        cur = network.find_lanelet_by_id(route[-1])
        if not cur.successor:
            break
        end = cur.center_vertices[-1] - cur.center_vertices[-2]

        def turn(i: int, end=end) -> float:
            c = network.find_lanelet_by_id(i).center_vertices
            nxt = c[1] - c[0]
            return abs(math.atan2(end[0] * nxt[1] - end[1] * nxt[0], end @ nxt))

        nxt_id = min(cur.successor, key=turn)
        if nxt_id in route:
            break
        route.append(nxt_id)
        total += float(network.find_lanelet_by_id(nxt_id).distance[-1])
    return route


def _same_direction(network, ids: Sequence[int]) -> set[int]:
    """The lanelets reachable from ``ids`` through successors, predecessors and same-direction
    neighbours: where the ego may drive."""
    todo, seen = list(ids), set(ids)
    while todo:
        lt = network.find_lanelet_by_id(todo.pop())
        nxt = list(lt.successor) + list(lt.predecessor)
        for side in ("adj_left", "adj_right"):
            if getattr(lt, side) is not None and getattr(lt, side + "_same_direction"):
                nxt.append(getattr(lt, side))
        for i in nxt:
            if i not in seen:
                seen.add(i)
                todo.append(i)
    return seen


def _neighbours(network, lanelet_id: int, side: str) -> int:
    n, cur = 0, network.find_lanelet_by_id(lanelet_id)
    while getattr(cur, side) is not None and getattr(cur, side + "_same_direction") and n < 8:
        cur = network.find_lanelet_by_id(getattr(cur, side))
        n += 1
    return n


def _rings(shape) -> list[np.ndarray]:
    """The outline of each convex part of a CommonRoad shape (a circle by its bounding square)."""
    if hasattr(shape, "shapes"):
        return [r for x in shape.shapes for r in _rings(x)]
    return [_vertices(shape)]


def _densify(ring: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a closed outline, at most ``spacing`` apart."""
    closed = np.concatenate([ring, ring[:1]])
    out = []
    for a, b in zip(closed[:-1], closed[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
        out.append(a + (b - a) * (np.arange(n)[:, None] / n))
    return np.concatenate(out)


def _mark(occ, s_v, d_v, lane_lo, lane_hi, margin, lateral_margin, origin, cell) -> None:
    """Mark in ``occ[lane, cell]`` one convex outline's points ``(s_v, d_v)`` in the frame.

    A convex shape meets a lane's band over an interval of ``s`` whose ends lie on its outline, so
    the interval runs from the least to the largest ``s`` of the (dense) outline points inside the
    band, each stretched by the margins. An outline inside the gap between two bands marks both."""
    road = occ.shape[1]
    lo_d, hi_d = d_v - lateral_margin, d_v + lateral_margin
    inside = (lo_d[None, :] < lane_hi[:, None]) & (hi_d[None, :] > lane_lo[:, None])  # (lanes, points)
    if not inside.any():
        gap = (lane_hi[:-1] <= lo_d.min()) & (lane_lo[1:] >= hi_d.max())
        if not gap.any():
            return
        inside = np.zeros_like(inside)
        inside[:-1] |= gap[:, None]
        inside[1:] |= gap[:, None]
    for lane in np.flatnonzero(inside.any(axis=1)):
        sv = s_v[inside[lane]]
        c_lo = max(int(math.ceil((sv.min() - margin - origin) / cell)), 0)
        c_hi = min(int(math.ceil((sv.max() + margin - origin) / cell)), road - 1)
        if c_lo <= c_hi:
            occ[lane, c_lo : c_hi + 1] = True


def _vertices(shape) -> np.ndarray:
    """Corner points of a CommonRoad shape (a circle by its bounding square)."""
    if hasattr(shape, "shapes"):
        return np.concatenate([_vertices(s) for s in shape.shapes])
    if hasattr(shape, "vertices"):
        return np.asarray(shape.vertices, dtype=np.float64)
    if hasattr(shape, "radius"):
        c, r = np.asarray(shape.center, dtype=np.float64), float(shape.radius)
        return c + r * np.array([[-1, -1], [-1, 1], [1, 1], [1, -1]], dtype=np.float64)
    raise CommonRoadError(f"unsupported obstacle shape {type(shape).__name__}")


def _shapely(shape):
    """A CommonRoad shape (a shape group: the union of its shapes) as a shapely geometry."""
    if hasattr(shape, "shapes"):
        from shapely.ops import unary_union

        return unary_union([_shapely(x) for x in shape.shapes])
    return shape.shapely_object


def _pick_k(lo: int, hi: int, limit: int = 5) -> int:
    for k in range(limit, 0, -1):
        first = -(-max(lo, k) // k) * k
        if first <= hi:
            return k
    raise CommonRoadError(f"the goal's time window [{lo}, {hi}] holds no time step after the start")


def load_scenario(
    path: str | Path,
    *,
    planning_problem: int | None = None,
    margin: float = 0.5,
    lateral_margin: float = 0.2,
    max_lattice_dt: float = 0.5,
    comfort: float = COMFORT,
) -> LatticeScenario:
    """Read a CommonRoad file and map it and one of its planning problems to the lattice.

    ``margin`` and ``lateral_margin`` (metres) stretch every obstacle along and across the road;
    ``comfort`` weighs accelerations and lane changes against time (small: among the fastest
    trajectories, the smoothest).
    Raises :class:`CommonRoadError` naming what cannot be mapped (no planning problem, a start off
    the road, a goal window before the start, a start inside traffic)."""
    scenario, problems = _open(path)
    name = Path(path).stem
    pps = problems.planning_problem_dict
    if not pps:
        raise CommonRoadError(f"{name}: the file has no planning problem")
    if planning_problem is None:
        planning_problem = min(pps)
    if planning_problem not in pps:
        raise CommonRoadError(f"{name}: no planning problem {planning_problem} (it has {sorted(pps)})")
    pp = pps[planning_problem]
    init = pp.initial_state
    if len(pp.goal.state_list) != 1:
        raise CommonRoadError(f"{name}: {len(pp.goal.state_list)} goal states; one is supported")
    goal = pp.goal.state_list[0]
    net = scenario.lanelet_network
    start_ids = net.find_lanelet_by_position([np.asarray(init.position)])[0]
    if not start_ids:
        raise CommonRoadError(f"{name}: the initial position {init.position} lies on no lanelet")

    def misalign(i: int) -> float:  # a lanelet's direction at the start against the initial orientation
        c = net.find_lanelet_by_id(i).center_vertices
        j = int(np.argmin(np.linalg.norm(c - init.position, axis=1)))
        j = min(j, len(c) - 2)
        h = math.atan2(*(c[j + 1] - c[j])[::-1])
        return abs((h - init.orientation + math.pi) % (2 * math.pi) - math.pi)

    goal_pos = getattr(goal, "position", None)
    goal_shape = _shapely(goal_pos) if goal_pos is not None else None
    # the start lanelet: among those at the initial position heading its way (best aligned first),
    # the first whose route reaches the goal
    ranked = sorted(start_ids, key=misalign)
    routes = [(i, _route(net, i, goal_shape)) for i in ranked if misalign(i) < 0.5] or [
        (ranked[0], _route(net, ranked[0], goal_shape))
    ]

    def reaches(route: list[int]) -> bool:
        return goal_shape is None or any(
            net.find_lanelet_by_id(i).polygon.shapely_object.intersects(goal_shape) for i in route
        )

    start_id, route = next(((i, r) for i, r in routes if reaches(r)), routes[0])
    centre = np.concatenate(
        [net.find_lanelet_by_id(i).center_vertices[(1 if n else 0) :] for n, i in enumerate(route)]
    )
    frame = Frame.from_polyline(centre)
    start_lt = net.find_lanelet_by_id(start_id)
    widths = np.linalg.norm(start_lt.left_vertices - start_lt.right_vertices, axis=1)
    width = float(np.median(widths))

    # time: k scenario steps a lattice step, the goal window on the lattice
    t_win = getattr(goal, "time_step", None)
    sc_lo, sc_hi = (int(t_win.start), int(t_win.end)) if t_win is not None else (1, 100)  # none: 100 steps
    sc_lo -= int(init.time_step)
    sc_hi -= int(init.time_step)
    if sc_hi < 1:
        raise CommonRoadError(f"{name}: the goal's time window ends before the first step")
    k = _pick_k(max(sc_lo, 1), sc_hi, max(1, int(round(max_lattice_dt / float(scenario.dt)))))
    dt = k * float(scenario.dt)
    t_lo, t_hi = max(1, -(-max(sc_lo, 1) // k)), sc_hi // k
    horizon = t_hi + 1

    # space: one unit of acceleration ~ NOMINAL_ACCEL, the initial speed a whole number of cells
    v0 = max(float(init.velocity), 0.0)
    cell = NOMINAL_ACCEL * dt * dt
    v0_cells = int(round(v0 * dt / cell))
    if v0_cells >= 1:
        cell = v0 * dt / v0_cells
    goal_v = getattr(goal, "velocity", None)
    v_cap = max(1.3 * v0, 15.0, 1.1 * float(goal_v.end) if goal_v is not None else 0.0)
    v_cap = min(v_cap, 45.0)
    max_speed = max(int(math.ceil(v_cap * dt / cell)), v0_cells, 1)
    ego_cells = int(math.ceil(EGO_LENGTH / cell)) + 1

    s_init, d_init = frame.to_sd(np.asarray(init.position)[None])
    front0 = float(s_init[0]) + EGO_LENGTH / 2
    c0 = ego_cells + 1
    origin = front0 - c0 * cell
    # road length: as far as the ego can drive by the horizon, and no further than the route
    route_end = float(frame.s[-1]) - 150.0
    reach = front0 + horizon * max_speed * cell
    far = route_end
    if goal_shape is not None:
        gs, _ = frame.to_sd(_vertices(goal_pos))
        far = min(route_end, max(float(gs.max()), front0) + EGO_LENGTH)
    length_m = max(min(reach, far), front0 + 2 * cell) - origin
    cells = max(int(math.ceil(length_m / cell)), c0 + 2)
    n_right = _neighbours(net, start_id, "adj_right")
    n_left = _neighbours(net, start_id, "adj_left")
    lanes = n_right + 1 + n_left
    hw = learnheur.make(
        "Highway-v0",
        lanes=lanes,
        goal_distance=cells,
        horizon=horizon,
        max_speed=max_speed,
        max_accel=1,
        max_brake=2,
        ego_length=ego_cells,
        margin=0,
        density=0.0,
        substeps=k,
        comfort=comfort,
        min_lane_change_speed=max(1, int(math.ceil(width / (math.tan(MAX_LANE_CHANGE_YAW) * cell)))),
    )
    offsets = (np.arange(lanes) - n_right) * width  # lattice lane -> d of its centre
    road = hw.road
    cell_far = origin + np.arange(road) * cell  # far end of each cell (the front's position)

    # the road: a lane's cell is taken where the drivable lanelets do not hold the ego's width
    allowed = _same_direction(net, route)
    s_pts = np.stack([cell_far - cell, cell_far - cell / 2, cell_far], axis=1)  # (road, 3)
    occ_road = np.zeros((lanes, road), dtype=bool)
    for lane in range(lanes):
        ds = np.array([-EGO_WIDTH / 2, 0.0, EGO_WIDTH / 2]) + offsets[lane]
        ss = np.repeat(s_pts[:, :, None], 3, axis=2).ravel()
        dd = np.broadcast_to(ds, (road, 3, 3)).ravel()
        xy, _ = frame.to_xy(ss, dd)
        found = net.find_lanelet_by_position(list(xy))
        ok = np.array([any(i in allowed for i in ids) for ids in found]).reshape(road, 9)
        occ_road[lane] = ~ok.all(axis=1)

    # traffic: every obstacle's occupancy at every scenario step, projected and stretched
    n_sc = (horizon - 1) * k + 1
    occ_sc = np.repeat(occ_road[None], n_sc, axis=0)
    # a lane's band: where the ego's body is while it keeps the lane; an obstacle inside the gap
    # between two bands (narrower than the gap) takes both, for the lane changes across it
    lane_lo, lane_hi = offsets - EGO_WIDTH / 2, offsets + EGO_WIDTH / 2
    for ob in scenario.obstacles:
        rings, steps = [], []
        for j in range(n_sc):
            o = ob.occupancy_at_time(int(init.time_step) + j)
            if o is not None:
                for ring in _rings(o.shape):
                    rings.append(_densify(ring, 0.2))
                    steps.append(j)
        if not rings:
            continue
        s_all, d_all = frame.to_sd(np.concatenate(rings))
        ends = np.cumsum([len(r) for r in rings])
        for j, s_v, d_v in zip(steps, np.split(s_all, ends[:-1]), np.split(d_all, ends[:-1])):
            _mark(occ_sc[j], s_v, d_v, lane_lo, lane_hi, margin, lateral_margin, origin, cell)
    occ = occ_sc[::k]  # the lattice's own steps
    sub = np.stack([occ_sc[t * k : t * k + k + 1] for t in range(horizon - 1)])  # (T - 1, k + 1, L, road)

    # goal: the ego's centre inside the goal shape; the time and speed windows
    if goal_pos is None:
        goal_cells = np.ones((lanes, road), dtype=bool)
    else:
        from shapely.geometry import Point

        centre_s = cell_far - EGO_LENGTH / 2
        goal_cells = np.zeros((lanes, road), dtype=bool)
        for lane in range(lanes):
            xy, _ = frame.to_xy(centre_s, np.full(road, offsets[lane]))
            goal_cells[lane] = [goal_shape.contains(Point(p)) for p in xy]
        if not goal_cells.any():
            raise CommonRoadError(f"{name}: no lane cell of the route has its centre in the goal position")
    if goal_v is not None:
        v_lo = max(0, int(math.ceil(float(goal_v.start) * dt / cell - 1e-9)))
        v_hi = min(max_speed, int(math.floor(float(goal_v.end) * dt / cell + 1e-9)))
        if v_lo > v_hi:
            raise CommonRoadError(f"{name}: the goal's speed interval holds no lattice speed")
    else:
        v_lo, v_hi = 0, max_speed
    lane0 = int(np.argmin(np.abs(offsets - d_init[0])))
    start = (0, c0, lane0, v0_cells)
    try:
        problem = hw.problem(
            occ,
            start,
            goal_cells=goal_cells,
            goal_window=np.array([t_lo, t_hi, v_lo, v_hi]),
            substep_occupancy=sub,
        )
    except ValueError as exc:
        raise CommonRoadError(f"{name}: {exc}") from exc
    return LatticeScenario(hw, problem, frame, scenario, pp, k, cell, origin, width, offsets, name)


def procedural_twin(ls: LatticeScenario, *, density: float | None = None, gap: float = 25.0) -> Highway:
    """A ``Highway-v0`` with the scenario's lattice (lanes, cells, speeds, steps, car length, comfort)
    and procedural traffic sized like it, for training a heuristic on procedural data only.

    Vehicles are 4-5 m long, drive at 30-80 % of the lattice's speed limit, one every ``gap`` metres
    per lane on average (``density`` in vehicles per 10 cells overrides it), with the 0.5 m margin;
    goal regions are drawn like planning problems' (``goals="random"``). Its field encoder equals
    the scenario domain's, so a model trained on it serves the scenario."""
    hw = ls.domain
    cell = ls.cell
    return learnheur.make(
        "Highway-v0",
        lanes=hw.lanes,
        goal_distance=hw.goal_distance,
        horizon=hw.horizon,
        max_speed=hw.max_speed,
        max_accel=hw.max_accel,
        max_brake=hw.max_brake,
        ego_length=hw.ego_length,
        margin=max(1, int(math.ceil(0.5 / cell))),
        density=10 * cell / gap if density is None else density,
        traffic_speed=(max(1, int(round(0.3 * hw.max_speed))), max(1, int(round(0.8 * hw.max_speed)))),
        comfort=hw.comfort,
        min_lane_change_speed=hw.min_lane_change_speed,
        goals="random",
        vehicle_length=(int(math.ceil(4.0 / cell)), int(math.ceil(5.0 / cell))),
    )


# ---------------------------------------------------------------------------------------- back
def to_trajectory(ls: LatticeScenario, path: Sequence) -> list[Any]:
    """The lattice path (ending in ``GOAL``) as CommonRoad states at the scenario's time step:
    position (the ego's centre), orientation, velocity, time step. Between lattice states the
    centre moves linearly along and across the road, inside the cells and lanes the lattice checked.
    The first state is the planning problem's initial state."""
    _require()
    from commonroad.scenario.state import CustomState

    hw, p = ls.domain, ls.problem
    states = [tuple(x) for x in path if tuple(x) != GOAL]
    if path and tuple(path[-1]) == GOAL:
        states.append(hw.arrival(p, states[-1]))
    t = np.array([x[0] for x in states], dtype=np.float64) * ls.steps_per_lattice_step
    s = ls.origin + np.array([x[1] for x in states], dtype=np.float64) * ls.cell - EGO_LENGTH / 2
    d = ls.offsets[[x[2] for x in states]]
    steps = np.arange(int(t[0]), int(t[-1]) + 1)
    s_j, d_j = np.interp(steps, t, s), np.interp(steps, t, d)
    # the start is the planning problem's own: its small offset from the lane's centre fades out
    # over the first lattice step
    init = ls.planning_problem.initial_state
    _, d0 = ls.frame.to_sd(np.asarray(init.position)[None])
    d_j = d_j + (float(d0[0]) - d[0]) * np.clip(1 - steps / ls.steps_per_lattice_step, 0, 1)
    xy, heading = ls.frame.to_xy(s_j, d_j)
    dt = float(ls.scenario.dt)
    ds = np.gradient(s_j, dt) if len(s_j) > 1 else np.zeros(1)
    dd = np.gradient(d_j, dt) if len(d_j) > 1 else np.zeros(1)
    # the heading follows the road, turned by the lateral motion while the car moves (at a standstill
    # the lateral term is undefined, and the car keeps the road's heading)
    yaw = heading + np.where(ds > 0.5, np.arctan2(dd, np.maximum(ds, 0.5)), 0.0)
    speed = np.hypot(ds, dd)
    xy[0], yaw[0], speed[0] = np.asarray(init.position), float(init.orientation), float(init.velocity)
    t0 = int(init.time_step)
    return [
        CustomState(
            position=xy[i].copy(),
            orientation=float(yaw[i]),
            velocity=float(speed[i]),
            time_step=t0 + int(steps[i]),
        )
        for i in range(len(steps))
    ]


@dataclasses.dataclass
class DrivabilityReport:
    """What ``commonroad-drivability-checker`` and the goal say about a trajectory."""

    collision_free: bool
    on_road: bool
    goal_reached: bool
    steps: int

    @property
    def accepted(self) -> bool:
        return self.collision_free and self.on_road and self.goal_reached


def check_trajectory(ls: LatticeScenario, states: Sequence[Any]) -> DrivabilityReport:
    """Check ``states`` (from :func:`to_trajectory`) with the drivability checker: the ego's
    rectangle against every obstacle of the scenario and against the road boundary, and its last
    state against the planning problem's goal (position, orientation, time, speed)."""
    _require()
    from commonroad.geometry.shape import Rectangle
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.trajectory import Trajectory
    from commonroad_dc.boundary.boundary import create_road_boundary_obstacle
    from commonroad_dc.collision.collision_detection.pycrcc_collision_dispatch import (
        create_collision_checker,
        create_collision_object,
    )

    traj = Trajectory(int(states[0].time_step), list(states))
    ego = create_collision_object(TrajectoryPrediction(traj, Rectangle(EGO_LENGTH, EGO_WIDTH)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        checker = create_collision_checker(ls.scenario)
        _, boundary = create_road_boundary_obstacle(ls.scenario, method="obb_rectangles")
    collision_free = not checker.collide(ego)
    on_road = not boundary.collide(ego)
    goal_reached = bool(ls.planning_problem.goal.is_reached(states[-1]))
    return DrivabilityReport(collision_free, on_road, goal_reached, len(states))


def write_solution(ls: LatticeScenario, states: Sequence[Any], out_dir: str | Path) -> Path:
    """Write the trajectory as a CommonRoad solution file (point-mass model, BMW 320i, cost
    function WX1, one the point-mass model supports) into ``out_dir``; returns its path."""
    _require()
    from commonroad.common.solution import (
        CommonRoadSolutionWriter,
        CostFunction,
        PlanningProblemSolution,
        Solution,
        VehicleModel,
        VehicleType,
    )
    from commonroad.scenario.state import PMState
    from commonroad.scenario.trajectory import Trajectory

    pm = [
        PMState(
            position=np.asarray(x.position, dtype=np.float64),
            velocity=float(x.velocity * math.cos(x.orientation)),
            velocity_y=float(x.velocity * math.sin(x.orientation)),
            time_step=int(x.time_step),
        )
        for x in states
    ]
    pps = PlanningProblemSolution(
        planning_problem_id=ls.planning_problem.planning_problem_id,
        vehicle_model=VehicleModel.PM,
        vehicle_type=VehicleType.BMW_320i,
        cost_function=CostFunction.WX1,
        trajectory=Trajectory(pm[0].time_step, pm),
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    solution = Solution(ls.scenario.scenario_id, [pps])
    writer = CommonRoadSolutionWriter(solution)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        writer.write_to_file(output_path=str(out), overwrite=True)
    found = sorted(out.glob(f"solution_*{ls.scenario.scenario_id}*.xml"))
    if not found:
        raise CommonRoadError(f"the solution writer left no file for {ls.scenario.scenario_id} in {out}")
    return found[-1]

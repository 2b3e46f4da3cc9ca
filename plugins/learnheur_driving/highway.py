"""``Highway-v0``: an ego vehicle on a multi-lane road among moving traffic, on a space-time lattice.

A state is ``(t, s, lane, v)``: time step, the cell of the ego's front along the road, its lane and
its speed (cells per step). An action picks an acceleration ``a`` in ``[-max_brake, max_accel]`` and a
lane move in ``{-1, 0, +1}`` (a lane change ends at speed >= ``min_lane_change_speed``, 1 by default): ``v' = v + a`` (in ``[0, max_speed]``),
``s' = s + v'``, ``t' = t + 1``. A move is valid when the cells the ego sweeps, from its rear at ``s``
to its front at ``s'``, are free of traffic in every lane it uses, both at ``t`` and at ``t + 1``
(the traffic grid already carries the safety margin), and ``t + 1 < horizon``. With ``substeps =
k`` (CommonRoad scenarios, whose own time step is finer than the lattice's), the problem also holds
the traffic at ``k + 1`` instants of every step, and a move is valid when the ego's footprint, moving
linearly from ``s`` to ``s'``, is free at each of them.

**Goal region.** Each problem carries its goal region in its context: ``goal_cells[lane, s]``
(where the ego's front may arrive, over the road's ``road`` cells, so past the lattice's last cell
too) and ``goal_window = (t_lo, t_hi, v_lo, v_hi)`` (arrival time step and speed, inclusive). The
procedural default is "front at or past ``goal_distance``, any lane, speed and time"; a CommonRoad
planning problem gives a stretch of lanes, a time window and a speed interval
(:mod:`learnheur_driving.commonroad`). The lattice has one absorbing state for the region,
:data:`GOAL`: a valid move whose end ``(t', s', lane', v')`` lies in the region leads to ``GOAL``
instead. So backward search starts from the region (every move into it is a predecessor of ``GOAL``)
without any special case in the engine, and a path's cost is its arrival time.

**Cost.** ``1 + comfort * (|a| / max_accel + |lane move|)`` per step: time, plus an optional comfort
term (default 0).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from learnheur.domain import Domain, DomainSpecs, Problem
from learnheur_driving.traffic import occupancy as traffic_occupancy
from learnheur_driving.traffic import random_traffic, substep_occupancy

__all__ = ["GOAL", "Highway", "min_steps"]

#: The map-shaped encoder: its name, version and the divisor of its step counts.
FIELD_ENCODER_NAME, FIELD_ENCODER_VERSION, FIELD_SCALE = "highway-space-time", 1, 32.0

#: The absorbing goal state: the region ``s >= goal_distance``.
GOAL = (-1, -1, -1, -1)

State = tuple[int, int, int, int]


def min_steps(distance: int, speed: int, max_speed: int, max_accel: int) -> int:
    """The fewest steps that cover ``distance`` cells from ``speed``: full acceleration, capped at
    ``max_speed`` (``0`` for ``distance <= 0``; ``inf`` if the car can never move)."""
    if distance <= 0:
        return 0
    n, covered, v = 0, 0, speed
    while covered < distance:
        v = min(v + max_accel, max_speed)
        if v <= 0:
            return math.inf  # type: ignore[return-value]
        covered += v
        n += 1
    return n


def _footprint(s, v2, j: int, k: int, length: int):
    """The cells the ego covers at instant ``j / k`` of a move from front ``s`` at speed ``v2``: its
    front at ``s + v2 * j / k``, rounded outwards (works on ints and on arrays)."""
    lo = (s * k + v2 * j) // k  # floor of the front
    hi = -((-(s * k + v2 * j)) // k)  # ceil of the front
    return lo - length + 1, hi


try:  # pragma: no cover - exercised when numba is installed
    import numba

    @numba.njit(cache=True, nogil=True, inline="always")
    def _move_to(rules, ti, si, li, vi, a, dl):
        # where one move goes: -2 invalid, -1 into the goal region, else the flat (t, s, lane, v)
        # position of the state it reaches (the rules of Highway._move, in compiled form); rules as
        # Highway._move_rules makes them
        pre, sub, cells, window, ego_length, min_lc, G, T, V = rules
        L, R = pre.shape[1], cells.shape[1]
        k = sub.shape[1] - 1  # sub-step instants a step (-1: no sub-steps, the sweep at t and t + 1)
        v2, l2, t2 = vi + a, li + dl, ti + 1
        if v2 < 0 or v2 >= V or l2 < 0 or l2 >= L or t2 >= T:
            return -2
        if dl != 0 and v2 < min_lc:
            return -2
        s2 = si + v2
        rear = si - ego_length + 1
        for m in range(2 if dl != 0 else 1):
            ln = li if m == 0 else l2
            if k < 0:
                lo, hi = max(rear, 0), min(s2, R - 1)
                if lo <= hi and (
                    pre[ti, ln, hi + 1] != pre[ti, ln, lo] or pre[t2, ln, hi + 1] != pre[t2, ln, lo]
                ):
                    return -2
            else:
                for q in range(k + 1):
                    front = si * k + v2 * q
                    lo = max(front // k - ego_length + 1, 0)
                    hi = min(-((-front) // k), R - 1)
                    if lo <= hi and sub[ti, q, ln, hi + 1] != sub[ti, q, ln, lo]:
                        return -2
        if cells[l2, min(s2, R - 1)] and window[0] <= t2 <= window[1] and window[2] <= v2 <= window[3]:
            return -1
        if s2 >= G:  # past the lattice's last cell only into the region
            return -2
        return ((t2 * G + s2) * L + l2) * V + v2

    @numba.njit(cache=True, nogil=True)
    def _edges_numba(rules, ids, t, s, lane, v, actions, goal, valid, target):
        # the numpy pass of Highway._edges, node by node and action by action (the same arrays; tested)
        flat = ids.ravel()
        for i in range(len(t)):
            for j in range(len(actions)):
                to = _move_to(rules, t[i], s[i], lane[i], v[i], actions[j, 0], actions[j, 1])
                if to == -2:
                    target[i, j] = -1
                    continue
                target[i, j] = goal if to == -1 else flat[to]
                valid[i, j] = True

    @numba.njit(cache=True, nogil=True)
    def _reaches_numba(rules, start, actions):
        # whether some path leads from start (t, s, lane, v) into the goal region: the graph's
        # reachability, time layer by time layer, without the graph (the same answer as A*; tested).
        # A move's sweep covers the footprint it ends in, so every position it reaches is a node.
        pre, G, T, V = rules[0], rules[6], rules[7], rules[8]
        L = pre.shape[1]
        seen = np.zeros(T * G * L * V, dtype=np.bool_)
        seen[((start[0] * G + start[1]) * L + start[2]) * V + start[3]] = True
        layer = G * L * V
        for ti in range(start[0], T):
            for x in range(layer):
                if not seen[ti * layer + x]:
                    continue
                si, li, vi = x // (L * V), (x // V) % L, x % V
                for j in range(len(actions)):
                    to = _move_to(rules, ti, si, li, vi, actions[j, 0], actions[j, 1])
                    if to == -1:
                        return True
                    if to >= 0:
                        seen[to] = True
        return False

    @numba.njit(cache=True, nogil=True)
    def _csr_numba(valid, target, action_cost, goal, forward):
        # array_graph's CSR from the moves (the same arrays as its numpy path; tested)
        n, A = valid.shape
        counts = np.zeros(n + 2, dtype=np.int64)
        for i in range(n):
            for j in range(A):
                if valid[i, j]:
                    counts[(i if forward else target[i, j]) + 1] += 1
        indptr = np.cumsum(counts)
        m = indptr[n + 1]
        indices, costs = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.float64)
        pos = indptr[:-1].copy()
        if forward:  # a node's moves in action order
            for i in range(n):
                for j in range(A):
                    if valid[i, j]:
                        indices[pos[i]], costs[pos[i]] = target[i, j], action_cost[j]
                        pos[i] += 1
            return indptr, indices, costs
        for j in range(A):  # predecessors of a node in action order (one source per action) ...
            for i in range(n):
                d = target[i, j]
                if valid[i, j] and d != goal:
                    indices[pos[d]], costs[pos[d]] = i, action_cost[j]
                    pos[d] += 1
        for i in range(n):  # ... and of GOAL in the forward moves' own (source-major) order
            for j in range(A):
                if valid[i, j] and target[i, j] == goal:
                    indices[pos[goal]], costs[pos[goal]] = i, action_cost[j]
                    pos[goal] += 1
        return indptr, indices, costs

    @numba.njit(cache=True, nogil=True)
    def _field_index_numba(st, V):
        # Highway.field_index in one pass (the same arrays; tested)
        n = st.shape[0]
        slot, row, col = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
        for i in range(n):
            if st[i, 0] < 0:
                slot[i], row[i], col[i] = -1, 0, 0
            else:
                slot[i], row[i], col[i] = (
                    np.int64(st[i, 2]) * V + np.int64(st[i, 3]),
                    np.int64(st[i, 0]),
                    np.int64(st[i, 1]),
                )
        return slot, row, col

    @numba.njit(cache=True, nogil=True)
    def _field_positions_numba(st, V, h, w, outside_slot):
        # Highway.field_positions in one pass over the states (the default's values; tested)
        n = st.shape[0]
        pos = np.empty(n, np.int64)
        for i in range(n):
            if st[i, 0] < 0:
                pos[i] = outside_slot
            else:
                slot = np.int64(st[i, 2]) * V + np.int64(st[i, 3])
                pos[i] = (slot * h + np.int64(st[i, 0])) * w + np.int64(st[i, 1])
        return pos

except ImportError:  # pragma: no cover
    _edges_numba = _csr_numba = _reaches_numba = _field_index_numba = _field_positions_numba = None


def region_ahead(goal_cells: np.ndarray, length: int, road: int) -> np.ndarray:
    """Per lattice cell ``s < length``, the distance to the nearest cell at or after ``s`` that is in
    the region in some lane (``road`` where there is none)."""
    any_lane = np.asarray(goal_cells)[:, :road].any(axis=0)
    cell = np.arange(road)
    nearest = np.minimum.accumulate(np.where(any_lane, cell, road)[::-1])[::-1]
    return np.where(nearest < road, nearest - cell, road)[:length]


class Highway(Domain):
    """A straight road of ``lanes`` lanes, traffic with known trajectories, the ego from ``(0, s0,
    lane0, v0)`` to the region ``s >= goal_distance``.

    Parameters
    ----------
    lanes, goal_distance, horizon
        Lanes, the distance to the goal region (cells), and the last time step + 1.
    max_speed, max_accel, max_brake
        Speed limit (cells per step) and acceleration bounds (cells per step per step).
    ego_length, margin
        The ego's length and the safety margin around every other vehicle (cells).
    density, traffic_speed, slowdown, lane_change, vehicle_length
        Procedural traffic (:func:`learnheur_driving.traffic.random_traffic`): vehicles per 10 cells
        per lane, their base speed range, how often they brake and change lanes, and their lengths
        (cells).
    comfort
        Weight of the comfort term in the cost (0: time alone).
    min_lane_change_speed
        The least speed (cells per step) a lane change ends at: a lane change takes one step, and at
        low speed it would turn the car across the road.
    field_base
        The admissible bound a map-shaped model's factor multiplies (:meth:`base_fields`): ``"h_adm"``
        or ``"any-lane"`` (:class:`learnheur_driving.bounds.AnyLaneBound`, traffic-aware; one backward
        pass over ``(t, s, v)`` per problem).
    goals
        The region :meth:`sample_problem` draws: ``"end"`` (every cell from ``goal_distance`` on, any
        time and speed) or ``"random"`` (a stretch of some lanes, an arrival window in time and one in
        speed, as CommonRoad planning problems give them).
    substeps
        ``None`` (procedural traffic): a move from ``t`` is valid when the ego's whole sweep is free
        at ``t`` and at ``t + 1``. ``k`` (CommonRoad scenarios, :mod:`learnheur_driving.commonroad`):
        each problem holds ``substep_occupancy[t, j, lane, s]``, the traffic at instant ``j / k`` of
        step ``t`` (``(horizon - 1, k + 1, lanes, >= road)``), and a move is valid when the cells of
        the ego's footprint at each instant, its front at ``s + v' j / k`` (rounded outwards), are
        free in every lane it uses.

    Heuristic
    ---------
    ``lower_bound(p, x, GOAL)`` for ``x = (t, s, lane, v)`` is ``max(1, min_steps(ahead(s), v), t_lo -
    t)``, where ``ahead(s)`` is the distance from ``s`` to the nearest region cell at or after it in any
    lane: the exact cost-to-go of a relaxation (no traffic, lanes, speed window or comfort term)
    that keeps the region's nearest cells and the window's opening. Every real move is a move of the
    relaxation and costs at least 1, so the bound never exceeds the true cost (admissible); each of
    the three terms satisfies ``h(x) <= 1 + h(x')`` on every move (the exact cost-to-go of a
    relaxation, a constant, and a count of steps that falls by one a step), so their maximum does
    too (consistent). A state from which the relaxation cannot arrive by ``t_hi`` (``t + h > t_hi``,
    or no region cell ahead) gets ``horizon``: it cannot reach the region at all, and its successors
    cannot either, so the constant keeps both properties. To any other target ``x'`` the bound is
    ``t' - t`` (each step costs at least 1 and advances time by 1), exact in time and consistent.
    Both are checked against exact backward Dijkstra by :func:`learnheur.testing.check_domain` and a
    hypothesis test.
    """

    specs = DomainSpecs(reversible=False, consistent_lower_bound=True, state_dim=4, field_symmetry="mirror")

    def __init__(
        self,
        lanes: int = 3,
        goal_distance: int = 100,
        horizon: int = 30,
        max_speed: int = 8,
        max_accel: int = 1,
        max_brake: int = 2,
        ego_length: int = 3,
        margin: int = 1,
        density: float = 1.0,
        traffic_speed: Sequence[int] = (2, 6),
        slowdown: float = 0.3,
        lane_change: float = 0.3,
        comfort: float = 0.0,
        max_resample: int = 1000,
        substeps: int | None = None,
        min_lane_change_speed: int = 1,
        goals: str = "end",
        vehicle_length: Sequence[int] = (2, 3),
        field_base: str = "h_adm",
    ):
        for name, v, lo in (
            ("lanes", lanes, 1),
            ("goal_distance", goal_distance, 2),
            ("horizon", horizon, 2),
            ("max_speed", max_speed, 1),
            ("max_accel", max_accel, 1),
            ("max_brake", max_brake, 0),
            ("ego_length", ego_length, 1),
            ("margin", margin, 0),
            ("min_lane_change_speed", min_lane_change_speed, 1),
        ):
            if not (isinstance(v, (int, np.integer)) and v >= lo):
                raise ValueError(f"{name} must be an int >= {lo}, got {v!r}")
        lo, hi = (int(x) for x in traffic_speed)
        if not 0 <= lo <= hi:
            raise ValueError(
                f"traffic_speed must be (low, high) with 0 <= low <= high, got {traffic_speed!r}"
            )
        if not (math.isfinite(density) and density >= 0):
            raise ValueError(f"density must be a number >= 0, got {density!r}")
        if not (math.isfinite(comfort) and comfort >= 0):
            raise ValueError(f"comfort must be a number >= 0, got {comfort!r}")
        self.lanes, self.goal_distance, self.horizon = int(lanes), int(goal_distance), int(horizon)
        self.max_speed, self.max_accel, self.max_brake = int(max_speed), int(max_accel), int(max_brake)
        self.ego_length, self.margin = int(ego_length), int(margin)
        self.density, self.traffic_speed = float(density), (lo, hi)
        self.slowdown, self.lane_change = float(slowdown), float(lane_change)
        self.comfort = float(comfort)
        if substeps is not None and not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise ValueError(f"substeps must be None or an int >= 1, got {substeps!r}")
        self.substeps = None if substeps is None else int(substeps)
        self.min_lane_change_speed = int(min_lane_change_speed)
        if goals not in ("end", "random"):
            raise ValueError(f"goals must be 'end' or 'random', got {goals!r}")
        self.goals = goals
        vl = tuple(int(x) for x in vehicle_length)
        if len(vl) != 2 or not 1 <= vl[0] <= vl[1]:
            raise ValueError(
                f"vehicle_length must be (low, high) cells with 1 <= low <= high, got {vehicle_length!r}"
            )
        self.vehicle_length = vl
        if field_base not in ("h_adm", "any-lane"):
            raise ValueError(f"field_base must be 'h_adm' or 'any-lane', got {field_base!r}")
        self.field_base = field_base
        self.max_resample = int(max_resample)
        #: Cells of traffic tracked: the ego's sweep never reaches past the region's start + max_speed.
        self.road = self.goal_distance + self.max_speed + 1
        self._actions = [
            (a, dl)
            for a in range(-self.max_brake, self.max_accel + 1)
            for dl in (0, -1, 1)
            if self.lanes > 1 or dl == 0
        ]
        self._action_array = np.array(self._actions, dtype=np.int64).reshape(len(self._actions), 2)
        # min_steps for every distance the lattice holds (the last row: no region cell ahead)
        self._min_steps = np.array(
            [
                [min_steps(d, v, self.max_speed, self.max_accel) for v in range(self.max_speed + 1)]
                for d in range(self.road + 1)
            ],
            dtype=np.float64,
        )
        self._min_steps[-1] = math.inf  # the row of "no region cell ahead"

    def params(self) -> dict[str, Any]:
        return {
            "lanes": self.lanes,
            "goal_distance": self.goal_distance,
            "horizon": self.horizon,
            "max_speed": self.max_speed,
            "max_accel": self.max_accel,
            "max_brake": self.max_brake,
            "ego_length": self.ego_length,
            "margin": self.margin,
            "density": self.density,
            "traffic_speed": list(self.traffic_speed),
            "slowdown": self.slowdown,
            "lane_change": self.lane_change,
            "comfort": self.comfort,
            "substeps": self.substeps,
            "min_lane_change_speed": self.min_lane_change_speed,
            "goals": self.goals,
            "vehicle_length": list(self.vehicle_length),
            "field_base": self.field_base,
        }

    def cache_params(self) -> dict[str, Any]:
        """:meth:`params` without ``field_base``: it shapes the learned field's inputs only, never the
        lattice or its tables, so two domains that differ in it (a learned run on the any-lane base
        beside an ``h_adm`` one) share a problem's lattice instead of building it twice (135 ms a
        problem on a 400-cell, 80-step road)."""
        return {k: v for k, v in self.params().items() if k != "field_base"}

    # ------------------------------------------------------------------ problems
    def problem(
        self,
        occupancy_grid: Any,
        start: Sequence[int],
        *,
        goal_cells: Any = None,
        goal_window: Sequence[int] | None = None,
        substep_occupancy: Any = None,
    ) -> Problem:
        """A problem from a traffic grid ``occ[t, lane, s]`` (``(horizon, lanes, >= road)`` bool, the
        safety margin included) and the ego's start ``(t, s, lane, v)``.

        The goal region: ``goal_cells`` ``(lanes, >= road)`` bool, where the front may arrive (default:
        every cell from ``goal_distance`` on), and ``goal_window`` ``(t_lo, t_hi, v_lo, v_hi)``, the
        arrival time step and speed, inclusive (default: any). A domain with ``substeps = k`` also
        needs ``substep_occupancy`` ``(horizon - 1, k + 1, lanes, >= road)`` bool."""
        occ = np.asarray(occupancy_grid)
        if occ.ndim != 3 or occ.dtype != bool:
            raise ValueError(
                f"the traffic grid must be a 3-D bool array occ[t, lane, s], got {occ.dtype} {occ.shape}"
            )
        if occ.shape[0] != self.horizon or occ.shape[1] != self.lanes or occ.shape[2] < self.road:
            raise ValueError(
                f"the traffic grid is {occ.shape}; this domain needs ({self.horizon}, {self.lanes}, >= {self.road})"
            )
        cells = self.default_goal_cells() if goal_cells is None else np.asarray(goal_cells)
        if (
            cells.ndim != 2
            or cells.dtype != bool
            or cells.shape[0] != self.lanes
            or cells.shape[1] < self.road
        ):
            raise ValueError(
                f"goal_cells must be a bool array (lanes, >= road) = ({self.lanes}, >= {self.road}), "
                f"got {cells.dtype} {cells.shape}"
            )
        window = self.default_goal_window() if goal_window is None else np.asarray(goal_window)
        if window.shape != (4,) or not np.issubdtype(window.dtype, np.integer):
            raise ValueError(f"goal_window must be four ints (t_lo, t_hi, v_lo, v_hi), got {goal_window!r}")
        t_lo, t_hi, v_lo, v_hi = (int(x) for x in window)
        if not (1 <= t_lo <= t_hi < self.horizon and 0 <= v_lo <= v_hi <= self.max_speed):
            raise ValueError(
                f"goal_window {tuple(window.tolist())} is empty or outside the lattice "
                f"(1 <= t_lo <= t_hi < {self.horizon}, 0 <= v_lo <= v_hi <= {self.max_speed})"
            )
        if not cells[:, : self.road].any():
            raise ValueError("goal_cells marks no cell of the road: the goal region is empty")
        context = {
            "occupancy": np.ascontiguousarray(occ[:, :, : self.road]),
            "goal_cells": np.ascontiguousarray(cells[:, : self.road]),
            "goal_window": window.astype(np.int64),
        }
        if self.substeps is not None:
            sub = None if substep_occupancy is None else np.asarray(substep_occupancy)
            want = (self.horizon - 1, self.substeps + 1, self.lanes)
            if (
                sub is None
                or sub.ndim != 4
                or sub.dtype != bool
                or sub.shape[:3] != want
                or sub.shape[3] < self.road
            ):
                raise ValueError(
                    f"substeps={self.substeps} needs substep_occupancy, a bool array {want + ('>= ' + str(self.road),)}, "
                    f"got {None if sub is None else (sub.dtype, sub.shape)}"
                )
            context["substep_occupancy"] = np.ascontiguousarray(sub[..., : self.road])
        elif substep_occupancy is not None:
            raise ValueError("substep_occupancy is given, but the domain has substeps=None")
        p = Problem(tuple(int(x) for x in start), GOAL, context)
        self.validate_state(p, p.start, role="start")
        return p

    def default_goal_cells(self) -> np.ndarray:
        """The procedural region: every cell from ``goal_distance`` on, in every lane."""
        cells = np.zeros((self.lanes, self.road), dtype=bool)
        cells[:, self.goal_distance :] = True
        return cells

    def default_goal_window(self) -> np.ndarray:
        """Any arrival time step and speed."""
        return np.array([1, self.horizon - 1, 0, self.max_speed], dtype=np.int64)

    def sample_problem(self, rng: np.random.Generator) -> Problem:
        """Random traffic and a free start in the first 10 cells, resampled until the region is
        reachable within the horizon."""
        from learnheur.search import astar

        for _ in range(self.max_resample):
            vehicles = random_traffic(
                rng,
                lanes=self.lanes,
                road=self.road,
                horizon=self.horizon,
                density=self.density,
                speed=self.traffic_speed,
                slowdown=self.slowdown,
                lane_change=self.lane_change,
                length=self.vehicle_length,
            )
            occ = traffic_occupancy(
                vehicles, lanes=self.lanes, road=self.road, horizon=self.horizon, margin=self.margin
            )
            start = (
                0,
                int(rng.integers(0, 10)),
                int(rng.integers(self.lanes)),
                int(rng.integers(0, self.max_speed + 1)),
            )
            cells, window = (
                (self.default_goal_cells(), self.default_goal_window())
                if self.goals == "end"
                else self._random_region(rng)
            )
            context = {"occupancy": occ, "goal_cells": cells, "goal_window": window}
            if self.substeps is not None:
                context["substep_occupancy"] = substep_occupancy(
                    vehicles,
                    lanes=self.lanes,
                    road=self.road,
                    horizon=self.horizon,
                    margin=self.margin,
                    substeps=self.substeps,
                )
            p = Problem(start, GOAL, context)
            if not self._footprint_free(p, start):
                continue
            if self._reaches(p) if _reaches_numba is not None else astar(self, p).found:
                return p
        raise ValueError(
            f"could not sample a problem with a reachable goal region in {self.max_resample} tries: "
            "the traffic is too dense for the horizon"
        )

    def _random_region(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A goal region like a CommonRoad planning problem's: a stretch of at least one lane beyond a
        third of the road, an arrival window in the second half of the horizon or later, a speed
        interval."""
        cells = np.zeros((self.lanes, self.road), dtype=bool)
        lo = int(rng.integers(self.goal_distance // 3, self.road - 1))
        hi = int(rng.integers(lo + 1, self.road + 1))
        lanes = rng.random(self.lanes) < 0.5
        lanes[rng.integers(self.lanes)] = True
        cells[np.ix_(lanes, np.arange(lo, hi))] = True
        t_lo = int(rng.integers(max(1, self.horizon // 3), self.horizon))
        t_hi = int(rng.integers(t_lo, self.horizon))
        v_lo = int(rng.integers(0, self.max_speed // 2 + 1))
        v_hi = int(rng.integers(v_lo, self.max_speed + 1))
        return cells, np.array([t_lo, t_hi, v_lo, v_hi], dtype=np.int64)

    def validate_state(self, problem: Problem, state: Any, *, role: str = "state") -> None:
        if state == GOAL:
            return
        if role == "goal":  # the bounds and the field measure the cost to the region, not to a state
            raise ValueError(
                f"goal must be GOAL (the problem's goal region, learnheur_driving.GOAL), got {state!r}: "
                "give a region with goal_cells and goal_window instead"
            )
        if not (
            isinstance(state, tuple)
            and len(state) == 4
            and all(isinstance(x, (int, np.integer)) for x in state)
        ):
            raise ValueError(f"{role} must be a (t, s, lane, v) tuple of ints, got {state!r}")
        t, s, lane, v = state
        if not (
            0 <= t < self.horizon
            and 0 <= s < self.goal_distance
            and 0 <= lane < self.lanes
            and 0 <= v <= self.max_speed
        ):
            raise ValueError(
                f"{role} {state} is outside the lattice (t < {self.horizon}, s < {self.goal_distance}, "
                f"lane < {self.lanes}, v <= {self.max_speed})"
            )
        if not self._footprint_free(problem, state):
            raise ValueError(f"{role} {state} overlaps traffic (or its safety margin) at time step {t}")

    # ------------------------------------------------------------------ model
    def _prefix(self, problem: Problem) -> np.ndarray:
        """Prefix sums of the traffic grid along s: ``P[t, lane, s]`` = taken cells before ``s``."""
        pre = problem.cache.get(self.cache_key("highway.prefix"))
        if pre is None:
            occ = problem.context["occupancy"]
            pre = np.zeros(occ.shape[:2] + (occ.shape[2] + 1,), dtype=np.int32)
            np.cumsum(occ, axis=2, out=pre[:, :, 1:])
            problem.cache[self.cache_key("highway.prefix")] = pre
        return pre

    def _free(self, pre: np.ndarray, t: int, lane: int, a: int, b: int) -> bool:
        """Cells ``a .. b`` of ``lane`` free at ``t`` (cells before the road's start are free)."""
        a, b = max(a, 0), min(b, self.road - 1)
        return a > b or pre[t, lane, b + 1] == pre[t, lane, a]

    def _substep_prefix(self, problem: Problem) -> np.ndarray:
        """Prefix sums of the sub-step traffic along s: ``(horizon - 1, k + 1, lanes, road + 1)``."""
        pre = problem.cache.get(self.cache_key("highway.substep_prefix"))
        if pre is None:
            occ = problem.context["substep_occupancy"]
            pre = np.zeros(occ.shape[:3] + (occ.shape[3] + 1,), dtype=np.int32)
            np.cumsum(occ, axis=3, out=pre[..., 1:])
            problem.cache[self.cache_key("highway.substep_prefix")] = pre
        return pre

    def _move_rules(self, problem: Problem) -> tuple:
        """What the compiled moves read (``_move_to``): the traffic's prefix sums (and the sub-steps',
        empty without them), the goal cells and window, the car's limits and the lattice's size."""
        pre = self._prefix(problem).astype(np.int64)
        sub = (
            self._substep_prefix(problem).astype(np.int64)
            if self.substeps is not None
            else np.zeros((1, 0, 1, 1), dtype=np.int64)
        )
        window = np.array([int(x) for x in problem.context["goal_window"]], dtype=np.int64)
        return (
            pre, sub, problem.context["goal_cells"], window, self.ego_length, self.min_lane_change_speed,
            self.goal_distance, self.horizon, self.max_speed + 1,
        )  # fmt: skip

    def _reaches(self, problem: Problem) -> bool:
        """Whether a path leads from the start into the goal region: A*'s answer, without building
        the lattice (one compiled pass over the states the start reaches, layer by time layer)."""
        start = np.array(problem.start, dtype=np.int64)
        return bool(_reaches_numba(self._move_rules(problem), start, self._action_array))

    def _footprint_free(self, problem: Problem, state: State) -> bool:
        t, s, lane, _ = state
        return self._free(self._prefix(problem), t, lane, s - self.ego_length + 1, s)

    def _move(self, problem: Problem, pre: np.ndarray, t: int, s: int, lane: int, v: int, a: int, dl: int):
        """The state (or ``GOAL``) one move reaches, with its cost, or ``None`` if the move is invalid."""
        v2, lane2, t2 = v + a, lane + dl, t + 1
        if not (0 <= v2 <= self.max_speed and 0 <= lane2 < self.lanes and t2 < self.horizon):
            return None
        if dl and v2 < self.min_lane_change_speed:
            return None
        s2 = s + v2
        rear = s - self.ego_length + 1
        used = (lane, lane2) if dl else (lane,)
        if self.substeps is None:
            for ln in used:
                if not (self._free(pre, t, ln, rear, s2) and self._free(pre, t2, ln, rear, s2)):
                    return None
        else:
            sub, k = self._substep_prefix(problem), self.substeps
            for j in range(k + 1):
                lo, hi = _footprint(s, v2, j, k, self.ego_length)
                for ln in used:
                    if not self._free(sub[t], j, ln, lo, hi):
                        return None
        cost = 1.0 + self.comfort * (abs(a) / self.max_accel + abs(dl))
        cells = problem.context["goal_cells"]
        t_lo, t_hi, v_lo, v_hi = problem.context["goal_window"]
        if cells[lane2, s2] and t_lo <= t2 <= t_hi and v_lo <= v2 <= v_hi:
            return GOAL, cost
        if s2 >= self.goal_distance:
            return None  # past the lattice's last cell outside the region: off the road
        return (t2, s2, lane2, v2), cost

    def successors(self, problem: Problem, state: State) -> Iterable[tuple[State, float]]:
        if state == GOAL:
            return []
        pre = self._prefix(problem)
        t, s, lane, v = state
        out = []
        for a, dl in self._actions:
            m = self._move(problem, pre, t, s, lane, v, a, dl)
            if m is not None:
                out.append(m)
        return out

    def arrival(self, problem: Problem, state: State) -> State:
        """Where the cheapest valid move from ``state`` into the goal region ends, ``(t', s', lane',
        v')``: the state a path's last move reaches (the path itself ends in :data:`GOAL`)."""
        pre = self._prefix(problem)
        t, s, lane, v = state
        best = None
        for a, dl in self._actions:
            m = self._move(problem, pre, t, s, lane, v, a, dl)
            if m is not None and m[0] == GOAL and (best is None or m[1] < best[1]):
                best = ((t + 1, s + v + a, lane + dl, v + a), m[1])
        if best is None:
            raise ValueError(f"no valid move from {state} reaches the goal region")
        return best[0]

    def predecessors(self, problem: Problem, state: State) -> Iterable[tuple[State, float]]:
        pre = self._prefix(problem)
        out = []
        if state == GOAL:  # every valid move into the region (made once per problem)
            made = problem.cache.get(self.cache_key("highway.into_goal"))
            if made is not None:
                return made
            near = np.flatnonzero(self._ahead(problem) <= self.max_speed)
            for t in range(self.horizon - 1):
                for s in near.tolist():
                    for lane in range(self.lanes):
                        for v in range(self.max_speed + 1):
                            if not self._footprint_free(problem, (t, s, lane, v)):
                                continue
                            for a, dl in self._actions:
                                m = self._move(problem, pre, t, s, lane, v, a, dl)
                                if m is not None and m[0] == GOAL:
                                    out.append(((t, s, lane, v), m[1]))
            problem.cache[self.cache_key("highway.into_goal")] = out
            return out
        t2, s2, lane2, v2 = state
        for a, dl in self._actions:
            t, v, lane, s = t2 - 1, v2 - a, lane2 - dl, s2 - v2
            if t < 0 or s < 0 or not (0 <= v <= self.max_speed) or not (0 <= lane < self.lanes):
                continue
            prev = (t, s, lane, v)
            if not self._footprint_free(problem, prev):
                continue
            m = self._move(problem, pre, t, s, lane, v, a, dl)
            if m is not None and m[0] == state:
                out.append((prev, m[1]))
        return out

    def lower_bound(self, problem: Problem, state: State, target: State) -> float:
        if state == GOAL:
            return 0.0
        if target == GOAL:
            return float(self._bound(problem)[state[0], state[1], state[3]])
        return float(max(0, target[0] - state[0]))

    def lower_bound_to(self, problem: Problem, target: State):
        if target == GOAL:
            table = self._bound(problem)

            def to_goal(s: State) -> float:
                return 0.0 if s == GOAL else float(table[s[0], s[1], s[3]])

            return to_goal
        return super().lower_bound_to(problem, target)

    def _ahead(self, problem: Problem) -> np.ndarray:
        """Per cell ``s`` of the lattice, the distance to the nearest region cell at or after it in
        any lane (``road``: none)."""
        made = problem.cache.get(self.cache_key("highway.ahead"))
        if made is None:
            made = problem.cache[self.cache_key("highway.ahead")] = region_ahead(
                problem.context["goal_cells"], self.goal_distance, self.road
            )
        return made

    def _bound(self, problem: Problem) -> np.ndarray:
        """``h_adm`` to the region over ``(t, s, v)`` (the class docstring's bound), once per problem."""
        made = problem.cache.get(self.cache_key("highway.bound"))
        if made is None:
            made = problem.cache[self.cache_key("highway.bound")] = self.bound_table(
                problem.context["goal_cells"], problem.context["goal_window"]
            )
        return made

    def bound_table(self, goal_cells: np.ndarray, goal_window: Sequence[int]) -> np.ndarray:
        """``h_adm`` to a goal region from every ``(t, s, v)`` slot, ``(horizon, goal_distance, V)``
        float64: ``max(1, min_steps(ahead(s), v), t_lo - t)``, or ``horizon`` where the relaxation
        cannot arrive by ``t_hi``."""
        t_lo, t_hi = int(goal_window[0]), int(goal_window[1])
        ahead = region_ahead(np.asarray(goal_cells), self.goal_distance, self.road)
        steps = self._min_steps[ahead]  # (S, V); the row of "none ahead" is inf
        t = np.arange(self.horizon, dtype=np.float64)[:, None, None]
        h = np.maximum(np.maximum(steps[None], 1.0), t_lo - t)
        return np.where(np.isfinite(h) & (t + h <= t_hi), h, float(self.horizon))

    # ------------------------------------------------------------------ arrays (the compiled engine)
    def array_graph(self, problem: Problem, *, direction: str = "forward"):
        """CSR over every valid state plus ``GOAL`` (the last node), rows in :meth:`successors` /
        :meth:`predecessors` order, built once per problem and direction (compiled where numba is
        installed, else with numpy: the same arrays)."""
        key = self.cache_key(f"highway.graph.{direction}")
        graph = problem.cache.get(key)
        if graph is not None:
            return graph
        from learnheur.search.compiled import ArrayGraph

        ids, coords, valid, target, cost, _ = self._edges(problem)
        n = len(coords) - 1
        goal = n
        T, G, L, V = ids.shape
        if _csr_numba is not None:
            per_action = np.ascontiguousarray(cost[0]) if n else np.zeros(valid.shape[1])
            indptr, indices, costs = _csr_numba(valid, target, per_action, goal, direction == "forward")
        elif direction == "forward":
            counts = np.concatenate([valid.sum(axis=1), [0]])
            indices, costs = target[valid], cost[valid]
        else:
            src = np.broadcast_to(np.arange(n)[:, None], valid.shape)[valid]  # forward edges, source-major
            dst, c = target[valid], cost[valid]
            act = np.broadcast_to(np.arange(len(self._actions))[None, :], valid.shape)[valid]
            # predecessors(x): for x != GOAL in action order (one source per action); for GOAL in
            # (t, s, lane, v, action) order, the forward edges' own (source-major) order
            sec = np.where(dst == goal, src * len(self._actions) + act, act)
            edges = np.lexsort((sec, dst))
            counts = np.bincount(dst, minlength=n + 1)
            indices, costs = src[edges], c[edges]
        if _csr_numba is None:
            indptr = np.zeros(n + 2, dtype=np.int64)
            np.cumsum(counts, out=indptr[1:])

        def node_of(state) -> int:
            if state == GOAL:
                return goal
            a, b, c, d = state
            if not (0 <= a < T and 0 <= b < G and 0 <= c < L and 0 <= d < V):
                return -1
            return int(ids[a, b, c, d])

        as_int = coords.astype(np.int64)  # one row per call: a list of every row cost 0.2 s a problem

        def state_of(i: int) -> State:
            return tuple(as_int[i].tolist())  # type: ignore[return-value]

        graph = ArrayGraph(
            indptr, indices.astype(np.int64), costs.astype(np.float64), coords, node_of, state_of
        )
        problem.cache[key] = graph
        return graph

    def _edges(self, problem: Problem):
        """Node ids over ``(t, s, lane, v)``, node coordinates (``GOAL`` last), every node's move per
        action: valid mask, target node and cost (``(n, actions)``), and each node's flat position in
        a ``(t, s, v)`` table; once per problem, for both directions."""
        made = problem.cache.get(self.cache_key("highway.edges"))
        if made is not None:
            return made
        T, G, L, V = self.horizon, self.goal_distance, self.lanes, self.max_speed + 1
        rules = self._move_rules(problem)
        pre, sub = rules[0], rules[1]
        R = self.road
        cells = problem.context["goal_cells"]
        t_lo, t_hi, v_lo, v_hi = (int(x) for x in problem.context["goal_window"])
        tt, ss, ll, vv = (
            x.ravel()
            for x in np.meshgrid(np.arange(T), np.arange(G), np.arange(L), np.arange(V), indexing="ij")
        )

        def free(t, lane, a, b):
            a, b = np.maximum(a, 0), np.minimum(b, R - 1)
            return pre[t, lane, b + 1] == pre[t, lane, a]

        if self.substeps is not None:

            def sub_free(t, j, lane, a, b):
                a, b = np.maximum(a, 0), np.minimum(b, R - 1)
                return sub[t, j, lane, b + 1] == sub[t, j, lane, a]

        ok = free(tt, ll, ss - self.ego_length + 1, ss)
        ids = np.full((T, G, L, V), -1, dtype=np.int64)
        n = int(ok.sum())
        ids[tt[ok], ss[ok], ll[ok], vv[ok]] = np.arange(n)
        t, s, lane, v = tt[ok], ss[ok], ll[ok], vv[ok]  # node i, lexicographic in (t, s, lane, v)
        goal = n
        costs = np.array(
            [1.0 + self.comfort * (abs(a) / self.max_accel + abs(dl)) for a, dl in self._actions]
        )
        coords = np.concatenate([np.stack([t, s, lane, v], axis=1), [list(GOAL)]]).astype(np.float64)
        tsv = (t * G + s) * V + v  # each node's flat position in a (t, s, v) table
        if _edges_numba is not None:  # compiled: about 40x faster on a 400-cell, 80-step road
            A = len(self._actions)
            valid, target = np.zeros((n, A), dtype=bool), np.empty((n, A), dtype=np.int64)
            _edges_numba(rules, ids, t, s, lane, v, self._action_array, goal, valid, target)
            made = (ids, coords, valid, target, np.broadcast_to(costs, (n, A)), tsv)
            problem.cache[self.cache_key("highway.edges")] = made
            return made
        fwd_valid, fwd_target = [], []
        for a, dl in self._actions:
            v2, l2, t2 = v + a, lane + dl, t + 1
            good = (v2 >= 0) & (v2 <= self.max_speed) & (l2 >= 0) & (l2 < L) & (t2 < T)
            if dl:
                good &= v2 >= self.min_lane_change_speed
            s2 = s + v2
            rear = s - self.ego_length + 1
            tc, l2c, s2c = np.minimum(t2, T - 1), np.clip(l2, 0, L - 1), np.clip(s2, 0, None)
            if self.substeps is None:  # the whole sweep at t and at t + 1
                good &= free(t, lane, rear, s2c) & free(tc, lane, rear, s2c)
                if dl:
                    good &= free(t, l2c, rear, s2c) & free(tc, l2c, rear, s2c)
            else:  # the footprint at each instant of the step
                k = self.substeps
                tm = np.minimum(t, T - 2)
                for j in range(k + 1):
                    lo, hi = _footprint(s, np.clip(v2, 0, None), j, k, self.ego_length)
                    good &= sub_free(tm, j, lane, lo, hi)
                    if dl:
                        good &= sub_free(tm, j, l2c, lo, hi)
            into_goal = (
                cells[l2c, np.minimum(s2c, R - 1)] & (t2 >= t_lo) & (t2 <= t_hi) & (v2 >= v_lo) & (v2 <= v_hi)
            )
            good &= into_goal | (s2 < G)  # past the lattice's last cell only into the region
            target = np.where(into_goal, goal, ids[tc, np.minimum(s2c, G - 1), l2c, np.clip(v2, 0, V - 1)])
            fwd_valid.append(good)
            fwd_target.append(np.where(good, target, -1))
        valid = np.stack(fwd_valid, axis=1)  # (n, actions)
        target = np.stack(fwd_target, axis=1)
        cost = np.broadcast_to(costs, (n, len(costs)))
        made = (ids, coords, valid, target, cost, tsv)
        problem.cache[self.cache_key("highway.edges")] = made
        return made

    def node_table(self, problem: Problem, table: np.ndarray, goal_value: float = 0.0) -> np.ndarray:
        """A ``(horizon, goal_distance, V)`` table read at every node of the problem's graph (``GOAL``,
        the last node, gets ``goal_value``): one ``take`` at positions made with the graph."""
        tsv = self._edges(problem)[5]
        out = np.empty(len(tsv) + 1)
        np.take(np.ascontiguousarray(table, dtype=np.float64).ravel(), tsv, out=out[:-1])
        out[-1] = goal_value
        return out

    def lower_bound_array(self, problem: Problem, target: State, *, direction: str = "forward"):
        """``lower_bound`` as a table over the graph's nodes (to ``GOAL`` forward, from the start backward)."""
        from learnheur.search.compiled import TABLE, ArrayHeuristic

        if target == GOAL:  # the same for every search of the problem: made once
            table = problem.cache.get(self.cache_key("highway.h_goal"))
            if table is None:
                table = problem.cache[self.cache_key("highway.h_goal")] = self.node_table(
                    problem, self._bound(problem)
                )
        else:  # backward: from the source (the start) to each node, the difference in time steps
            src = target
            t = self._edges(problem)[5] // (self.goal_distance * (self.max_speed + 1))
            table = np.append(
                np.maximum(0, t - src[0]).astype(np.float64), self.lower_bound(problem, src, GOAL)
            )
        return ArrayHeuristic(TABLE, table=table)

    # ------------------------------------------------------------------ map-shaped models
    def field_encoder_info(self) -> dict[str, Any]:
        """The space-time image a map-shaped model sees: rows are time steps, columns cells along the
        road (``(horizon, goal_distance)``), one value per (lane, speed) slot of each cell."""
        return {
            "name": FIELD_ENCODER_NAME,
            "version": FIELD_ENCODER_VERSION,
            "channels": [f"lane {i} taken" for i in range(self.lanes)]
            + [f"lane {i} in the goal region" for i in range(self.lanes)]
            + [
                f"steps left before the window closes / {FIELD_SCALE:g}",
                f"steps before the window opens / {FIELD_SCALE:g}",
                f"h_adm at rest / {FIELD_SCALE:g}",
            ],
            "values_per_cell": self.lanes * (self.max_speed + 1),
            "base": self.field_base,
            "lanes": self.lanes,
            "max_speed": self.max_speed,
            "max_accel": self.max_accel,
            "max_brake": self.max_brake,
            "ego_length": self.ego_length,
        }

    def encode_fields(self, context, goal) -> np.ndarray:
        """``(n, 2 lanes + 3, horizon, goal_distance)`` float32: per lane the traffic grid (the safety
        margin included) and the goal region's cells; the steps left before the arrival window
        closes and before it opens, and ``h_adm`` at rest, each / 32.

        The traffic is what ``h_adm`` cannot see: a convolution over (time, position) reads which
        gaps open and close ahead of the ego, in every lane at once."""
        return self._encode(context, self._bound_tables(context))

    def lower_bound_fields(self, context, goal) -> np.ndarray:
        """``h_adm`` (:meth:`bound_table`) for every (lane, speed) slot of every (time, position)
        cell: ``(n, lanes * (max_speed + 1), horizon, goal_distance)``."""
        return self._slots(self._bound_tables(context))

    def field_inputs(self, context, goal) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`encode_fields` and :meth:`base_fields` with each problem's ``h_adm`` table made once."""
        tables = self._bound_tables(context)
        base = self._slots(tables) if self.field_base == "h_adm" else self.base_fields(context, goal)
        return self._encode(context, tables), base

    def _bound_tables(self, context) -> list[np.ndarray]:
        """:meth:`bound_table` of each problem of a batched context, ``(horizon, goal_distance, V)``."""
        _, cells, window = self._context_arrays(context)
        return [self.bound_table(c, w) for c, w in zip(cells, window)]

    def _slots(self, tables: Sequence[np.ndarray]) -> np.ndarray:
        """Per-problem ``(t, s, v)`` tables as fields ``(n, lanes * V, horizon, goal_distance)``, the
        same for every lane."""
        n = len(tables)
        T, G, L, V = self.horizon, self.goal_distance, self.lanes, self.max_speed + 1
        out = np.empty((n, L, V, T, G), dtype=np.float32)
        for i, table in enumerate(tables):
            out[i] = table.transpose(2, 0, 1)[None]
        return out.reshape(n, L * V, T, G)

    def _encode(self, context, tables: Sequence[np.ndarray]) -> np.ndarray:
        occ, cells, window = self._context_arrays(context)
        n = len(occ)
        T, G, L = self.horizon, self.goal_distance, self.lanes
        t = np.arange(T, dtype=np.float32)
        x = np.empty((n, 2 * L + 3, T, G), dtype=np.float32)
        x[:, :L] = occ[:, :, :, :G].transpose(0, 2, 1, 3)
        x[:, L : 2 * L] = cells[:, None, :, :G].transpose(0, 2, 1, 3)
        for i in range(n):
            x[i, 2 * L] = (np.maximum(window[i, 1] - t, 0) / FIELD_SCALE)[:, None]
            x[i, 2 * L + 1] = (np.maximum(window[i, 0] - t, 0) / FIELD_SCALE)[:, None]
            x[i, 2 * L + 2] = tables[i][:, :, 0] / FIELD_SCALE
        return x

    def base_fields(self, context, goal) -> np.ndarray:
        """The bound the field's factor multiplies: ``h_adm`` or, with ``field_base="any-lane"``, the
        any-lane bound (at least ``h_adm``, never above the exact cost: its module proves it)."""
        if self.field_base == "h_adm":
            return self.lower_bound_fields(context, goal)
        from learnheur_driving.bounds import any_lane_table

        n = len(self._context_arrays(context)[0])
        rows = (Problem(GOAL, GOAL, {k: np.asarray(v)[i] for k, v in context.items()}) for i in range(n))
        return self._slots([any_lane_table(self, row) for row in rows])

    def _context_arrays(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The batched context (``n`` problems): traffic grids, goal cells and goal windows, checked."""
        occ = np.asarray(context["occupancy"])
        want = (self.horizon, self.lanes)
        if occ.ndim != 4 or occ.shape[1:3] != want or occ.shape[3] < self.goal_distance:
            raise ValueError(
                f"the traffic grids are {occ.shape}; this domain needs (n, {want[0]}, {want[1]}, "
                f">= {self.goal_distance})"
            )
        if "goal_cells" not in context or "goal_window" not in context:
            raise ValueError(
                "the context has no goal region (goal_cells, goal_window): data made before the region "
                "was part of a problem; generate it again"
            )
        return occ, np.asarray(context["goal_cells"]), np.asarray(context["goal_window"])

    def mirror_context(self, context) -> dict[str, np.ndarray]:
        """The problems with the lanes in reverse order (lane ``i`` becomes ``lanes - 1 - i``): the
        moves are symmetric (a change left mirrors a change right), so the cost-to-go of a state is
        that of its mirror image."""
        out = dict(context)
        out["occupancy"] = np.ascontiguousarray(np.asarray(context["occupancy"])[:, :, ::-1])
        out["goal_cells"] = np.ascontiguousarray(np.asarray(context["goal_cells"])[:, ::-1])
        if "substep_occupancy" in context:
            out["substep_occupancy"] = np.ascontiguousarray(
                np.asarray(context["substep_occupancy"])[:, :, :, ::-1]
            )
        return out

    def mirror_fields(self, images, kind: str):
        L, V = self.lanes, self.max_speed + 1
        if kind == "input":  # lane channels and goal-lane channels reversed, the planes kept
            perm = [*range(L - 1, -1, -1), *range(2 * L - 1, L - 1, -1), *range(2 * L, 2 * L + 3)]
        elif kind == "field":  # slot lane * V + v -> (L - 1 - lane) * V + v
            perm = [(L - 1 - lane) * V + v for lane in range(L) for v in range(V)]
        else:
            raise ValueError(f"kind must be 'input' or 'field', got {kind!r}")
        return images[:, perm]

    def field_index(self, states: np.ndarray):
        """Slot ``lane * (max_speed + 1) + v``, row ``t``, column ``s``; ``GOAL`` is outside the field
        (slot -1, cost-to-go 0)."""
        st = np.asarray(states)
        if _field_index_numba is not None and st.ndim == 2 and st.shape[1] == 4 and st.dtype.kind in "if":
            return _field_index_numba(np.ascontiguousarray(st), self.max_speed + 1)
        st = st.astype(np.int64).reshape(-1, 4)
        goal = st[:, 0] < 0
        slot = np.where(goal, -1, st[:, 2] * (self.max_speed + 1) + st[:, 3])
        return slot, np.where(goal, 0, st[:, 0]), np.where(goal, 0, st[:, 1])

    def field_positions(self, states: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
        """:meth:`Domain.field_positions` in one compiled pass over the states (a graph's 600,000
        nodes: 0.9-1.2 against 2.0-2.2 ms for the default through :meth:`field_index`)."""
        st = np.asarray(states)
        if _field_positions_numba is None or st.ndim != 2 or st.shape[1] != 4 or st.dtype.kind not in "if":
            return super().field_positions(states, shape)
        v, h, w = (int(x) for x in shape)
        return _field_positions_numba(np.ascontiguousarray(st), self.max_speed + 1, h, w, v * h * w)

    def states_to_array(self, states: Sequence[State]) -> np.ndarray:
        return np.asarray(states, dtype=np.int32).reshape(len(states), 4)

    def array_to_states(self, array: np.ndarray) -> list[State]:
        return [tuple(int(x) for x in row) for row in np.asarray(array).tolist()]  # type: ignore[misc]

"""``DoubleIntegrator-v0``: a point mass on an obstacle map with bounded speed and acceleration.

The dynamics are the discrete double integrator of the racetrack problems, on a lattice:

.. math::

    v_{k+1} = v_k + a_k, \\qquad p_{k+1} = p_k + v_{k+1}, \\qquad
    a_k \\in \\{-a_{max}, \\dots, a_{max}\\}^2, \\quad \\|v_{k+1}\\|_\\infty \\le v_{max}

A state is ``(row, col, v_row, v_col)`` (ints); one step lasts one time unit. A step is allowed only
if the whole swept segment from ``p_k`` to ``p_{k+1}`` stays in free cells: every cell whose closed
square the segment touches must be free, so a motion never cuts a blocked corner, even at speed.
An action that would exceed the speed limit is not available (it is never clipped), which keeps the
dynamics exactly invertible: the predecessors of ``(p, v)`` are ``(p - v, v - a)`` for every action
``a`` that leaves ``v - a`` within the speed limit, when the segment from ``p - v`` to ``p`` is free.
The dynamics are not reversible (``successors != predecessors``), and backward PHS uses the
predecessors.

Problems start at rest and end at rest: ``start = (r, c, 0, 0)``, ``goal = (r', c', 0, 0)``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from learnheur.domain import D4, Domain, DomainSpecs, Problem, Transition, d4_transform

__all__ = ["DoubleIntegrator", "min_time_table", "swept_offsets"]

State = tuple[int, int, int, int]
ENCODER_NAME = "map-position-goal-velocity"
ENCODER_VERSION = 1
FIELD_ENCODER_NAME = "di-obstacle-goal-hadm-d8"
FIELD_ENCODER_VERSION = 2
FIELD_SCALE = 32.0


def swept_offsets(dr: int, dc: int) -> tuple[tuple[int, int], ...]:
    """Cells (relative to the start cell) whose closed unit square the segment ``(0,0) -> (dr,dc)`` touches.

    Cell ``(i, j)`` is the square ``[i - 1/2, i + 1/2] x [j - 1/2, j + 1/2]``; the test is exact
    (rational arithmetic). Touching a corner counts, so a diagonal step needs both side cells free.

    >>> swept_offsets(0, 2)
    ((0, 0), (0, 1), (0, 2))
    >>> swept_offsets(1, 1)
    ((0, 0), (0, 1), (1, 0), (1, 1))
    """
    half = Fraction(1, 2)

    def interval(d: int, i: int) -> tuple[Fraction, Fraction] | None:
        if d == 0:
            return (Fraction(0), Fraction(1)) if abs(i) <= half else None
        a, b = (i - half) / d, (i + half) / d
        return (min(a, b), max(a, b))

    cells = []
    for i in range(min(0, dr), max(0, dr) + 1):
        for j in range(min(0, dc), max(0, dc) + 1):
            ri, cj = interval(dr, i), interval(dc, j)
            if ri is None or cj is None:
                continue
            lo, hi = max(ri[0], cj[0], Fraction(0)), min(ri[1], cj[1], Fraction(1))
            if lo <= hi:
                cells.append((i, j))
    return tuple(cells)


def min_time_table(max_speed: int, max_accel: int, reach: int) -> np.ndarray:
    """Exact minimum step counts of the 1-D double integrator on an obstacle-free line.

    ``T[v1, d, v0]`` (indices shifted by ``max_speed`` for velocities and by ``R`` for offsets, with
    ``R = reach + max_speed * (max_speed + 1)``) is the least number of steps that takes the 1-D state
    ``(offset d, velocity v0)`` to ``(0, v1)`` while ``|v| <= max_speed``, ``|a| <= max_accel`` and
    ``|offset| <= R``. Computed by breadth-first search backwards from each ``(0, v1)``; ``inf`` where
    no such motion exists.
    """
    nv = 2 * max_speed + 1
    big = reach + max_speed * (max_speed + 1)
    nd = 2 * big + 1
    table = np.full((nv, nd, nv), np.inf)
    accels = range(-max_accel, max_accel + 1)
    for v1 in range(-max_speed, max_speed + 1):
        t = table[v1 + max_speed]
        t[big, v1 + max_speed] = 0.0
        frontier = deque([(0, v1)])
        while frontier:
            d, v = frontier.popleft()
            # predecessors of (d, v): (d - v, v - a)
            pd = d - v
            if abs(pd) > big:
                continue
            step = t[d + big, v + max_speed] + 1.0
            for a in accels:
                pv = v - a
                if abs(pv) <= max_speed and t[pd + big, pv + max_speed] == np.inf:
                    t[pd + big, pv + max_speed] = step
                    frontier.append((pd, pv))
    return table


class DoubleIntegrator(Domain):
    """A point mass with bounded speed and acceleration on an occupancy grid (cost = time).

    Parameters
    ----------
    size
        ``n`` for an ``n x n`` map, or ``(height, width)``. 30 keeps the paper's CNN applicable.
    density
        Probability that a cell of a sampled map is blocked, in ``[0, 1)`` (for ``family="random"``;
        the other families read it as their clutter level, see :mod:`learnheur.mapgen`).
    family
        The procedural map family :meth:`sample_problem` draws from: ``"random"`` (uniform clutter,
        the default), or any other name of :data:`learnheur.mapgen.NAMES` (rooms, corridors, bug
        traps, caves, city blocks, open terrain, ``"mixed"``, ``"multiscale"``).
    max_speed
        Speed limit per axis (cells per step), ``>= 1``.
    max_accel
        Acceleration limit per axis (cells per step per step), ``>= 1``.
    effort_weight
        Cost of a step is ``1 + effort_weight * |a|^2`` (time plus control effort); 0 by default.
    max_resample
        Maps drawn before :meth:`sample_problem` gives up finding a connected start and goal.

    Heuristic
    ---------
    :meth:`lower_bound` is a *minimum-time* bound that knows the speed and acceleration limits:
    ``max(T_row, T_col)``, where ``T_axis`` is the exact least number of steps of the 1-D double
    integrator along that axis with no obstacles (:func:`min_time_table`). Any path of ``N`` steps
    projects onto each axis as a 1-D motion of ``N`` steps, so ``N >= max(T_row, T_col)``: the bound
    is **admissible**, and the time part of the cost already pays ``N``. Each ``T_axis`` is an exact
    distance of a relaxation that contains every real transition, so it satisfies the triangle
    inequality over single steps in both arguments, and so does the maximum: the bound is
    **consistent in both directions**. It is tighter than distance over top speed: it charges for
    accelerating from rest and braking to a stop.

    Examples
    --------
    >>> import numpy as np
    >>> from learnheur_kinodynamic import DoubleIntegrator
    >>> di = DoubleIntegrator(size=6, max_speed=2)
    >>> p = di.problem(np.zeros((6, 6), bool), (0, 0), (0, 5))
    >>> p.start, p.goal
    ((0, 0, 0, 0), (0, 5, 0, 0))
    >>> di.lower_bound(p, p.start, p.goal)  # velocities 1, 2, 1, 1, 0: five steps to stop 5 cells away
    5.0
    """

    # field_window: on 256x256 rooms and bug traps (validation problems) a pass over the start-goal
    # box grown by 32 cells expands as many states as the whole map's at 0.64x the time
    # (docs/studies/double-integrator.md)
    # field_symmetry: the dynamics, the swept-cell rule, the costs and h_adm are all unchanged by the
    # square's rotations and reflections when velocities turn with the map (turn_fields).
    # field_augment=False: the auto preset does not use it. Measured: augmentation with the 8-turn
    # mean helped the default U-Net fine-tuned at 64x64, but augmentation made the narrow 128x128
    # model worse on 256x256 validation (rooms 0.252 against 0.222, bug traps 0.350 against 0.242);
    # --augment / --symmetrize opt in (docs/studies/double-integrator.md)
    specs = DomainSpecs(
        reversible=False,
        consistent_lower_bound=True,
        map_shaped=True,
        state_dim=4,
        field_window=32,
        field_symmetry="d4",
        field_augment=False,
    )

    def __init__(
        self,
        size: int | Sequence[int] = 30,
        density: float = 0.2,
        max_speed: int = 2,
        max_accel: int = 1,
        effort_weight: float = 0.0,
        max_resample: int = 10_000,
        family: str = "random",
    ):
        from learnheur.mapgen import check_family

        self.size = _parse_size(size)
        self.family = check_family(family)
        if not (isinstance(density, (int, float)) and 0.0 <= density < 1.0):
            raise ValueError(f"density must be in [0, 1), got {density!r}")
        for name, v in (("max_speed", max_speed), ("max_accel", max_accel)):
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        if not (math.isfinite(effort_weight) and effort_weight >= 0):
            raise ValueError(f"effort_weight must be a finite number >= 0, got {effort_weight!r}")
        if int(max_resample) < 1:
            raise ValueError("max_resample must be >= 1")
        self.density = float(density)
        self.max_speed = int(max_speed)
        self.max_accel = int(max_accel)
        self.effort_weight = float(effort_weight)
        self.max_resample = int(max_resample)
        vm, am = self.max_speed, self.max_accel
        self._velocities = [(vr, vc) for vr in range(-vm, vm + 1) for vc in range(-vm, vm + 1)]
        self._accels = [(ar, ac) for ar in range(-am, am + 1) for ac in range(-am, am + 1)]
        self._action_cost = [1.0 + self.effort_weight * (ar * ar + ac * ac) for ar, ac in self._accels]
        self._offsets = {v: swept_offsets(*v) for v in self._velocities}
        self._nv = 2 * vm + 1
        # per element of D4, the source slot of each slot of a turned field: the slot indices laid out
        # by (v_row, v_col) as field_index numbers them, turned as an image (a velocity turns as a
        # pixel of an odd square image turns about its centre)
        grid = np.arange(self._nv * self._nv).reshape(self._nv, self._nv)
        self._turned_slots = [np.ascontiguousarray(d4_transform(grid, e)).ravel() for e in range(len(D4))]
        self._unturned_slots = [np.argsort(src) for src in self._turned_slots]  # the inverse permutations
        reach = max(self.size) - 1
        self._table = min_time_table(vm, am, reach)
        self._big = reach + vm * (vm + 1)
        if not np.all(np.isfinite(self._table[:, self._big - reach : self._big + reach + 1])):
            raise AssertionError(
                "internal: the 1-D minimum-time table has holes inside the map"
            )  # pragma: no cover
        self._tlist = self._table.tolist()  # nested lists: the fastest lookup pure Python has

    # ------------------------------------------------------------------ problems
    def params(self) -> dict[str, Any]:
        return {
            "size": list(self.size),
            "density": self.density,
            "max_speed": self.max_speed,
            "max_accel": self.max_accel,
            "effort_weight": self.effort_weight,
            # listed only when set, so datasets and checkpoints made before the option still match
            **({"family": self.family} if self.family != "random" else {}),
        }

    def problem(self, occupancy: Any, start: Sequence[int], goal: Sequence[int]) -> Problem:
        """A problem from user data: ``occupancy`` a 2-D bool array (``True`` = blocked).

        ``start`` and ``goal`` are ``(row, col)`` cells (at rest) or full ``(row, col, v_row, v_col)``
        states. Raises :class:`ValueError` naming the problem for a malformed map, a wrong map size, or
        a start or goal that is out of range, blocked or too fast.
        """
        occ = np.asarray(occupancy)
        if occ.ndim != 2 or occ.dtype != bool and not np.all((occ == 0) | (occ == 1)):
            raise ValueError(f"occupancy must be a 2-D bool array (True = blocked), got shape {occ.shape}")
        occ = occ.astype(bool)
        if occ.shape != self.size:
            raise ValueError(
                f"occupancy is {occ.shape[0]}x{occ.shape[1]} but this domain is {self.size[0]}x{self.size[1]}"
            )
        p = Problem(_as_state(start, "start"), _as_state(goal, "goal"), {"occupancy": occ})
        self.validate_state(p, p.start, role="start")
        self.validate_state(p, p.goal, role="goal")
        return p

    def sample_problem(self, rng: np.random.Generator) -> Problem:
        """A random map with free start and goal cells, both at rest, the goal reachable.

        The point mass can always creep cell to cell (speed 1, stopping in each cell), and no motion
        passes a blocked cell, so the goal is reachable exactly when it is 4-connected to the start.
        """
        from learnheur.mapgen import generate

        h, w = self.size
        for _ in range(self.max_resample):
            occ = generate(self.family, rng, self.size, self.density)
            free = np.flatnonzero(~occ.ravel())
            if len(free) < 2:
                continue
            i, j = rng.choice(len(free), size=2, replace=False)
            start = (int(free[i] // w), int(free[i] % w), 0, 0)
            goal = (int(free[j] // w), int(free[j] % w), 0, 0)
            if _connected4(occ, start[:2], goal[:2]):
                return Problem(start, goal, {"occupancy": occ})
        raise ValueError(
            f"could not sample a problem with a reachable goal in {self.max_resample} tries "
            f"(size {self.size}, density {self.density})"
        )

    def sample_state(self, problem: Problem, rng: np.random.Generator, *, role: str = "state") -> State | None:
        """A free cell at rest, uniformly: where :meth:`sample_problem` puts its start and goal
        (one draw of ``rng``, without listing the 1.35 million states of a 256x256 map)."""
        free = problem.cache.get("doubleintegrator.free")
        if free is None:
            free = problem.cache["doubleintegrator.free"] = np.flatnonzero(~problem.context["occupancy"].ravel())
        if not len(free):
            return None
        w = problem.context["occupancy"].shape[1]
        i = int(free[int(rng.integers(len(free)))])
        return (i // w, i % w, 0, 0)

    def connected(self, problem: Problem, a: State, b: State) -> bool:
        """Whether the cells of ``a`` and ``b`` are 4-connected on the map: exactly whether ``b`` is
        reachable from ``a`` when both are at rest (see :meth:`sample_problem`); for a state in
        motion, a necessary condition. Component labels are computed once per map."""
        labels = problem.cache.get("doubleintegrator.components")
        if labels is None:
            labels = problem.cache["doubleintegrator.components"] = _components4(problem.context["occupancy"])
        return bool(labels[a[0], a[1]] == labels[b[0], b[1]] >= 0)

    # ------------------------------------------------------------------ model
    def _motion_ok(self, problem: Problem) -> list:
        """``ok[r][c][k]``: the step with velocity ``velocities[k]`` from cell ``(r, c)`` stays free.

        Computed once per map with numpy (one shifted AND per swept cell) and cached on the problem.
        """
        ok = problem.cache.get(self.cache_key("double_integrator.ok"))
        if ok is None:
            ok = self._motion_ok_array(problem).tolist()
            problem.cache[self.cache_key("double_integrator.ok")] = ok
        return ok

    def _motion_ok_array(self, problem: Problem) -> np.ndarray:
        arr = problem.cache.get(self.cache_key("double_integrator.ok_array"))
        if arr is None:
            occ = problem.context["occupancy"]
            h, w = occ.shape
            pad = self.max_speed
            free = np.zeros((h + 2 * pad, w + 2 * pad), dtype=bool)
            free[pad:-pad, pad:-pad] = ~occ
            arr = np.ones((h, w, len(self._velocities)), dtype=bool)
            for k, v in enumerate(self._velocities):
                for dr, dc in self._offsets[v]:
                    arr[:, :, k] &= free[pad + dr : pad + dr + h, pad + dc : pad + dc + w]
            problem.cache[self.cache_key("double_integrator.ok_array")] = arr
        return arr

    def successors(self, problem: Problem, state: State) -> Iterable[Transition]:
        r, c, vr, vc = state
        ok = self._motion_ok(problem)[r][c]
        vm, nv = self.max_speed, self._nv
        out = []
        for (ar, ac), cost in zip(self._accels, self._action_cost):
            nvr, nvc = vr + ar, vc + ac
            if -vm <= nvr <= vm and -vm <= nvc <= vm and ok[(nvr + vm) * nv + nvc + vm]:
                out.append(((r + nvr, c + nvc, nvr, nvc), cost))
        return out

    def predecessors(self, problem: Problem, state: State) -> Iterable[Transition]:
        """Inverse dynamics: ``(p - v, v - a)`` for every admissible ``a``, if the segment is free."""
        r, c, vr, vc = state
        pr, pc = r - vr, c - vc
        h, w = self.size
        vm, nv = self.max_speed, self._nv
        if (
            not (0 <= pr < h and 0 <= pc < w)
            or not self._motion_ok(problem)[pr][pc][(vr + vm) * nv + vc + vm]
        ):
            return []
        out = []
        for (ar, ac), cost in zip(self._accels, self._action_cost):
            pvr, pvc = vr - ar, vc - ac
            if -vm <= pvr <= vm and -vm <= pvc <= vm:
                out.append(((pr, pc, pvr, pvc), cost))
        return out

    def _bound(self, s: State, t: State) -> float:
        tl, big, vm = self._tlist, self._big, self.max_speed
        tr_ = tl[t[2] + vm][s[0] - t[0] + big][s[2] + vm]
        tc_ = tl[t[3] + vm][s[1] - t[1] + big][s[3] + vm]
        return tr_ if tr_ > tc_ else tc_

    def lower_bound(self, problem: Problem, state: State, target: State) -> float:
        return self._bound(state, target)

    def lower_bound_to(self, problem: Problem, target: State):
        tl, big, vm = self._tlist, self._big, self.max_speed
        rows, cols = tl[target[2] + vm], tl[target[3] + vm]
        r0, c0 = big - target[0], big - target[1]

        def to_target(s: State) -> float:
            a = rows[s[0] + r0][s[2] + vm]
            b = cols[s[1] + c0][s[3] + vm]
            return a if a > b else b

        return to_target

    def lower_bound_from(self, problem: Problem, source: State):
        bound = self._bound
        return lambda s: bound(source, s)

    def validate_state(self, problem: Problem, state: Any, *, role: str = "state") -> None:
        if not (
            isinstance(state, tuple)
            and len(state) == 4
            and all(isinstance(v, (int, np.integer)) for v in state)
        ):
            raise ValueError(f"{role} must be a (row, col, v_row, v_col) tuple of ints, got {state!r}")
        occ = problem.context["occupancy"]
        r, c, vr, vc = state
        if not (0 <= r < occ.shape[0] and 0 <= c < occ.shape[1]):
            raise ValueError(f"{role} {state} is outside the {occ.shape[0]}x{occ.shape[1]} map")
        if occ[r, c]:
            raise ValueError(f"{role} {state} is on a blocked cell")
        if max(abs(vr), abs(vc)) > self.max_speed:
            raise ValueError(f"{role} {state} is faster than max_speed={self.max_speed}")

    # ------------------------------------------------------------------ compiled fast path
    def _node_ids(self, problem: Problem):
        """Node ``i * nv^2 + k`` is free cell ``i`` (row-major) with velocity ``velocities[k]``."""
        occ = problem.context["occupancy"]
        cells = np.argwhere(~occ)
        cell_id = np.full(occ.shape, -1, dtype=np.int64)
        cell_id[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
        return cells, cell_id

    def array_graph(self, problem: Problem, *, direction: str = "forward"):
        """CSR over every (free cell, velocity), rows in :meth:`successors` / :meth:`predecessors` order.

        Built with numpy once per map and direction and cached on the problem.
        """
        cache_key = self.cache_key(f"double_integrator.graph.{direction}")
        graph = problem.cache.get(cache_key)
        if graph is not None:
            return graph
        from learnheur.search.compiled import ArrayGraph, derived

        h, w = self.size
        vm, nv = self.max_speed, self._nv
        nvel = len(self._velocities)
        cells, cell_id = self._node_ids(problem)
        ok = self._motion_ok_array(problem)  # (h, w, nvel)
        n = len(cells) * nvel
        r = np.repeat(cells[:, 0], nvel)
        c = np.repeat(cells[:, 1], nvel)
        vel = np.asarray(self._velocities, dtype=np.int64)
        vr = np.tile(vel[:, 0], len(cells))
        vc = np.tile(vel[:, 1], len(cells))
        valid, target, cost = [], [], []
        if direction == "forward":
            for (ar, ac), cst in zip(self._accels, self._action_cost):
                nvr, nvc = vr + ar, vc + ac
                inside = (np.abs(nvr) <= vm) & (np.abs(nvc) <= vm)
                k = np.where(inside, (nvr + vm) * nv + nvc + vm, 0)
                good = inside & ok[r, c, k]
                tr_, tc_ = np.where(good, r + nvr, 0), np.where(good, c + nvc, 0)
                valid.append(good)
                target.append(np.where(good, cell_id[tr_, tc_] * nvel + k, -1))
                cost.append(np.full(n, cst))
        else:
            pr, pc = r - vr, c - vc
            inside_map = (pr >= 0) & (pr < h) & (pc >= 0) & (pc < w)
            kv = (vr + vm) * nv + vc + vm
            seg = inside_map & ok[np.clip(pr, 0, h - 1), np.clip(pc, 0, w - 1), kv]
            for (ar, ac), cst in zip(self._accels, self._action_cost):
                pvr, pvc = vr - ar, vc - ac
                good = seg & (np.abs(pvr) <= vm) & (np.abs(pvc) <= vm)
                k = np.where(good, (pvr + vm) * nv + pvc + vm, 0)
                src = cell_id[np.where(good, pr, 0), np.where(good, pc, 0)]
                valid.append(good)
                target.append(np.where(good, src * nvel + k, -1))
                cost.append(np.full(n, cst))
        valid_m = np.stack(valid, axis=1)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(valid_m.sum(axis=1), out=indptr[1:])
        indices = np.stack(target, axis=1)[valid_m].astype(np.int64)
        costs = np.stack(cost, axis=1)[valid_m].astype(np.float64)
        coords = np.stack([r, c, vr, vc], axis=1).astype(np.float64)
        vel_index = {v: i for i, v in enumerate(self._velocities)}

        def node_of(state) -> int:
            rr, cc, a, b = state
            if not (0 <= rr < h and 0 <= cc < w) or (a, b) not in vel_index:
                return -1
            i = cell_id[rr, cc]
            return -1 if i < 0 else int(i) * nvel + vel_index[(a, b)]

        def state_of(v: int) -> State:
            i, k = divmod(int(v), nvel)
            return (int(cells[i, 0]), int(cells[i, 1]), *self._velocities[k])

        graph = ArrayGraph(indptr, indices, costs, coords, node_of, state_of)
        # h_adm's per-axis positions, which every goal's h_adm table gathers from (and every
        # compiled search with h_adm needs), made with the graph like its arrays
        derived(graph, "_di_axis_positions", lambda: self._axis_positions(coords))
        problem.cache[cache_key] = graph
        return graph

    def lower_bound_array(self, problem: Problem, target: State, *, direction: str = "forward"):
        """:meth:`lower_bound` to ``target`` (forward) or from it (backward) for every node, as a table."""
        from learnheur.search.compiled import TABLE, ArrayHeuristic, derived, max_of_takes

        graph = self.array_graph(problem, direction=direction)
        # h_adm is max(T_row, T_col): per goal, two small tables over (cell row or column, speed),
        # gathered at each node's (row, v_row) and (col, v_col), positions made once per graph
        at_row, at_col = derived(graph, "_di_axis_positions", lambda: self._axis_positions(graph.coords))
        by_row, by_col = self._axis_tables(problem, target, direction)
        return ArrayHeuristic(TABLE, table=max_of_takes(by_row, at_row, by_col, at_col))

    def _axis_positions(self, coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(coords).astype(np.int32)  # positions stay far below 2**31
        nv, vm = self._nv, self.max_speed
        at_row = s[:, 0] * nv
        at_row += s[:, 2] + vm
        at_col = s[:, 1] * nv
        at_col += s[:, 3] + vm
        return at_row, at_col

    def _axis_tables(self, problem: Problem, other: State, direction: str) -> tuple[np.ndarray, np.ndarray]:
        """The 1-D minimum times of :meth:`bounds_array` per (row, v_row) and per (col, v_col):
        ``(H, nv)`` and ``(W, nv)``, indexed as :meth:`_axis_positions`."""
        h, w = np.asarray(problem.context["occupancy"]).shape
        big, vm, tab = self._big, self.max_speed, self._table
        o = [int(v) for v in other]
        if direction == "forward":  # tab[o_v + vm, x - o_x + big, v + vm] at x = 0..n-1, every v
            return tab[o[2] + vm, big - o[0] : big - o[0] + h], tab[o[3] + vm, big - o[1] : big - o[1] + w]
        # backward: tab[v + vm, o_x - x + big, o_v + vm]
        rows = tab[:, o[0] + big - np.arange(h), o[2] + vm].T
        cols = tab[:, o[1] + big - np.arange(w), o[3] + vm].T
        return np.ascontiguousarray(rows), np.ascontiguousarray(cols)

    def bounds_array(self, states: np.ndarray, other: State, *, direction: str = "forward") -> np.ndarray:
        """Vectorised :meth:`lower_bound`: from each row of ``states`` to ``other`` (``"forward"``) or
        from ``other`` to each row (``"backward"``)."""
        s = np.asarray(states, dtype=np.int64)
        big, vm, tab = self._big, self.max_speed, self._table
        o = np.asarray(other, dtype=np.int64)
        if direction == "forward":
            a = tab[o[2] + vm, s[:, 0] - o[0] + big, s[:, 2] + vm]
            b = tab[o[3] + vm, s[:, 1] - o[1] + big, s[:, 3] + vm]
        else:
            a = tab[s[:, 2] + vm, o[0] - s[:, 0] + big, o[2] + vm]
            b = tab[s[:, 3] + vm, o[1] - s[:, 1] + big, o[3] + vm]
        return np.maximum(a, b)

    # ------------------------------------------------------------------ obstacle-aware bound
    def stopping_table(self, reach: int, end_speed: int = 0) -> np.ndarray:
        """:func:`~learnheur_kinodynamic.bounds.stopping_time_table` for this domain's limits and a
        goal whose speed ``|v|_inf`` is ``end_speed`` (0: at rest), cached and grown on demand."""
        tables = self.__dict__.setdefault("_stop_tables", {})
        table = tables.get(end_speed)
        if table is None or len(table) <= reach:
            from learnheur_kinodynamic.bounds import stopping_time_table

            table = stopping_time_table(self.max_speed, self.max_accel, max(int(reach), 64), int(end_speed))
            tables[end_speed] = table
        return table

    def obstacle_bound_field(self, problem: Problem) -> np.ndarray:
        """``T(d8, |v|_inf)`` to ``problem.goal`` for every (velocity slot, cell), ``(V, H, W)``.

        The obstacle part of :class:`~learnheur_kinodynamic.bounds.ObstacleAwareBound` (admissible;
        the proof is in :mod:`learnheur_kinodynamic.bounds`), ``inf`` where the goal cannot be
        reached. One breadth-first search per goal, cached on the problem for the latest goals.
        """
        from learnheur._cache import per_goal

        slot = per_goal(problem.cache, self.cache_key("double_integrator.obstacle-bound"), self.key(problem.goal))
        field = slot.get("field")
        if field is None:
            ctx = {"occupancy": np.asarray(problem.context["occupancy"])[None]}
            field = self._obstacle_bound_images(ctx, self.states_to_array([problem.goal]))[0].astype(
                np.float64
            )
            slot["field"] = field
        return field

    def obstacle_bound_slots(self, problem: Problem) -> np.ndarray:
        """``max(h_adm, T(d8, |v|_inf))`` to ``problem.goal`` for every (velocity slot, cell), flat
        float64 in the ``(V, H, W)`` layout of :meth:`field_index`: the whole
        :class:`~learnheur_kinodynamic.bounds.ObstacleAwareBound`, ``inf`` where the goal cannot be
        reached. One breadth-first search and one compiled pass per goal (numpy without numba),
        cached on the problem for the latest goals."""
        from learnheur._cache import per_goal
        from learnheur_kinodynamic.bounds import _base_numba

        slot = per_goal(problem.cache, self.cache_key("double_integrator.obstacle-bound"), self.key(problem.goal))
        table = slot.get("slots")
        if table is None:
            ctx = {"occupancy": np.asarray(problem.context["occupancy"])[None]}
            goal = self.states_to_array([problem.goal])
            if _base_numba is not None:
                d8 = self._king_images(ctx, goal)
                base = self._base_images_compiled(ctx, goal, d8, np.inf)[0][0]
            else:
                base = np.maximum(self.lower_bound_fields(ctx, goal)[0], self.obstacle_bound_field(problem))
            table = slot["slots"] = base.astype(np.float64).ravel()
        return table

    def _king_images(self, context, goal) -> np.ndarray:
        """``d8`` from each row's goal cell, ``(n, H, W)`` int64, ``-1`` where unreachable."""
        from learnheur_kinodynamic.bounds import king_distance

        occ = np.asarray(context["occupancy"])
        gl = np.asarray(goal, dtype=np.int64).reshape(len(occ), 4)
        return np.stack([king_distance(occ[i], gl[i, :2]) for i in range(len(occ))])

    def _stopping_images(self, d8: np.ndarray, unreachable: float, goal) -> np.ndarray:
        """``T(d8, s)`` for each speed ``s = 0..max_speed``, ``(n, S, H, W)`` float32, ``unreachable``
        where ``d8 < 0``, the table of each row's goal speed ``|v|_inf``: the obstacle bound needs
        one image per speed, not one per velocity."""
        reach = int(d8.max(initial=0))
        ends = np.abs(np.asarray(goal, dtype=np.int64).reshape(len(d8), 4)[:, 2:]).max(axis=1).tolist()
        by_speed = {  # (S, reach + 1) per goal speed in the batch
            e: np.ascontiguousarray(self.stopping_table(reach, e).T.astype(np.float32)) for e in set(ends)
        }
        out = np.empty((len(d8), self.max_speed + 1) + d8.shape[1:], np.float32)
        for i in range(len(d8)):
            out[i] = by_speed[ends[i]][:, np.maximum(d8[i], 0)]
            out[i][:, d8[i] < 0] = unreachable
        return out

    def _slot_speeds(self) -> np.ndarray:
        """``|v|_inf`` of each velocity slot, ``(V,)``."""
        return np.abs(np.asarray(self._velocities, dtype=np.int64)).max(axis=1)

    def _obstacle_bound_images(self, context, goal, d8: np.ndarray | None = None) -> np.ndarray:
        """``T(d8, |v|_inf)`` per velocity slot, ``(n, V, H, W)`` float32, ``inf`` where unreachable."""
        d8 = self._king_images(context, goal) if d8 is None else d8
        return self._stopping_images(d8, np.inf, goal)[:, self._slot_speeds()]

    # ------------------------------------------------------------------ map-shaped models
    def field_encoder_info(self) -> dict[str, Any]:
        return {
            "name": FIELD_ENCODER_NAME,
            "version": FIELD_ENCODER_VERSION,
            "channels": [
                "obstacle",
                "goal",
                f"h_adm at rest / {FIELD_SCALE:g}",
                f"d8 / {FIELD_SCALE:g} (0 where unreachable)",
                "unreachable",
                f"obstacle-aware bound at rest / {FIELD_SCALE:g}",
            ],
            "values_per_cell": len(self._velocities),
            "base": "obstacle-aware",
            "max_speed": self.max_speed,
            "max_accel": self.max_accel,
        }

    def turn_fields(self, images, element: int, kind: str, *, inverse: bool = False):
        """The images of the map turned by ``D4[element]``: a turn moves a velocity as it moves a
        displacement, so a field's velocity slots (``kind="field"``) are permuted with its cells. The
        input channels are per-cell scalars (distances, masks) and turn as images.

        The claim behind ``field_symmetry="d4"``: the accelerations (the square ``|a|_inf <= a_max``),
        the speed limit (``|v|_inf``), the swept cells of a step, its cost and ``h_adm`` (one 1-D table
        for both axes) are all unchanged by the square's symmetries, and problems start and end at
        rest, so the least time from a turned state on the turned map is the least time from the state
        (tested against exhaustive backward search)."""
        if kind == "input":
            return d4_transform(images, element, inverse=inverse)
        if inverse:
            return d4_transform(_take_slots(images, self._unturned_slots[element]), element, inverse=True)
        # for each slot of the turned field, the slot it comes from
        return _take_slots(d4_transform(images, element), self._turned_slots[element])

    def lower_bound_fields(self, context, goal) -> np.ndarray:
        """``h_adm`` to each row's goal from every (cell, velocity), ``(n, V, H, W)``, V = velocities."""
        return self._bound_images(context, goal, np.asarray(self._velocities, dtype=np.int64))

    def base_fields(self, context, goal) -> np.ndarray:
        """The obstacle-aware bound ``max(h_adm, T(d8, |v|_inf))`` per slot, ``(n, V, H, W)``: the
        admissible bound map-shaped models build on (finite: ``h_adm`` where unreachable)."""
        return self.field_inputs(context, goal)[1]

    def field_inputs(self, context, goal) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`encode_fields` and :meth:`base_fields` from one king-move search per map."""
        from learnheur_kinodynamic.bounds import _base_numba

        d8 = self._king_images(context, goal)
        rest = self._nv * self.max_speed + self.max_speed  # the slot of velocity (0, 0)
        if _base_numba is not None:
            base, lower_rest = self._base_images_compiled(context, goal, d8)
            return self._encode(context, goal, d8, lower_rest, base[:, rest]), base
        base = self.lower_bound_fields(context, goal)
        lower_rest = base[:, rest].copy()
        # where the goal is unreachable the bound is h_adm alone: T counts as 0 there (h_adm >= 0)
        stopping = self._stopping_images(d8, 0.0, goal)
        speeds = self._slot_speeds()
        for i in range(len(base)):  # in place, map by map: no second (V, H, W) array per map
            np.maximum(base[i], stopping[i][speeds], out=base[i])
        return self._encode(context, goal, d8, lower_rest, base[:, rest]), base

    def _base_images_compiled(
        self, context, goal, d8: np.ndarray, unreachable: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """The base fields ``(n, V, H, W)`` and ``h_adm`` at rest ``(n, H, W)`` in one compiled pass
        per map: the same float32 values as the numpy path of :meth:`field_inputs` (tested), 1.4
        against 6.7 ms on 256x256, without its ``(V, H, W)`` intermediates. ``T`` is ``unreachable``
        on the cells the goal cannot be reached from (0: the base is ``h_adm`` there; ``inf``: the
        obstacle-aware bound of :meth:`obstacle_bound_slots`)."""
        from learnheur_kinodynamic.bounds import _base_numba

        n, h, w = d8.shape
        gl = np.asarray(goal, dtype=np.int64).reshape(n, 4)
        big, vm, tab = self._big, self.max_speed, self._table
        vel = np.asarray(self._velocities, dtype=np.int64)
        speeds = self._slot_speeds()
        reach = int(d8.max(initial=0))
        rest = self._nv * vm + vm
        base = np.empty((n, len(vel), h, w), np.float32)
        lower_rest = np.empty((n, h, w), np.float32)
        for i in range(n):
            # h_adm = max(T_row, T_col): per slot, one small table over the rows and one over the columns
            by_row = np.ascontiguousarray(tab[gl[i, 2] + vm, np.arange(h)[None, :] - gl[i, 0] + big, vel[:, :1] + vm])
            by_col = np.ascontiguousarray(tab[gl[i, 3] + vm, np.arange(w)[None, :] - gl[i, 1] + big, vel[:, 1:] + vm])
            end = int(np.abs(gl[i, 2:]).max())
            stop = np.ascontiguousarray(self.stopping_table(reach, end).T.astype(np.float32))
            _base_numba(by_row, by_col, np.ascontiguousarray(d8[i]), stop, speeds, np.float32(unreachable), base[i])
            lower_rest[i] = np.maximum(by_row[rest][:, None], by_col[rest][None, :])
        return base, lower_rest

    def _bound_images(self, context, goal, vel: np.ndarray) -> np.ndarray:
        """``h_adm`` to each row's goal from every cell at each velocity of ``vel`` ``(V, 2)``: ``(n, V, H, W)``."""
        occ = np.asarray(context["occupancy"])
        n, h, w = occ.shape
        gl = np.asarray(goal, dtype=np.int64).reshape(n, 4)
        big, vm, tab = self._big, self.max_speed, self._table
        rows = np.arange(h)[None, :, None]
        cols = np.arange(w)[None, None, :]
        vr, vc = vel[:, 0, None, None] + vm, vel[:, 1, None, None] + vm  # (V, 1, 1)
        out = np.empty((n, len(vel), h, w), dtype=np.float32)
        for i in range(n):
            a = tab[gl[i, 2] + vm, rows - gl[i, 0] + big, vr]  # (V, H, 1)
            b = tab[gl[i, 3] + vm, cols - gl[i, 1] + big, vc]  # (V, 1, W)
            out[i] = np.maximum(a, b)
        return out

    def encode_fields(self, context, goal) -> np.ndarray:
        """``(n, 6, H, W)``: obstacles, a one-hot of the goal cell, ``h_adm`` at rest / 32, the
        king-move distance ``d8`` / 32, a mask of the free cells the goal cannot be reached from, and
        the obstacle-aware bound at rest / 32 (see :mod:`learnheur_kinodynamic.bounds`).

        Measured (docs/studies/double-integrator.md): adding, per velocity, whether a step at that
        velocity from the cell is free (25 more channels), together with ``see_base``, did not lower
        the held-out loss (5.70 against 5.07), so the encoder stays at these six."""
        d8 = self._king_images(context, goal)
        rest = self._bound_images(context, goal, np.zeros((1, 2), np.int64))[:, 0]
        at_rest = self._stopping_images(d8, np.inf, goal)[:, 0]  # speed 0
        return self._encode(
            context, goal, d8, rest, np.where(np.isfinite(at_rest), np.maximum(at_rest, rest), rest)
        )

    def _encode(self, context, goal, d8, rest, bound_rest) -> np.ndarray:
        """The six channels from the king-move distance and the two bounds at rest (``(n, H, W)``)."""
        occ = np.asarray(context["occupancy"])
        n = occ.shape[0]
        gl = np.asarray(goal, dtype=np.int64).reshape(n, 4)
        x = np.zeros((n, 6) + occ.shape[1:], dtype=np.float32)
        x[:, 0] = occ
        x[np.arange(n), 1, gl[:, 0], gl[:, 1]] = 1.0
        x[:, 2] = rest / FIELD_SCALE
        x[:, 3] = np.maximum(d8, 0) / FIELD_SCALE
        x[:, 4] = (d8 < 0) & ~occ.astype(bool)
        x[:, 5] = bound_rest / FIELD_SCALE
        return x

    def field_index(self, states: np.ndarray):
        st = np.asarray(states, dtype=np.int64).reshape(-1, 4)
        vm, nv = self.max_speed, self._nv
        return (st[:, 2] + vm) * nv + st[:, 3] + vm, st[:, 0], st[:, 1]

    # ------------------------------------------------------------------ arrays and encoding
    def states_to_array(self, states: Sequence[State]) -> np.ndarray:
        return np.asarray(states, dtype=np.int32).reshape(len(states), 4)

    def array_to_states(self, array: np.ndarray) -> list[State]:
        return [tuple(int(v) for v in row) for row in np.asarray(array).tolist()]

    def enumerate_states(self, problem: Problem) -> list[State]:
        """Every free cell with every velocity (the node set of :meth:`array_graph`)."""
        cells = np.argwhere(~problem.context["occupancy"])
        return [(int(r), int(c), vr, vc) for r, c in cells for vr, vc in self._velocities]

    def encoder_info(self) -> dict[str, Any]:
        return {
            "name": ENCODER_NAME,
            "version": ENCODER_VERSION,
            "channels": ["obstacle", "current", "goal", "v_row / max_speed", "v_col / max_speed"],
            "shape": [5, *self.size],
        }

    def encode_arrays(
        self, context: Mapping[str, np.ndarray], goal: np.ndarray, state: np.ndarray
    ) -> np.ndarray:
        """``(n, 5, H, W)`` float32: obstacles, one-hot position, one-hot goal, and the velocity as two
        constant planes scaled to ``[-1, 1]`` (a convolution sees them wherever it looks)."""
        occ = np.asarray(context["occupancy"])
        n = len(state)
        x = np.zeros((n, 5) + occ.shape[1:], dtype=np.float32)
        x[:, 0] = occ
        rows = np.arange(n)
        st = np.asarray(state, dtype=np.int64).reshape(n, 4)
        gl = np.asarray(goal, dtype=np.int64).reshape(n, 4)
        x[rows, 1, st[:, 0], st[:, 1]] = 1.0
        x[rows, 2, gl[:, 0], gl[:, 1]] = 1.0
        x[:, 3] = (st[:, 2] / self.max_speed).astype(np.float32)[:, None, None]
        x[:, 4] = (st[:, 3] / self.max_speed).astype(np.float32)[:, None, None]
        return x

    def encode(self, problem: Problem, states: Sequence[State]) -> np.ndarray:
        n = len(states)
        occ = problem.context["occupancy"]
        return self.encode_arrays(
            {"occupancy": np.broadcast_to(occ, (n, *occ.shape))},
            np.broadcast_to(np.asarray(problem.goal), (n, 4)),
            self.states_to_array(states) if n else np.zeros((0, 4), np.int32),
        )


def _take_slots(images, order: np.ndarray):
    """``images[..., order, :, :]`` for a numpy array or a torch tensor (kept on its device)."""
    if isinstance(images, np.ndarray):
        return images[..., order, :, :]
    import torch

    return images.index_select(images.dim() - 3, torch.as_tensor(order, device=images.device))


def _flood4(blocked: list, lab: list, start: tuple[int, int], n: int, target=None) -> bool:
    """Label ``n`` every free cell 4-connected to ``start`` that has no label yet (``blocked`` and
    ``lab`` are row lists; -1: none). Stops as soon as ``target`` is labelled: returns whether it was."""
    h, w = len(blocked), len(blocked[0])
    lab[start[0]][start[1]] = n
    if start == target:
        return True
    frontier = deque([start])
    while frontier:
        r, c = frontier.popleft()
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < h and 0 <= nc < w and not blocked[nr][nc] and lab[nr][nc] < 0:
                lab[nr][nc] = n
                if (nr, nc) == target:
                    return True
                frontier.append((nr, nc))
    return False


def _components4(occ: np.ndarray) -> np.ndarray:
    """4-connected component label of every free cell (``-1`` for a blocked one)."""
    blocked = occ.tolist()  # Python lists: a breadth-first search reads them faster than an array
    lab = np.full(occ.shape, -1, dtype=np.int64).tolist()
    n = 0
    for r0, row in enumerate(blocked):
        for c0, b in enumerate(row):
            if not b and lab[r0][c0] < 0:
                _flood4(blocked, lab, (r0, c0), n)
                n += 1
    return np.array(lab, dtype=np.int64)


def _connected4(occ: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether free cells ``a`` and ``b`` are 4-connected (a search from ``a`` that stops at ``b``)."""
    return _flood4(occ.tolist(), np.full(occ.shape, -1, dtype=np.int64).tolist(), tuple(a), 0, tuple(b))


def _parse_size(size: int | Sequence[int]) -> tuple[int, int]:
    if isinstance(size, (int, np.integer)):
        size = (int(size), int(size))
    try:
        h, w = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be an int or a (height, width) pair, got {size!r}") from None
    if h < 1 or w < 1 or h * w < 2:
        raise ValueError(f"size must leave room for a start and a goal, got {h}x{w}")
    return (h, w)


def _as_state(state: Any, role: str) -> State:
    try:
        vals = [int(v) for v in state]
        if any(int(v) != v for v in state) or len(vals) not in (2, 4):
            raise ValueError
    except (TypeError, ValueError):
        raise ValueError(
            f"{role} must be (row, col) or (row, col, v_row, v_col) ints, got {state!r}"
        ) from None
    return tuple(vals + [0, 0]) if len(vals) == 2 else tuple(vals)  # type: ignore[return-value]

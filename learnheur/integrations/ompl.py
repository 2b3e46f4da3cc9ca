"""A learned cost-to-go inside OMPL's planners, with the same discipline about bounds as the native A*.

Needs ``pip install "learnheur[ompl]"`` (the official ``ompl`` wheel, nanobind bindings).

What goes where
---------------
OMPL reads a cost-to-go only through the objective's virtual methods (``costToGo`` is not virtual and
``setCostToGoHeuristic`` takes no Python callable in the wheel). :class:`CostToGoObjective` overrides

* ``motionCostHeuristic(x, goal)``: BIT*'s cost-to-go, also read by FMT*/BFMT with heuristics on.
  OMPL requires it to be **admissible**, and not only for optimality: an over-estimate of a few
  percent can crash or hang BIT* with pruning on. It gets ``max(euclid, lower(x))`` where ``lower`` is
  a field that stays below the true cost: the learned value deflated by a margin calibrated on
  held-out problems (:meth:`GridCostToGo.calibrate`), or the reference field (the oracle);
* ``motionCostBestEstimate(x, goal)``: may over-estimate. It gets the eps-bounded value
  ``clip(h, euclid, eps * euclid)``.

With ``inadmissible=True`` the eps-bounded value goes to ``motionCostHeuristic`` as well and BIT*
pruning is switched off; the first solution is then no longer guaranteed to be near-optimal, and BIT*
may stop refining early: it skips edges whose inflated estimate says they cannot improve the path.
With ``inadmissible="until-solution"`` it does so only until the planner holds its first exact
solution, then every value is admissible again: the first solution comes as early as with the
inflated value (and, like it, is guaranteed only to be a solution: BIT* ordered its search by an
over-estimate), and the refinement after it is BIT*'s own, asymptotically optimal again (pruning
stays off: it was decided before the solve). In both modes the value at the *start state* stays
admissible: BIT* computes its termination bound ``minCost = h(start)`` once, when the start enters the
graph, and stops as soon as a path is no costlier than it (an inflated ``h(start)`` made it declare a
path converged up to eps times worse than the best).

All values come from fields computed once per goal (one batched evaluation of the model over the
map's free cells) and read with an O(1) lookup; no network runs inside an OMPL callback.

Safety
------
* A Python exception (or Ctrl-C) inside a callback never reaches C++: the callback returns a safe
  value (the Euclidean distance, a valid state answer of ``False``), the planner is asked to stop, and
  :func:`plan_with_ompl` re-raises the exception after ``solve`` returns.
* PRM, PRM* and LazyPRM* deadlock with a Python objective (their solve never releases the interpreter
  lock while a worker thread calls the objective): :func:`make_planner` refuses them.
* Every OMPL object is kept referenced by the :class:`OMPLWorld` that created it (dropping one can free
  C++ memory still in use).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

try:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou
except ImportError as exc:  # pragma: no cover - exercised in a subprocess test
    raise ImportError(
        'learnheur.integrations.ompl needs the ompl package: pip install "learnheur[ompl]"'
    ) from exc

from learnheur.domain import Domain, Problem
from learnheur.heuristics.base import Heuristic

__all__ = [
    "OCTILE_OVER_EUCLID",
    "seed",
    "CostToGoObjective",
    "Field",
    "GridCostToGo",
    "OMPLResult",
    "OMPLWorld",
    "PLANNERS",
    "make_planner",
    "plan_with_ompl",
    "reference_field",
]

#: The largest ratio of the octile to the Euclidean length of one straight move (at 22.5 degrees).
OCTILE_OVER_EUCLID = math.sqrt(4.0 - 2.0 * math.sqrt(2.0))

#: Planners the wheel binds that work with a Python objective, by name.
PLANNERS: dict[str, Callable[[Any], Any]] = {
    "BITstar": og.BITstar,
    "FMT": og.FMT,
    "BFMT": og.BFMT,
    "RRTstar": og.RRTstar,
    "InformedRRTstar": og.InformedRRTstar,
    "SORRTstar": og.SORRTstar,
    "RRTConnect": og.RRTConnect,
    "RRT": og.RRT,
}
_DEADLOCK = {"PRM", "PRMstar", "LazyPRMstar", "LazyPRM"}

ou.setLogLevel(ou.LOG_WARN)


def seed(value: int) -> None:
    """Seed OMPL's random numbers. OMPL accepts this once per process, before any planner has
    sampled; later calls are ignored by OMPL (with an error message), so call it first."""
    ou.RNG.setSeed(int(value))


# --------------------------------------------------------------------------------------- fields
@dataclasses.dataclass(frozen=True)
class Field:
    """Values on a regular grid over the map: ``values[int(x / cell), int(y / cell)]``.

    ``x`` is the row coordinate and ``y`` the column coordinate, in map cells (cell ``(r, c)`` of the
    occupancy grid is the square ``[r, r + 1) x [c, c + 1)``).
    """

    values: np.ndarray
    cell: float

    def lookup(self) -> Callable[[float, float], float]:
        """A fast ``(x, y) -> value`` closure (nested lists: the fastest lookup pure Python has)."""
        rows = self.values.tolist()
        inv = 1.0 / self.cell
        hi_r, hi_c = len(rows) - 1, len(rows[0]) - 1

        def at(x: float, y: float) -> float:
            i, j = int(x * inv), int(y * inv)
            return rows[i if i < hi_r else hi_r][j if j < hi_c else hi_c]

        return at

    def at_cells(self, k: int) -> np.ndarray:
        """The field's minimum over each block of ``k x k`` values (one block per map cell)."""
        h, w = self.values.shape
        return self.values.reshape(h // k, k, w // k, k).min(axis=(1, 3))


def reference_field(occupancy: np.ndarray, goal: Sequence[float], *, resolution: int = 4) -> Field:
    """A lower estimate of the continuous shortest-path length to ``goal``, on a ``1/resolution`` grid.

    Computed by an exhaustive Dijkstra on the 8-connected grid at
    ``resolution`` sub-cells per map cell, no corner cutting: ``D``. An 8-connected path is at most
    ``OCTILE_OVER_EUCLID`` (8.2 %) longer than the straight segment it follows, so the value used is
    ``D / OCTILE_OVER_EUCLID - sqrt(2) / resolution`` (the last term covers the offset of a point
    inside its sub-cell), never below the straight-line distance to the goal. It is an *estimate*:
    a geodesic that hugs obstacle corners can need a longer lattice path, which only makes the value
    smaller. Free sub-cells that cannot reach the goal hold ``inf``.
    """
    occ = np.asarray(occupancy, dtype=bool)
    k = int(resolution)
    fine = np.kron(occ, np.ones((k, k), dtype=bool))
    gx, gy = float(goal[0]), float(goal[1])
    cell = (min(int(gx * k), fine.shape[0] - 1), min(int(gy * k), fine.shape[1] - 1))
    if fine[cell]:
        raise ValueError(f"goal {tuple(goal)} lies in a blocked cell")
    d = _dijkstra8(fine, cell) / k
    centres_r = (np.arange(fine.shape[0]) + 0.5) / k
    centres_c = (np.arange(fine.shape[1]) + 0.5) / k
    euclid = np.hypot(centres_r[:, None] - gx, centres_c[None, :] - gy) - math.sqrt(2) / (2 * k)
    lower = np.maximum(d / OCTILE_OVER_EUCLID - math.sqrt(2) / k, np.maximum(euclid, 0.0))
    lower[fine] = np.inf
    return Field(lower, 1.0 / k)


def _dijkstra8(blocked: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """Exact 8-connected distances (octile moves, no corner cutting) from ``source`` to every cell."""
    import heapq

    h, w = blocked.shape
    free = np.zeros((h + 2, w + 2), dtype=bool)
    free[1:-1, 1:-1] = ~blocked
    fl = free.ravel().tolist()
    stride = w + 2
    dist = [math.inf] * len(fl)
    s = (source[0] + 1) * stride + source[1] + 1
    dist[s] = 0.0
    r2 = math.sqrt(2.0)
    straight = (-stride, stride, -1, 1)
    diagonal = (
        (-stride - 1, -stride, -1),
        (-stride + 1, -stride, 1),
        (stride - 1, stride, -1),
        (stride + 1, stride, 1),
    )
    heap = [(0.0, s)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        du, u = pop(heap)
        if du > dist[u]:
            continue
        for dv in straight:
            v = u + dv
            if fl[v] and du + 1.0 < dist[v]:
                dist[v] = du + 1.0
                push(heap, (du + 1.0, v))
        for dv, a, b in diagonal:
            v = u + dv
            if fl[v] and fl[u + a] and fl[u + b] and du + r2 < dist[v]:
                dist[v] = du + r2
                push(heap, (du + r2, v))
    return np.asarray(dist).reshape(h + 2, w + 2)[1:-1, 1:-1]


@dataclasses.dataclass
class GridCostToGo:
    """A heuristic of a 2-D grid domain turned into OMPL cost-to-go fields, with a calibrated margin.

    The heuristic (a :class:`~learnheur.heuristics.learned.LearnedHeuristic`, say) is evaluated once
    per goal on every free cell of the map, in one batch. Its values ``h`` are in the grid domain's
    units (moves). The *lower* field given to ``motionCostHeuristic`` is ``scale * h - offset``
    (the learned value deflated by a margin), raised to the Euclidean distance by the objective; the
    *estimate* for ``motionCostBestEstimate`` is ``estimate_scale * h``, clipped to
    ``[euclid, eps * euclid]``.

    Use :meth:`calibrate` to choose them on held-out problems against :func:`reference_field`.

    ``domain``: the grid domain the heuristic is evaluated in, when it is not the one planned in: a
    model trained on the 8-connected octile grid (``GridWorld-v0`` with ``connectivity=8``) serves a
    4-connected world's problems this way. Its cost-to-go is closer to the continuous one (an octile
    path is at most 8.2 % longer than the straight line, a 4-connected one up to 41 %), so the margin
    the calibration must take off is smaller.
    """

    heuristic: Heuristic
    scale: float
    offset: float = 0.0
    estimate_scale: float | None = None
    eps: float = 2.0
    calibration: dict | None = None
    domain: Domain | None = None

    @property
    def name(self) -> str:
        return getattr(self.heuristic, "name", type(self.heuristic).__name__)

    def cell_values(self, domain: Domain, problem: Problem) -> np.ndarray:
        """The heuristic on every free cell of ``problem`` (``inf`` on blocked cells), one batch."""
        occ = problem.context["occupancy"]
        if self.domain is not None:
            # The same map in the heuristic's domain, made once per (shared) problem cache; each query
            # derives its endpoints from it, so a field model's forward pass is cached per goal there
            # (the heuristic keeps its latest goals) and shared by every start.
            key = ("learnheur.ompl.map_in", id(self.domain))
            base = problem.cache.get(key)
            if base is None:
                base = problem.cache[key] = self.domain.problem(occ, problem.start, problem.goal)
            domain, problem = self.domain, base.with_endpoints(problem.start, problem.goal)
        cells = [(int(r), int(c)) for r, c in np.argwhere(~occ)]
        values = np.full(occ.shape, np.inf)
        if cells:
            fn = self.heuristic.bind(domain, problem)
            vals = np.asarray(fn(cells), dtype=np.float64)
            values[tuple(np.asarray(cells).T)] = vals
        return values

    def fields(self, domain: Domain, problem: Problem) -> tuple[Field, Field]:
        """``(lower, estimate)`` fields for ``problem``'s goal, on map cells."""
        raw = self.cell_values(domain, problem)
        est = self.estimate_scale if self.estimate_scale is not None else self.scale
        return Field(self.scale * raw - self.offset, 1.0), Field(est * raw, 1.0)

    @classmethod
    def calibrate(
        cls,
        domain: Domain,
        heuristic: Heuristic,
        problems: Sequence[Problem],
        *,
        quantile: float = 0.05,
        min_distance: float = 3.0,
        resolution: int = 4,
        eps: float = 2.0,
        heuristic_domain: Domain | None = None,
    ) -> GridCostToGo:
        """Choose the margin so that ``scale * h - offset`` stays below the reference on ``problems``.

        ``scale`` is the ``quantile`` of ``reference / h`` over the free cells at least
        ``min_distance`` from their goal; ``offset`` is then the smallest margin for which no cell of
        any calibration problem is over-estimated. ``estimate_scale`` is the median ratio.
        ``problems`` must be held out from training and from the problems you then plan on; the
        over-estimation rate on *those* is what :func:`plan_with_ompl` with ``record=True`` measures.
        ``heuristic_domain``: see the class's ``domain``.

        What the margin promises: the offset is the worst residual of ``n`` calibration cells, so a
        fresh cell drawn like them exceeds it with probability at most ``1 / (n + 1)``; it is a
        measured rate, not a guarantee for every cell. More calibration problems lower that rate and
        raise the margin (for a learned 4-connected field the residuals are heavy-tailed: 200
        problems, 109,001 cells, set the offset to 13.8 where 20 problems, 11,205 cells, gave 3.6;
        on the README's OMPL benchmark the first left 0 of 5,409 checked cells over the reference,
        the second 2 of 10,485, and the deflated field added nothing over Euclid either way).
        """
        pairs = []
        for p in problems:
            ref = reference_field(p.context["occupancy"], _centre(p.goal), resolution=resolution)
            lower = ref.at_cells(resolution)
            raw = cls(heuristic, 1.0, domain=heuristic_domain).cell_values(domain, p)
            ok = np.isfinite(lower) & np.isfinite(raw)
            pairs.append((lower[ok], raw[ok]))
        if not pairs or sum(len(lo) for lo, _ in pairs) == 0:
            raise ValueError("calibration needs problems with free cells that reach their goal")
        lower = np.concatenate([lo for lo, _ in pairs])
        raw = np.concatenate([r for _, r in pairs])
        far = (lower >= min_distance) & (raw > 1e-9)
        if not far.any():
            raise ValueError(f"no calibration cell is {min_distance} or more from its goal")
        ratio = lower[far] / raw[far]
        scale = max(0.0, float(np.quantile(ratio, quantile)))
        offset = max(0.0, float(np.max(scale * raw - lower)))
        info = {
            "problems": len(problems),
            "cells": int(lower.size),
            "quantile": quantile,
            "scale": scale,
            "offset": offset,
            "median_ratio": float(np.median(ratio)),
            "overestimated_fraction": float(np.mean(scale * raw - offset > lower + 1e-9)),
            "mean_fraction_of_reference": float(
                np.mean(np.maximum(scale * raw - offset, 0.0) / np.maximum(lower, 1e-9))
            ),
        }
        return cls(heuristic, scale, offset, float(np.median(ratio)), eps, info, heuristic_domain)


#: Relative amount the Euclidean bound is lowered by, far above any rounding difference (1e-16).
_BELOW = 1.0 - 1e-12


def _below_distance(a, b) -> float:
    """The Euclidean distance of ``a`` and ``b``, never above OMPL's own ``distance(a, b)``.

    A heuristic one rounding step above the C++ distance is an over-estimate to BIT*: with pruning on
    it removes vertices of the current best path and BIT* segfaults (``math.hypot`` differs from the C++
    ``sqrt(dx*dx + dy*dy)`` in the last bit often enough to crash one seeded solve in about a hundred).
    Lowering the value by one part in 10^12 keeps it strictly below in every case.
    """
    dx, dy = a[0] - b[0], a[1] - b[1]
    return math.sqrt(dx * dx + dy * dy) * _BELOW


def _centre(state) -> tuple[float, float]:
    return (float(state[0]) + 0.5, float(state[1]) + 0.5)


# --------------------------------------------------------------------------------------- objective
class CostToGoObjective(ob.PathLengthOptimizationObjective):
    """Path length, with a cost-to-go field in ``motionCostHeuristic`` and ``motionCostBestEstimate``.

    Parameters
    ----------
    si
        The space information of a 2-D ``RealVectorStateSpace`` (row, column coordinates).
    goal, goal_tolerance
        The goal point and the radius of the goal region.
    lower
        A field below the true cost-to-go (or ``None``: Euclidean only). ``motionCostHeuristic(x, g)``
        for ``g`` in the goal region returns ``max(|x - g|, lower(x) - |g - goal|)``, so it stays
        admissible whenever ``lower`` is. Any other pair gets the Euclidean distance.
    estimate, eps
        A central estimate (or ``None``) for ``motionCostBestEstimate``, clipped to
        ``[euclid, eps * euclid]`` (eps-bounded, possibly over-estimating).
    inadmissible
        ``True``: also give the eps-bounded estimate to ``motionCostHeuristic`` (then switch BIT* pruning
        off), except at ``start``. ``"until-solution"``: the same until :meth:`watch`'s callable says
        the planner holds an exact solution, the admissible value from then on. ``False``: admissible.
    refine_with_lower
        With ``"until-solution"``: after the switch, ``max(euclid, lower)`` (``True``, the default) or
        the Euclidean distance alone (``False``: no lookup per call, so the refinement runs as fast as
        the plain Euclidean objective; better when the deflated field adds little, as measured in the
        README's OMPL benchmark).
    start
        The start point: its own cost-to-go stays admissible in every mode (BIT*'s termination bound).

    ``calls`` counts the goal queries answered from a field; ``error`` holds the first exception a
    callback raised (the callback then returns the Euclidean distance and ``should_stop()`` is true).
    """

    def __init__(
        self,
        si,
        goal: Sequence[float],
        goal_tolerance: float,
        lower: Field | None = None,
        estimate: Field | None = None,
        *,
        eps: float = 2.0,
        inadmissible: bool | str = False,
        record: bool = False,
        start: Sequence[float] | None = None,
        refine_with_lower: bool = True,
    ):
        if inadmissible not in (False, True, "until-solution"):
            raise ValueError(f"inadmissible must be False, True or 'until-solution', got {inadmissible!r}")
        super().__init__(si)
        self.goal = (float(goal[0]), float(goal[1]))
        self.tolerance = float(goal_tolerance)
        self._lower = lower.lookup() if lower is not None else None
        self._estimate = estimate.lookup() if estimate is not None else None
        self.eps = float(eps)
        self.inadmissible = inadmissible
        self.start = None if start is None else (float(start[0]), float(start[1]))
        self.refine_with_lower = bool(refine_with_lower)
        #: Whether a goal query reads a field at all (``False``: the Euclidean fast path).
        self._fields = self._lower is not None or bool(inadmissible)
        self._has_solution: Callable[[], bool] | None = None
        self._countdown = 0
        #: Call count at which ``"until-solution"`` switched to admissible values (``None``: not yet).
        self.switched_at: int | None = None
        self.calls = 0
        self.error: BaseException | None = None
        self.record = record
        # with ``record``: quarter-cell -> the largest field value read there (to check it against a reference)
        self.returned: dict[tuple[int, int], float] = {}

    def should_stop(self) -> bool:
        return self.error is not None

    def watch(self, has_solution: Callable[[], bool]) -> None:
        """What ends ``"until-solution"``'s inflated phase: a callable that is true once the planner
        holds an exact solution (asked every 32 goal queries). For BIT*, whose problem definition
        learns of a solution only when ``solve`` returns, :func:`plan_with_ompl` passes "the planner's
        ``bestCost()`` is finite"."""
        self._has_solution = has_solution

    def _inflated(self, a) -> bool:
        """Whether the eps-bounded estimate may go to ``motionCostHeuristic`` for state ``a`` now."""
        if not self.inadmissible or self.switched_at is not None:
            return False
        if self.start is not None and a[0] == self.start[0] and a[1] == self.start[1]:
            return False
        if self.inadmissible == "until-solution" and self._has_solution is not None:
            self._countdown -= 1
            if self._countdown <= 0:
                self._countdown = 32
                if self._has_solution():
                    self.switched_at = self.calls
                    if not self.refine_with_lower:
                        self._lower = None
                        self._fields = False
                    return False
        return True

    def _goal_offset(self, b) -> float | None:
        d = math.hypot(b[0] - self.goal[0], b[1] - self.goal[1])
        return d if d <= self.tolerance + 1e-9 else None

    def _bounded(self, a, euclid: float) -> float:
        if self._estimate is None:
            return euclid
        v = self._estimate(a[0], a[1])
        return min(max(v, euclid), self.eps * euclid)

    def motionCostHeuristic(self, a, b):  # noqa: N802 - OMPL's name
        try:
            euclid = _below_distance(a, b)
            off = self._goal_offset(b) if self._fields else None
            if off is None:
                return ob.Cost(euclid)
            self.calls += 1
            if self._inflated(a):
                return ob.Cost(float(self._bounded(a, euclid)))
            if self._lower is None:
                return ob.Cost(euclid)
            field = self._lower(a[0], a[1])
            if self.record:
                key = (int(a[0] * 4), int(a[1] * 4))
                if field > self.returned.get(key, -1.0):
                    self.returned[key] = field
            v = (field - off) * _BELOW  # cost to b >= cost to the goal point - |b - goal|
            return ob.Cost(float(v if v > euclid else euclid))
        except BaseException as exc:  # noqa: BLE001 - never let an exception reach C++
            return self._fail(exc, a, b)

    def motionCostBestEstimate(self, a, b):  # noqa: N802 - OMPL's name
        try:
            euclid = _below_distance(a, b)
            if self._estimate is None or self._goal_offset(b) is None:
                return ob.Cost(euclid)
            return ob.Cost(float(self._bounded(a, euclid)))
        except BaseException as exc:  # noqa: BLE001
            return self._fail(exc, a, b)

    def _fail(self, exc: BaseException, a, b):
        if self.error is None:
            self.error = exc
        try:
            return ob.Cost(_below_distance(a, b))
        except BaseException:  # noqa: BLE001
            return ob.Cost(0.0)


# --------------------------------------------------------------------------------------- world
class OMPLWorld:
    """The continuous version of a grid problem: ``RealVectorStateSpace(2)`` over the map.

    The robot is a square of half-width ``clearance`` (0.05 cells by default): a state ``(x, y)`` is
    valid when the square lies in the map and its four corners lie in free cells. A positive clearance
    closes the zero-width gaps between diagonally touching blocked cells, which a point could slip
    through and no grid path uses. Motions are checked every ``resolution`` map cells. Start and goal are the centres of the
    problem's start and goal cells; the goal region is a disc of radius ``goal_tolerance``. The
    Euclidean distance is the admissible bound. Holds every OMPL object it creates.
    """

    def __init__(
        self,
        problem: Problem,
        *,
        resolution: float = 0.1,
        goal_tolerance: float = 0.5,
        clearance: float = 0.05,
    ):
        if not (0.0 < clearance < 0.5):
            raise ValueError(f"clearance must be in (0, 0.5) cells, got {clearance!r}")
        if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and 0 < resolution <= 1):
            raise ValueError(f"resolution must be in (0, 1] cells, got {resolution!r}")
        if not (
            isinstance(goal_tolerance, (int, float)) and math.isfinite(goal_tolerance) and goal_tolerance > 0
        ):
            raise ValueError(f"goal_tolerance must be a positive number of cells, got {goal_tolerance!r}")
        occ = np.asarray(problem.context["occupancy"], dtype=bool)
        if occ.ndim != 2:
            raise ValueError("OMPLWorld needs a problem with a 2-D occupancy context")
        for role, s in (("start", problem.start), ("goal", problem.goal)):
            r, c = int(s[0]), int(s[1])
            if not (0 <= r < occ.shape[0] and 0 <= c < occ.shape[1]) or occ[r, c]:
                raise ValueError(f"{role} {tuple(s)} is not a free cell of the map")
        self.problem = problem
        self.occupancy = occ
        self.start = _centre(problem.start)
        self.goal = _centre(problem.goal)
        self.goal_tolerance = float(goal_tolerance)
        h, w = occ.shape
        self.space = ob.RealVectorStateSpace(2)
        self.bounds = ob.RealVectorBounds(2)
        self.bounds.setLow(0, 0.0)
        self.bounds.setHigh(0, float(h))
        self.bounds.setLow(1, 0.0)
        self.bounds.setHigh(1, float(w))
        self.space.setBounds(self.bounds)
        self.setup = og.SimpleSetup(self.space)
        free = (~occ).tolist()
        lo, hi_x, hi_y = float(clearance), h - float(clearance), w - float(clearance)
        self.clearance = float(clearance)
        self.state_checks = 0
        self.error: BaseException | None = None

        def valid(s) -> bool:
            try:
                self.state_checks += 1
                x, y = s[0], s[1]
                if not (lo <= x < hi_x and lo <= y < hi_y):
                    return False
                r0, r1, c0, c1 = int(x - lo), int(x + lo), int(y - lo), int(y + lo)
                return bool(free[r0][c0] and free[r0][c1] and free[r1][c0] and free[r1][c1])
            except BaseException as exc:  # noqa: BLE001 - never let an exception reach C++
                if self.error is None:
                    self.error = exc
                return False

        self._valid = valid
        self.setup.setStateValidityChecker(valid)
        self.si = self.setup.getSpaceInformation()
        self.si.setStateValidityCheckingResolution(resolution / self.space.getMaximumExtent())
        self._start_state = self.space.allocState()
        self._goal_state = self.space.allocState()
        self._start_state[0], self._start_state[1] = self.start
        self._goal_state[0], self._goal_state[1] = self.goal
        self.setup.setStartAndGoalStates(self._start_state, self._goal_state, self.goal_tolerance)
        self.objective: CostToGoObjective | None = None
        self.planner = None

    def set_objective(self, objective) -> None:
        self.objective = objective
        self.setup.setOptimizationObjective(objective)

    def set_planner(self, planner) -> None:
        self.planner = planner
        self.setup.setPlanner(planner)


def make_planner(
    name: str, si, *, samples: int | None = None, prune: bool = True, first_solution: bool = True
):
    """One of :data:`PLANNERS` by name, configured for learnheur's objectives.

    BIT*: ``samples`` per batch, pruning, stop at the first solution. FMT*/BFMT: ``samples`` samples and
    heuristics on (they then read ``motionCostHeuristic``). PRM-family planners are refused: they
    deadlock with any Python objective.
    """
    if name in _DEADLOCK:
        raise ValueError(
            f"{name} deadlocks with a Python objective in the ompl wheel (its solve holds the interpreter "
            f"lock while a worker thread calls the objective); use one of {', '.join(PLANNERS)}"
        )
    try:
        planner = PLANNERS[name](si)
    except KeyError:
        raise ValueError(f"unknown OMPL planner {name!r}; choose one of {', '.join(PLANNERS)}") from None
    if name == "BITstar":
        if samples:
            planner.setSamplesPerBatch(int(samples))
        planner.setPruning(bool(prune))
        planner.setStopOnSolnImprovement(bool(first_solution))
    elif name in ("FMT", "BFMT"):
        if samples:
            planner.setNumSamples(int(samples))
        planner.setHeuristics(True)
    return planner


@dataclasses.dataclass
class OMPLResult:
    """What one OMPL solve returned and cost."""

    planner: str
    heuristic: str
    #: An exact solution (a path into the goal region) was found.
    solved: bool
    #: The same as ``solved`` (kept for the benchmarks' wording).
    exact: bool
    #: The cost of ``path``; ``inf`` without an exact solution.
    cost: float
    #: The exact solution's states; empty when there is none (an approximate one is not a path).
    path: list[tuple[float, float]]
    time_s: float
    field_time_s: float
    iterations: int | None
    state_checks: int
    heuristic_calls: int
    world: OMPLWorld = dataclasses.field(repr=False)
    #: OMPL's planner status, e.g. ``"Exact solution"``, ``"Approximate solution"``, ``"Timeout"``.
    status: str = ""
    #: With an approximate solution only: the states of the path that gets nearest the goal.
    approximate_path: list[tuple[float, float]] = dataclasses.field(default_factory=list)


def plan_with_ompl(
    domain: Domain,
    problem: Problem,
    planner: str = "BITstar",
    heuristic: GridCostToGo | str | None = None,
    *,
    time: float = 1.0,
    first_solution: bool = True,
    samples: int | None = 2000,
    prune: bool | None = None,
    inadmissible: bool | str = False,
    refine_with_lower: bool = True,
    resolution: float = 0.1,
    goal_tolerance: float = 0.5,
    clearance: float = 0.05,
    record: bool = False,
) -> OMPLResult:
    """Plan ``problem`` of a 2-D grid domain with an OMPL planner in the continuous map.

    ``heuristic``: ``None`` (Euclidean, through the same Python objective), ``"cpp"`` (OMPL's own C++
    path-length objective: the wall-clock reference), ``"oracle"`` (the :func:`reference_field`), or a
    :class:`GridCostToGo` (a calibrated learned heuristic). ``time`` bounds the solve in seconds;
    ``first_solution`` stops BIT* at its first solution. ``inadmissible=True`` gives the eps-bounded
    estimate to ``motionCostHeuristic`` and switches pruning off; ``inadmissible="until-solution"``
    does so until the first exact solution, then gives admissible values (the first solution of
    ``True``, the refinement of an admissible heuristic; see :class:`CostToGoObjective`), the
    learned lower bound or, with ``refine_with_lower=False``, the Euclidean distance alone.

    ``prune`` (BIT*'s graph pruning): ``None`` (the default) switches it on unless ``inadmissible``.
    BIT* prunes with ``motionCostHeuristic``, so it needs a value that never exceeds OMPL's own
    distance, not even by a rounding step: the objective's Euclidean bound is computed one part in
    10^12 below it (an earlier ``math.hypot`` bound was one bit above it now and then, and the 2.0.1
    wheel's BIT* segfaulted on about one seeded 0.05 s solve in a hundred).

    Raises the first exception any callback raised (after the planner has stopped).
    """
    if domain.specs.state_dim != 2 or not domain.specs.map_shaped:
        raise ValueError(
            f"plan_with_ompl plans for 2-D map domains with (row, col) states; {domain!r} has "
            f"state_dim={domain.specs.state_dim}"
        )
    world = OMPLWorld(problem, resolution=resolution, goal_tolerance=goal_tolerance, clearance=clearance)
    t0 = _now()
    name = "cpp" if heuristic == "cpp" else "euclid"
    if heuristic != "cpp":
        lower = estimate = None
        eps = 2.0
        if heuristic == "oracle":
            lower = reference_field(world.occupancy, world.goal)
            estimate, name = lower, "oracle"
        elif isinstance(heuristic, GridCostToGo):
            lower, estimate = heuristic.fields(domain, problem)
            eps, name = heuristic.eps, heuristic.name
        elif heuristic is not None:
            raise TypeError(f"heuristic must be None, 'cpp', 'oracle' or a GridCostToGo, got {heuristic!r}")
        world.set_objective(
            CostToGoObjective(
                world.si,
                world.goal,
                goal_tolerance,
                lower,
                estimate,
                eps=eps,
                inadmissible=inadmissible,
                record=record,
                start=world.start,
                refine_with_lower=refine_with_lower,
            )
        )
    else:
        world.set_objective(ob.PathLengthOptimizationObjective(world.si))
    field_time = _now() - t0
    if prune is None:
        prune = not inadmissible
    elif prune and inadmissible:
        raise ValueError(
            "prune=True needs an admissible motionCostHeuristic, and inadmissible gives it eps-bounded "
            "values (BIT* may prune the optimum or crash): leave prune=None or pass prune=False"
        )
    p = make_planner(planner, world.si, samples=samples, prune=prune, first_solution=first_solution)
    world.set_planner(p)
    obj = world.objective
    if inadmissible == "until-solution" and isinstance(obj, CostToGoObjective):
        if hasattr(p, "bestCost"):  # BIT*: its problem definition hears of a solution only at the end
            obj.watch(lambda: math.isfinite(p.bestCost().value()))
        else:
            pdef = world.setup.getProblemDefinition()
            obj.watch(pdef.hasExactSolution)
    stop = ob.PlannerTerminationCondition(
        lambda: world.error is not None or (isinstance(obj, CostToGoObjective) and obj.should_stop())
    )
    ptc = ob.plannerOrTerminationCondition(ob.timedPlannerTerminationCondition(float(time)), stop)
    t1 = _now()
    status = world.setup.solve(ptc)
    elapsed = _now() - t1
    error = world.error or (obj.error if isinstance(obj, CostToGoObjective) else None)
    if error is not None:
        raise error
    found = bool(status)
    exact = bool(world.setup.haveExactSolutionPath()) if found else False
    path: list[tuple[float, float]] = []
    approximate: list[tuple[float, float]] = []
    cost = math.inf
    if found:
        sol = world.setup.getSolutionPath()
        states = [(float(s[0]), float(s[1])) for s in sol.getStates()]
        if exact:
            path, cost = states, float(sol.length())
        else:  # reported as what it is: the nearest the planner got, not a path to the goal
            approximate = states
    iterations = int(p.numIterations()) if hasattr(p, "numIterations") else None
    return OMPLResult(
        planner=planner,
        heuristic=name,
        solved=exact,
        exact=exact,
        cost=cost,
        path=path,
        time_s=elapsed,
        field_time_s=field_time,
        iterations=iterations,
        state_checks=world.state_checks,
        heuristic_calls=obj.calls if isinstance(obj, CostToGoObjective) else 0,
        world=world,
        status=str(status.asString()) if hasattr(status, "asString") else str(status),
        approximate_path=approximate,
    )


def _now() -> float:
    return time.perf_counter()

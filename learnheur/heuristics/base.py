"""Heuristics: what a search adds to ``g`` to rank nodes, and the guarantees each gives.

A :class:`Heuristic` is configuration; :meth:`Heuristic.bind` specialises it to one problem and one
search direction and returns a *batch* function ``states -> values`` that the engine calls once per
expansion with all the newly generated states. Learned heuristics use that to run one forward pass
per expansion (or precompute a whole field at bind time) instead of one per node.

Direction
---------
``"forward"``: the value estimates the cost from a state to ``problem.goal``.
``"backward"``: the value estimates the cost from ``problem.start`` to a state (what a search that
grows from the goal needs).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from learnheur._cache import per_goal
from learnheur.domain import Domain, Problem, State

__all__ = [
    "AdmissibleHeuristic",
    "BatchFn",
    "BoundedHeuristic",
    "FunctionHeuristic",
    "Heuristic",
    "NonFiniteHeuristicError",
    "WeightedHeuristic",
    "ZeroHeuristic",
    "as_heuristic",
]

#: What :meth:`Heuristic.bind` returns: values for a batch of states, same order.
BatchFn = Callable[[Sequence[State]], Sequence[float]]

_DIRECTIONS = ("forward", "backward")


class NonFiniteHeuristicError(ValueError):
    """A heuristic (typically a network) returned NaN or an infinite value."""


def with_scalar(batch: Callable, scalar: Callable[[State], float]) -> Callable:
    """Attach a per-state function to a batch function; the engine calls it inline when present.

    Only for values cheaper to compute than a Python call into a batch (closed-form bounds).
    """
    batch.scalar = scalar  # type: ignore[attr-defined]
    return batch


def _check_direction(direction: str) -> None:
    if direction not in _DIRECTIONS:
        raise ValueError(f"direction must be 'forward' or 'backward', not {direction!r}")


class Heuristic(ABC):
    """Base class of heuristics.

    Attributes
    ----------
    admissible
        Never over-estimates the true cost. A* with an admissible heuristic returns optimal paths.
    consistent
        ``h(s) <= c(s, s') + h(s')``: A* then never re-opens a node.
    name
        Label used in reports.
    """

    admissible: bool = False
    consistent: bool = False
    name: str = "heuristic"
    #: :func:`learnheur.astar` refuses this heuristic unless given ``eps`` (it guarantees nothing alone).
    needs_bound: bool = False

    def bounded(self, eps: float, lower: Heuristic | None = None) -> BoundedHeuristic:
        """This heuristic clipped to ``[h_lower, eps * h_lower]``: eps-admissible whatever it says."""
        return BoundedHeuristic(self, eps, lower)

    def clip_bound(self) -> Heuristic | None:
        """The admissible bound :class:`BoundedHeuristic` clips this heuristic to when given no
        ``lower``; ``None`` (the default): the domain's ``h_adm``. A learned field with
        ``clip="base"`` answers the bound its field builds on
        (:class:`~learnheur.heuristics.FieldBaseBound`)."""
        return None

    @abstractmethod
    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        """A batch function for ``problem`` in ``direction`` (see the module docstring)."""

    def array_form(self, domain: Domain, problem: Problem, graph, *, direction: str = "forward"):
        """The same values as an :class:`~learnheur.search.compiled.ArrayHeuristic` over ``graph``'s
        nodes (for the compiled engine), or ``None`` when this heuristic has none."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class AdmissibleHeuristic(Heuristic):
    """The domain's own lower bound ``h_adm`` (:meth:`learnheur.domain.Domain.lower_bound`).

    Admissible by the domain contract, so A* with it is optimal; consistent when the domain declares
    ``specs.consistent_lower_bound`` (Manhattan and octile distances on grids are).
    """

    admissible = True
    name = "h_adm"

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        _check_direction(direction)
        if direction == "forward":
            one = domain.lower_bound_to(problem, problem.goal)
        else:
            one = domain.lower_bound_from(problem, problem.start)
        return with_scalar(lambda states: [one(s) for s in states], one)

    def array_form(self, domain, problem, graph, *, direction="forward"):
        target = problem.goal if direction == "forward" else problem.start
        return domain.lower_bound_array(problem, target, direction=direction)


class ZeroHeuristic(Heuristic):
    """``h = 0``: A* becomes Dijkstra's algorithm. Admissible and consistent."""

    admissible = True
    consistent = True
    name = "zero"

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        _check_direction(direction)
        return with_scalar(lambda states: [0.0] * len(states), lambda s: 0.0)

    def array_form(self, domain, problem, graph, *, direction="forward"):
        from learnheur.search.compiled import ZERO, ArrayHeuristic

        return ArrayHeuristic(ZERO)


class FunctionHeuristic(Heuristic):
    """Wrap a plain function ``fn(state) -> float`` (forward direction, no guarantee assumed)."""

    def __init__(self, fn: Callable[[State], float], name: str | None = None):
        self.fn = fn
        self.name = name or getattr(fn, "__name__", "function")

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        if direction != "forward":
            raise ValueError("a plain function heuristic estimates cost to the goal; use it forward only")
        fn = self.fn
        return lambda states: [fn(s) for s in states]


class BoundedHeuristic(Heuristic):
    """``clip(h_inner, h_lower, eps * h_lower)``: any estimate made eps-admissible.

    Returns ``min(max(h_inner(s), h_lower(s)), eps * h_lower(s))`` for every state, where ``h_lower``
    is an admissible bound: the domain's ``h_adm`` unless ``lower`` or the inner heuristic's
    :meth:`~Heuristic.clip_bound` names a stronger one.

    Guarantee
    ---------
    Since ``h <= eps * h_lower <= eps * h*``, the heuristic is eps-admissible whatever ``inner`` returns,
    and A* with re-opening (the default of :func:`learnheur.astar`) returns a path whose cost is at most
    ``eps`` times the optimal cost. At ``eps = 1`` it equals ``h_lower`` exactly, so search behaves as
    with ``h_lower``. It is in general *not* consistent, so the engine may re-open nodes.

    A NaN (or ``-inf``) inner value raises :class:`NonFiniteHeuristicError` naming the state: a broken
    model must never silently steer the search. ``+inf`` means "cannot reach the goal" (the oracle
    says so of dead ends) and is clipped to ``eps * h_lower`` like any large value; learned heuristics
    reject infinite network outputs themselves.

    Parameters
    ----------
    inner
        Any heuristic, typically a learned one, or a function ``state -> float``.
    eps
        Suboptimality bound, ``eps >= 1``.
    lower
        The admissible heuristic; defaults to ``inner.clip_bound()``, else the domain's ``h_adm``.
        The stronger it is, the higher the ceiling ``eps * h_lower`` and the floor; both keep the bound.
    """

    def __init__(
        self, inner: Heuristic | Callable[[State], float], eps: float, lower: Heuristic | None = None
    ):
        if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps >= 1.0):
            raise ValueError(f"eps must be a finite number >= 1, got {eps!r}")
        self.inner = as_heuristic(inner)
        self.eps = float(eps)
        if lower is None:
            lower = self.inner.clip_bound()
        self.lower = lower if lower is not None else AdmissibleHeuristic()
        self.name = f"{getattr(inner, 'name', 'h')}@eps={self.eps:g}"

    @property
    def admissible(self) -> bool:  # type: ignore[override]
        return self.eps == 1.0

    def _clip(self, val: np.ndarray, lo: np.ndarray, state_of: Callable[[int], State]) -> np.ndarray:
        """The guarantee itself, shared by the batch and the array forms."""
        broken = np.isnan(val) | (val == -np.inf)
        if broken.any():
            bad = int(np.flatnonzero(broken)[0])
            raise NonFiniteHeuristicError(
                f"heuristic {getattr(self.inner, 'name', self.inner)!r} returned {val[bad]} for state {state_of(bad)!r}"
            )
        return np.minimum(np.maximum(val, lo), self.eps * lo)

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        lo_fn = self.lower.bind(domain, problem, direction=direction)
        if self.eps == 1.0:
            return lo_fn
        in_fn = self.inner.bind(domain, problem, direction=direction)

        def bounded(states: Sequence[State]) -> Sequence[float]:
            lo = np.asarray(lo_fn(states), dtype=np.float64)
            val = np.asarray(in_fn(states), dtype=np.float64)
            return self._clip(val, lo, states.__getitem__).tolist()

        return bounded

    def array_form(self, domain, problem, graph, *, direction="forward"):
        """The clipped table over ``graph``'s nodes, cached on the problem.

        Clipping touches every node (about 1.5 ms on a 512x512 map, more than a whole short search),
        so the table is kept in the problem's cache (for the latest
        :data:`~learnheur._cache.CACHED_GOALS` targets) and reused while the inner and lower forms
        are the same objects: every further search to the same goal with a cached learned field then
        costs the search alone.
        """
        fused = getattr(self.inner, "clipped_form", None)
        if fused is not None and self.eps != 1.0 and direction == "forward":
            # a learned field clipped to its own base: one pass, cached by the model (learned.py)
            form = fused(domain, problem, graph, self.lower, self.eps)
            if form is not None:
                return form
        lo_form = self.lower.array_form(domain, problem, graph, direction=direction)
        if lo_form is None or self.eps == 1.0:
            return lo_form
        inner = self.inner.array_form(domain, problem, graph, direction=direction)
        if inner is None:
            return None
        from learnheur.search.compiled import TABLE, ArrayHeuristic

        target = problem.goal if direction == "forward" else problem.start
        slot = per_goal(problem.cache, "learnheur.bounded", (direction, domain.key(target)))
        key = (self.eps, id(graph))
        made = slot.get(key)
        if made is not None and _same_form(made[0], inner) and _same_form(made[1], lo_form):
            return made[2]
        table = self._clip(inner.values(graph.coords), lo_form.values(graph.coords), graph.state_of)
        form = ArrayHeuristic(TABLE, table=table)
        slot[key] = (inner, lo_form, form)
        return form

    def __repr__(self) -> str:
        return f"BoundedHeuristic({self.inner!r}, eps={self.eps:g})"


def _same_form(a, b) -> bool:
    """Whether two array forms give the same values: the same table object, or the same closed form."""
    if a.kind != b.kind:
        return False
    if a.table is not None or b.table is not None:
        return a.table is b.table and a.index is b.index and a.lm is b.lm and a.node == b.node
    return a.k == b.k and tuple(a.target) == tuple(b.target)


def as_heuristic(h: Any) -> Heuristic:
    """``None`` -> :class:`AdmissibleHeuristic`; a :class:`Heuristic` as is; a callable -> :class:`FunctionHeuristic`."""
    if h is None:
        return AdmissibleHeuristic()
    if isinstance(h, Heuristic):
        return h
    if callable(h):
        return FunctionHeuristic(h)
    raise TypeError(f"heuristic must be None, a learnheur Heuristic or a callable, not {type(h).__name__}")


class WeightedHeuristic(Heuristic):
    """``eps * h_lower``: weighted A*'s heuristic, the practitioner's baseline at a given eps.

    Guarantee
    ---------
    ``eps * h_lower <= eps * h*`` when ``h_lower`` is admissible, so A* with re-opening returns a path
    within ``eps`` times the optimum (the same bound :class:`BoundedHeuristic` gives a learned value,
    obtained without learning: what any learned heuristic must beat at equal ``eps``). It equals
    ``BoundedHeuristic(h, eps)`` for an inner ``h`` that is always ``+inf``.

    Parameters
    ----------
    eps
        The weight, ``>= 1``.
    lower
        The admissible heuristic to inflate; the domain's ``h_adm`` by default.
    """

    def __init__(self, eps: float, lower: Heuristic | None = None):
        if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps >= 1.0):
            raise ValueError(f"eps must be a finite number >= 1, got {eps!r}")
        self.eps = float(eps)
        self.lower = lower if lower is not None else AdmissibleHeuristic()
        self.name = f"weighted-{getattr(self.lower, 'name', 'h')}"

    @property
    def admissible(self) -> bool:  # type: ignore[override]
        return self.eps == 1.0 and self.lower.admissible

    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        lo_fn = self.lower.bind(domain, problem, direction=direction)
        w = self.eps
        if w == 1.0:
            return lo_fn
        scalar = getattr(lo_fn, "scalar", None)
        batch = lambda states: [w * v for v in lo_fn(states)]  # noqa: E731
        return with_scalar(batch, lambda s: w * scalar(s)) if scalar is not None else batch

    def array_form(self, domain, problem, graph, *, direction="forward"):
        lo_form = self.lower.array_form(domain, problem, graph, direction=direction)
        if lo_form is None or self.eps == 1.0:
            return lo_form
        from learnheur.search.compiled import INDEXED, LANDMARK_DIRECTED, TABLE, ArrayHeuristic

        if lo_form.kind == INDEXED:  # weighted where it is kept: the same positions
            return ArrayHeuristic(INDEXED, table=self.eps * lo_form.table, index=lo_form.index)
        if lo_form.kind == LANDMARK_DIRECTED:  # w * max(base, terms) = max(w * base, w * terms)
            return ArrayHeuristic(
                LANDMARK_DIRECTED,
                k=lo_form.k * self.eps,
                table=self.eps * np.asarray(lo_form.table, dtype=np.float64),
                index=lo_form.index,
                lm=lo_form.lm,
                node=lo_form.node,
            )
        return ArrayHeuristic(TABLE, table=self.eps * lo_form.values(graph.coords))

    def __repr__(self) -> str:
        return f"WeightedHeuristic(eps={self.eps:g})"

"""The one best-first search engine: A*, weighted A*, bounded A*, Dijkstra and prolonged search.

Every search in learnheur, the explorers that build datasets included, runs through
:func:`best_first`; :func:`astar` is its public face. Only the stopping rule, the direction and the
heuristic differ between them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Hashable, Mapping
from heapq import heappop, heappush
from typing import Any

from learnheur.domain import Domain, Problem, State
from learnheur.heuristics.base import BoundedHeuristic, as_heuristic

__all__ = ["SearchResult", "astar", "best_first"]

_REL_TOL = 1e-9  # a g-improvement below this relative size is float noise, not a better path


@dataclasses.dataclass
class SearchResult:
    """What a search found and what it cost.

    Attributes
    ----------
    path
        States from ``problem.start`` to ``problem.goal`` (start first, whatever the direction), or
        ``None`` when the target was not reached (unreachable, or the node limit was hit).
    cost
        Cost of ``path``; ``math.inf`` when there is none.
    status
        ``"found"``, ``"unreachable"`` (the reachable space was exhausted) or ``"node_limit"``.
    expanded
        Number of expansions (nodes taken off OPEN and closed; a re-opened node counts again).
    generated
        Number of successor (or predecessor) transitions whose end was put on OPEN.
    reopened
        Number of closed nodes put back on OPEN because a cheaper path to them appeared.
    closed_at_target
        ``len(closed)`` when the target was closed (``None`` if it never was).
    time_s, time_heuristic_s
        Wall-clock of the whole search and of the batched heuristic calls within it (binding
        included). A closed-form heuristic evaluated inline (``h_adm``) counts as search time.
    g
        ``key -> g`` for every node reached: cost from the root (start forward, goal backward).
    closed
        Keys of CLOSED at the end, in the order they were (last) closed.
    states
        ``key -> state`` for every node reached.

    A compiled search's result builds ``path``, ``g``, ``closed`` and ``states`` on first read, so it
    keeps the search's graph alive (on a 256x256 ``DoubleIntegrator-v0`` map, 100-150 MB). A loop
    over many maps should keep each result's numbers and path, not the result.
    """

    path: list[State] | None
    cost: float
    status: str
    direction: str
    expanded: int
    generated: int
    reopened: int
    closed_at_target: int | None
    time_s: float
    time_heuristic_s: float
    g: Mapping[Hashable, float] = dataclasses.field(repr=False)
    closed: Mapping[Hashable, None] = dataclasses.field(repr=False)
    states: Mapping[Hashable, State] = dataclasses.field(repr=False)
    engine: str = "python"
    #: Compiled path only: the raw per-node arrays (graph, g, closed mask, orders) for fast consumers.
    arrays: dict | None = dataclasses.field(default=None, repr=False)

    @property
    def found(self) -> bool:
        return self.path is not None

    @property
    def open_keys(self) -> list[Hashable]:
        """Keys reached but not closed at the end (the OPEN list)."""
        closed = self.closed
        return [k for k in self.g if k not in closed]


class _Identity(dict):
    """``states`` of a domain whose states are their own keys: maps each reached key to itself."""

    def __init__(self, g: dict):
        super().__init__()
        self._g = g

    def __missing__(self, k):
        if k in self._g:
            return k
        raise KeyError(k)

    def __contains__(self, k):
        return k in self._g

    def __len__(self):
        return len(self._g)

    def __iter__(self):
        return iter(self._g)


def best_first(
    domain: Domain,
    problem: Problem,
    heuristic: Any = None,
    *,
    direction: str = "forward",
    weight: float = 1.0,
    prolong: float = 1.0,
    max_expansions: int | None = None,
    reopen: bool = True,
    engine: str = "auto",
) -> SearchResult:
    """Best-first search on ``f = g + weight * h`` with a configurable stopping rule.

    Forward search grows from ``problem.start`` through ``domain.successors`` towards the goal;
    backward search grows from ``problem.goal`` through ``domain.predecessors`` towards the start, so
    its ``g`` is the cost-to-go of every node it reaches.

    Stopping rule: when the target is closed, CLOSED holds ``n`` nodes; the search stops as soon as
    CLOSED holds ``prolong * n`` nodes (``prolong = 1``: at once, plain A*; ``prolong = 4``: the
    paper's prolonged search; ``prolong = inf``: exhaust the reachable space), or when OPEN is empty,
    or after ``max_expansions`` expansions.

    Tie-breaking: among equal ``f``, the node with the larger ``g`` first, then the most recently
    generated. On grids, where many nodes share ``f``, this alone saves a large share of expansions.

    Engine: ``"python"`` runs the loop below on any domain. ``"compiled"`` runs the same loop in
    numba (:mod:`learnheur.search.compiled`) and needs a domain that describes the problem as arrays
    and a heuristic with an array form; ``"auto"`` (default) takes it whenever both are available.
    Both give identical results. Per-node outputs (``g``, ``closed``, ``states``, ``arrays``) are
    collected with the search; :func:`astar`, which serves planning, builds them on first read instead.
    """
    return _best_first(
        domain,
        problem,
        heuristic,
        direction=direction,
        weight=weight,
        prolong=prolong,
        max_expansions=max_expansions,
        reopen=reopen,
        engine=engine,
        nodes=True,
    )


def check_search_arguments(direction, weight, prolong, max_expansions, engine) -> None:
    """The argument checks of every search (:func:`best_first`, :func:`~learnheur.search.astar_many`)."""
    if direction not in ("forward", "backward"):
        raise ValueError(f"direction must be 'forward' or 'backward', not {direction!r}")
    if not (weight >= 1.0 and math.isfinite(weight)):
        raise ValueError(f"weight must be a finite number >= 1, got {weight!r}")
    if not prolong >= 1.0:
        raise ValueError(f"prolong must be >= 1 (or math.inf), got {prolong!r}")
    if max_expansions is not None and max_expansions < 0:
        raise ValueError(f"max_expansions must be >= 0, got {max_expansions!r}")
    if engine not in ("auto", "python", "compiled"):
        raise ValueError(f"engine must be 'auto', 'python' or 'compiled', not {engine!r}")


def _best_first(
    domain, problem, heuristic, *, direction, weight, prolong, max_expansions, reopen, engine, nodes
) -> SearchResult:
    """:func:`best_first`; ``nodes=False``: the compiled path collects path and counters only and
    recomputes the per-node outputs (the same search again) if they are read."""
    check_search_arguments(direction, weight, prolong, max_expansions, engine)
    domain.validate_state(problem, problem.start, role="start")
    domain.validate_state(problem, problem.goal, role="goal")

    t0 = time.perf_counter()
    h_obj = as_heuristic(heuristic)
    if engine != "python":
        fast = _compiled(
            domain, problem, h_obj, direction, weight, prolong, max_expansions, reopen, t0, nodes
        )
        if fast is not None:
            return fast
        if engine == "compiled":
            from learnheur.search import compiled

            why = (
                "numba is not installed (pip install 'learnheur[fast]')"
                if not compiled.available()
                else f"{type(domain).__name__} gives no array graph or {h_obj!r} has no array form"
            )
            raise ValueError(f"engine='compiled' is not available here: {why}")
    h_batch = h_obj.bind(domain, problem, direction=direction)
    t_h = time.perf_counter() - t0

    if direction == "forward":
        root, target, neighbours = problem.start, problem.goal, domain.successors
    else:
        root, target, neighbours = problem.goal, problem.start, domain.predecessors
    identity_key = type(domain).key is Domain.key
    key = domain.key
    root_k = root if identity_key else key(root)
    target_k = target if identity_key else key(target)

    g: dict[Hashable, float] = {root_k: 0.0}
    parent: dict[Hashable, Hashable | None] = {root_k: None}
    states: dict[Hashable, State] = {root_k: root}
    closed: dict[Hashable, None] = {}
    th = time.perf_counter()
    h0 = float(h_batch([root])[0])
    t_h += time.perf_counter() - th
    hcache: dict[Hashable, float] = {root_k: h0}  # h of a state never changes: compute it once
    counter = 0
    heap: list[tuple[float, float, int, Hashable]] = [(weight * h0, -0.0, 0, root_k)]
    expanded = reopened = 0
    closed_at_target: int | None = None
    stop_at = math.inf
    limit = math.inf if max_expansions is None else max_expansions
    status = "unreachable"
    perf = time.perf_counter

    # A heuristic may offer a per-state function for values that cost less than a batch call.
    scalar = getattr(h_batch, "scalar", None)
    g_get = g.get
    updated: list = []  # batch path: nodes improved by this expansion, in neighbour order
    n_fresh = 0
    push, pop = heappush, heappop
    rel = _REL_TOL
    while heap:
        _, neg_g, _, k = pop(heap)
        if k in closed:
            continue
        gk = g[k]
        if -neg_g > gk:  # a stale entry: k was reached more cheaply since
            continue
        if expanded >= limit:
            status = "node_limit"
            break
        closed[k] = None
        expanded += 1
        if k == target_k and closed_at_target is None:
            closed_at_target = len(closed)
            stop_at = prolong * closed_at_target
        if len(closed) >= stop_at:
            break
        for s2, c in neighbours(problem, k if identity_key else states[k]):
            k2 = s2 if identity_key else key(s2)
            g2 = gk + c
            old = g_get(k2)
            if old is not None:
                if g2 >= old - rel * (1.0 + old):
                    continue
                if k2 in closed:
                    if not reopen:
                        continue
                    del closed[k2]
                    reopened += 1
            g[k2] = g2
            parent[k2] = k
            if scalar is not None:  # a cheap closed-form h: inline, uncached
                if not identity_key:
                    states[k2] = s2
                counter -= 1
                push(heap, (g2 + weight * scalar(s2), -g2, counter, k2))
                continue
            h2 = hcache.get(k2)
            if h2 is None:
                n_fresh += 1
                if not identity_key:
                    states[k2] = s2
            updated.append((k2, s2, g2, h2))
        if updated:
            if n_fresh:
                fresh = [t[1] for t in updated if t[3] is None]
                th = perf()
                hs = iter(h_batch(fresh))
                t_h += perf() - th
            # Push in neighbour order, as the inline path does, so tie-breaking is the same.
            for k2, _s2, g2, h2 in updated:
                if h2 is None:
                    h2 = hcache[k2] = next(hs)
                counter -= 1
                push(heap, (g2 + weight * h2, -g2, counter, k2))
            updated = []
            n_fresh = 0

    generated = -counter  # one decrement per push onto OPEN, the root's excepted
    if identity_key:
        states = _Identity(g)
    if closed_at_target is not None:
        status = "found"
        cost = g[target_k]
        chain = []
        node: Hashable | None = target_k
        while node is not None:
            chain.append(states[node])
            node = parent[node]
        path = chain[::-1] if direction == "forward" else chain
    else:
        path, cost = None, math.inf
        if status != "node_limit":
            status = "unreachable"
    return SearchResult(
        path=path,
        cost=cost,
        status=status,
        direction=direction,
        expanded=expanded,
        generated=generated,
        reopened=reopened,
        closed_at_target=closed_at_target,
        time_s=time.perf_counter() - t0,
        time_heuristic_s=t_h,
        g=g,
        closed=closed,
        states=states,
    )


_ENGINE: Any = None  # learnheur.search.compiled, imported on first use (it imports numba)
_UNBUILT = object()  # a compiled result's path before its states are made


def _engine():
    global _ENGINE
    if _ENGINE is None:
        from learnheur.search import compiled

        _ENGINE = compiled
    return _ENGINE


def _compiled(
    domain, problem, h_obj, direction, weight, prolong, max_expansions, reopen, t0, nodes=True
) -> SearchResult | None:
    compiled = _engine()
    if not compiled.available():
        return None
    graph = domain.array_graph(problem, direction=direction)
    if graph is None:
        return None
    ah = h_obj.array_form(domain, problem, graph, direction=direction)
    if ah is None:
        return None
    t_h = time.perf_counter() - t0  # building the heuristic's array form (a learned field, say)
    if direction == "forward":
        root, target = graph.node_of(problem.start), graph.node_of(problem.goal)
    else:
        root, target = graph.node_of(problem.goal), graph.node_of(problem.start)

    def search(nodes=True):  # nodes: collect the per-node outputs too
        return compiled.run(
            graph,
            ah,
            root,
            target,
            weight=weight,
            prolong=prolong,
            max_expansions=max_expansions,
            reopen=reopen,
            rel_tol=_REL_TOL,
            nodes=nodes,
        )

    if not nodes and graph.lattice is not None:  # the path and counters alone, and the quickest way
        limit = math.inf if max_expansions is None else float(max_expansions)
        st, ex, ge, ro, at, _, _, _, cost, path, _ = compiled.lattice.run(
            graph, ah, root, target, weight=weight, prolong=prolong, limit=limit, reopen=reopen, rel_tol=_REL_TOL, full=False
        )
        return _CompiledResult(st, ex, ge, ro, at, path, cost, graph, direction, t0, t_h, None, search)
    out = search(nodes)
    return _CompiledResult(
        out.status,
        out.expanded,
        out.generated,
        out.reopened,
        out.closed_at_target,
        out.path,
        out.cost,
        graph,
        direction,
        t0,
        t_h,
        out if out.reached is not None else None,  # else: the per-node outputs on first read
        search,
    )


class _CompiledResult(SearchResult):
    """A compiled search's :class:`SearchResult`: the path's states are made on first read of
    ``path``, and the per-node views (``g``, ``closed``, ``states``, ``arrays``) on first read, from
    the search's outcome (``out``), or from the same search run again (``again``) when there is
    none."""

    engine = "compiled"
    _views = None

    def __init__(
        self, status, expanded, generated, reopened, at, path, cost, graph, direction, t0, t_h, out, again=None
    ):
        if status == _ENGINE.FOUND:  # _compiled imported the engine
            self._path_nodes = path
            self._path = _UNBUILT
            self.cost = cost
            self.status = "found"
        else:
            self._path, self.cost = None, math.inf
            self.status = "node_limit" if status == _ENGINE.NODE_LIMIT else "unreachable"
        self.direction = direction
        self.expanded = expanded
        self.generated = generated
        self.reopened = reopened
        self.closed_at_target = at if at >= 0 else None
        self.time_heuristic_s = t_h
        self._graph = graph
        self._outcome = _Once(out, again)
        self.time_s = time.perf_counter() - t0

    @property  # type: ignore[override]
    def path(self):
        p = self._path
        if p is _UNBUILT:
            nodes = self._path_nodes
            p = self._path = self._graph.states(nodes if self.direction == "forward" else nodes[::-1])
        return p

    @path.setter
    def path(self, value) -> None:
        self._path = value

    def _view(self, name: str):
        if self._views is None:
            self._views = {}
        v = self._views.get(name)
        if v is None:
            compiled, graph, out = _engine(), self._graph, self._outcome
            if name == "g":
                v = compiled.NodeMap(graph, lambda: out().reached, lambda: out().full_g())
            elif name == "closed":
                v = compiled.NodeMap(graph, lambda: out().close_order, "none")
            elif name == "states":
                v = compiled.NodeMap(graph, lambda: out().reached, "state")
            else:
                v = _Arrays(graph, out)
            self._views[name] = v
        return v

    g = property(lambda self: self._view("g"))  # type: ignore[assignment]
    closed = property(lambda self: self._view("closed"))  # type: ignore[assignment]
    states = property(lambda self: self._view("states"))  # type: ignore[assignment]
    arrays = property(lambda self: self._view("arrays"))  # type: ignore[assignment]


class _Once:
    """The search's outcome, run again on first call where the result kept none. The lazy views
    hold this, not the result: a view holding the result would make a reference cycle, which keeps
    the graph and the heuristic's table alive until the cyclic garbage collector runs (measured:
    about 20 MB a search on a 64x64 DoubleIntegrator-v0 map, piling up in a generation worker)."""

    __slots__ = ("_again", "_out")

    def __init__(self, out, again):
        self._out, self._again = out, again

    def __call__(self):
        if self._out is None:
            self._out = self._again()
            self._again = None
        return self._out


class _Arrays(dict):
    """``SearchResult.arrays`` of a compiled search: ``graph`` and ``closed_order`` (a function, as
    before); ``reached_nodes`` and the node-indexed ``g`` and ``closed`` arrays on first read."""

    def __init__(self, graph, outcome):
        super().__init__(graph=graph, closed_order=lambda: outcome().close_order)
        self._outcome = outcome

    def __missing__(self, key):
        if key == "g":
            value = self._outcome().full_g()
        elif key == "closed":
            value = self._outcome().full_closed()
        elif key == "reached_nodes":
            value = self._outcome().reached
        else:
            raise KeyError(key)
        self[key] = value
        return value


def astar(
    domain: Domain,
    problem: Problem,
    heuristic: Any = None,
    *,
    direction: str = "forward",
    weight: float = 1.0,
    max_expansions: int | None = None,
    reopen: bool = True,
    engine: str = "auto",
    eps: float | None = None,
) -> SearchResult:
    """A* search from ``problem.start`` to ``problem.goal``.

    Parameters
    ----------
    domain, problem
        The model and the query.
    heuristic
        ``None`` for the domain's admissible ``h_adm``; a :class:`~learnheur.heuristics.Heuristic`
        (e.g. :class:`~learnheur.heuristics.BoundedHeuristic`); or a function ``state -> float``.
    direction
        ``"forward"`` (from the start through successors) or ``"backward"`` (from the goal through
        predecessors). The returned path always runs start to goal.
    weight
        Weighted A*: ``f = g + weight * h``.
    max_expansions
        Node limit; reaching it gives ``status == "node_limit"`` and no path.
    reopen
        Re-open closed nodes when a cheaper path to them appears (needed for inconsistent heuristics).
    engine
        ``"auto"``, ``"python"`` or ``"compiled"`` (see :func:`best_first`); results are identical.
    eps
        Clip ``heuristic`` to ``[h_adm, eps * h_adm]`` (:class:`~learnheur.heuristics.BoundedHeuristic`):
        the path then costs at most ``eps`` times the optimum, whatever the heuristic says. A heuristic
        that carries no guarantee of its own (a :class:`~learnheur.heuristics.LearnedHeuristic`) is
        refused without it; wrap it in ``BoundedHeuristic`` yourself for another lower bound, or
        pass ``eps=math.inf`` to search with its raw values on purpose (no bound).

    Guarantees
    ----------
    With an admissible heuristic the path is optimal. If ``h <= eps * h*`` (an eps-admissible
    heuristic such as :class:`~learnheur.heuristics.BoundedHeuristic`) and ``reopen`` is on, the cost
    is at most ``eps`` times optimal; with ``weight = w`` and admissible ``h``, at most ``w`` times.

    Tie-breaking: equal ``f`` goes to the larger ``g``, then to the most recently generated node.

    Returns
    -------
    SearchResult
        An unreachable goal is a result with ``path is None`` and ``status == "unreachable"``, not an
        exception. A blocked or out-of-range start or goal raises :class:`ValueError`.

    Examples
    --------
    >>> import numpy as np, learnheur
    >>> grid = learnheur.make("GridWorld-v0")
    >>> occupancy = np.array([[0, 0, 0], [1, 1, 0], [0, 0, 0]], dtype=bool)
    >>> result = learnheur.astar(grid, grid.problem(occupancy, (0, 0), (2, 0)))
    >>> result.cost, result.path[:3]
    (6.0, [(0, 0), (0, 1), (0, 2)])
    """
    if (
        heuristic is None
        and eps is None
        and engine in ("auto", "compiled")
        and direction == "forward"
        and weight == 1.0
        and max_expansions is None
        and reopen is True
    ):
        fast = _lean(domain, problem)
        if fast is not None:
            return fast
    heuristic = _bounded(heuristic, eps)
    return _best_first(
        domain,
        problem,
        heuristic,
        direction=direction,
        weight=weight,
        prolong=1.0,
        max_expansions=max_expansions,
        reopen=reopen,
        engine=engine,
        nodes=False,
    )


def _lean(domain, problem) -> SearchResult | None:
    """``astar(domain, problem)`` with every default on a lattice graph, without the general path's
    layers: the one-query cost a MAPF planner or an evaluation loop pays thousands of times (about
    2 us of 9 on a 32x32 map). The same search and result as the general path (tested), or ``None``
    when it does not apply (no compiled engine, no lattice, states that are not plain tuples) or a
    state is not a node, where the general path validates it and raises.

    It relies on the :class:`~learnheur.search.compiled.ArrayGraph` contract that ``node_of`` of a
    tuple is ``-1`` (or raises) for every state ``validate_state`` refuses, so a start and a goal
    that are nodes need no other check."""
    start, goal = problem.start, problem.goal
    if type(start) is not tuple or type(goal) is not tuple:
        return None
    compiled = _ENGINE if _ENGINE is not None else _engine()
    if not compiled.available():
        return None
    t0 = time.perf_counter()
    graph = domain.array_graph(problem)
    if graph is None or graph.lattice is None:
        return None
    try:
        root, target = graph.node_of(start), graph.node_of(goal)
    except (TypeError, ValueError, IndexError, KeyError):
        return None
    if root < 0 or target < 0:
        return None
    ah = domain.lower_bound_array(problem, goal)
    if ah is None:
        return None
    t_h = time.perf_counter() - t0
    st, ex, ge, ro, at, _, _, _, cost, path, _ = compiled.lattice.run(
        graph, ah, root, target, weight=1.0, prolong=1.0, limit=math.inf, reopen=True, rel_tol=_REL_TOL, full=False
    )
    return _CompiledResult(st, ex, ge, ro, at, path, cost, graph, "forward", t0, t_h, None, _Again(graph, ah, root, target))


class _Again:
    """The search of :func:`_lean` run again with every per-node output, for a result's lazy views."""

    __slots__ = ("args",)

    def __init__(self, graph, ah, root, target):
        self.args = (graph, ah, root, target)

    def __call__(self):
        graph, ah, root, target = self.args
        return _engine().run(
            graph, ah, root, target, weight=1.0, prolong=1.0, max_expansions=None, reopen=True, rel_tol=_REL_TOL, nodes=True
        )


def _bounded(heuristic: Any, eps: float | None) -> Any:
    """``heuristic`` clipped at ``eps``; a heuristic that needs a bound is refused without one."""
    if eps is None:
        if getattr(heuristic, "needs_bound", False):
            raise ValueError(
                f"heuristic {getattr(heuristic, 'name', heuristic)!r} carries no guarantee: pass eps "
                "(astar(..., eps=2) keeps the path within 2x optimal), use heuristic.bounded(eps), or "
                "pass eps=math.inf to search with its raw values and no bound"
            )
        return heuristic
    if eps == math.inf:
        return heuristic
    return BoundedHeuristic(as_heuristic(heuristic), eps)

"""Many queries in one call: :func:`astar_many`.

Planning every agent of a MAPF instance, every start to a depot, or an evaluation loop pays the fixed
cost of one call from Python per query (checks, heuristic set-up, result objects), which on small
maps is larger than the search. :func:`astar_many` pays it once per map: on a grid-shaped graph
with a closed-form heuristic (``h_adm``, zero) every query of the map runs in one compiled call, and
the results come back as arrays with a per-query view.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from learnheur.domain import Domain, Problem, State
from learnheur.heuristics.base import as_heuristic
from learnheur.search.astar import _REL_TOL, _bounded, _engine, best_first

__all__ = ["BatchResult", "QueryResult", "astar_many"]

#: ``BatchResult.status`` values, indexed by the compiled engine's status codes.
STATUS_NAMES = ("found", "unreachable", "node_limit")


@dataclasses.dataclass(frozen=True)
class QueryResult:
    """One query of a :class:`BatchResult`: what :class:`~learnheur.search.SearchResult` says about
    the path and its cost, without the per-node maps."""

    path: list[State] | None
    cost: float
    status: str
    expanded: int
    generated: int
    reopened: int

    @property
    def found(self) -> bool:
        return self.path is not None


@dataclasses.dataclass
class BatchResult:
    """The results of :func:`astar_many`, one entry per query, in the order given.

    Attributes
    ----------
    cost
        ``float64[m]``: path cost, ``inf`` where no path was found.
    status
        ``str[m]``: ``"found"``, ``"unreachable"`` or ``"node_limit"`` (as :class:`SearchResult`).
    expanded, generated, reopened
        ``int64[m]`` counters, as :class:`SearchResult` counts them.
    time_s
        Wall-clock of the whole call.
    engine
        ``"batch"`` where every query ran in the compiled batch loop, else ``"compiled"`` or
        ``"python"`` (the single-query engine each query took; ``"mixed"`` if both).

    ``len(result)`` is the number of queries; ``result[i]`` is query ``i`` as a :class:`QueryResult`
    (its path built on access); ``result.path(i)`` its path alone.
    """

    cost: np.ndarray
    status: np.ndarray
    expanded: np.ndarray
    generated: np.ndarray
    reopened: np.ndarray
    time_s: float
    engine: str
    _paths: list = dataclasses.field(repr=False)  # per query: a list of states, or (graph, node ids), or None

    def __len__(self) -> int:
        return len(self.cost)

    @property
    def found(self) -> np.ndarray:
        """``bool[m]``: which queries found a path."""
        return self.status == "found"

    def path(self, i: int) -> list[State] | None:
        """The path of query ``i`` (start first), or ``None``."""
        p = self._paths[i]
        if isinstance(p, tuple):
            graph, nodes = p
            p = self._paths[i] = graph.states(nodes)
        return p

    def __getitem__(self, i: int) -> QueryResult:
        if not -len(self) <= i < len(self):
            raise IndexError(f"query {i} of {len(self)}")
        i %= len(self)
        return QueryResult(
            self.path(i),
            float(self.cost[i]),
            str(self.status[i]),
            int(self.expanded[i]),
            int(self.generated[i]),
            int(self.reopened[i]),
        )

    def __iter__(self):
        return (self[i] for i in range(len(self)))


def astar_many(
    domain: Domain,
    problems: Sequence[Problem],
    heuristic: Any = None,
    *,
    direction: str = "forward",
    weight: float = 1.0,
    max_expansions: int | None = None,
    reopen: bool = True,
    engine: str = "auto",
    eps: float | None = None,
) -> BatchResult:
    """A* for many queries: the result of ``astar(domain, p, ...)`` for every ``p`` of ``problems``.

    Every argument means what it means for :func:`~learnheur.search.astar` and applies to every
    query; every query gets the answer ``astar`` gives it (path, cost, status and counters are
    identical; the test suite checks it). Queries on one map (problems made with
    ``with_endpoints``, or otherwise sharing the domain's cached graph) with a closed-form heuristic
    (the domain's ``h_adm`` or zero) on a grid-shaped graph run in one compiled call, which saves the
    per-call cost of Python; any other query runs through ``astar`` one by one.

    Raises :class:`ValueError` naming the query for a blocked or out-of-range start or goal.

    Examples
    --------
    >>> import numpy as np, learnheur
    >>> grid = learnheur.make("GridWorld-v0")
    >>> base = grid.problem(np.zeros((8, 8), bool), (0, 0), (7, 7))
    >>> batch = learnheur.astar_many(grid, [base.with_endpoints((0, 0), g) for g in [(7, 7), (0, 5)]])
    >>> batch.cost.tolist(), batch.status.tolist(), batch[1].path[-1]
    ([14.0, 5.0], ['found', 'found'], (0, 5))
    """
    t0 = time.perf_counter()
    problems = list(problems)
    for i, p in enumerate(problems):
        try:
            domain.validate_state(p, p.start, role="start")
            domain.validate_state(p, p.goal, role="goal")
        except ValueError as err:
            raise ValueError(f"query {i}: {err}") from None
    h = as_heuristic(_bounded(heuristic, eps))
    m = len(problems)
    cost = np.full(m, math.inf)
    status = np.empty(m, dtype="<U11")
    counts = np.zeros((m, 3), dtype=np.int64)
    paths: list = [None] * m
    engines: set[str] = set()
    rest = list(range(m))
    if engine != "python" and m:
        rest = _batched(domain, problems, h, direction, weight, max_expansions, reopen, cost, status, counts, paths)
        if len(rest) < m:
            engines.add("batch")
    for i in rest:
        r = best_first(
            domain,
            problems[i],
            h,
            direction=direction,
            weight=weight,
            max_expansions=max_expansions,
            reopen=reopen,
            engine=engine,
        )
        cost[i], status[i], paths[i] = r.cost, r.status, r.path
        counts[i] = (r.expanded, r.generated, r.reopened)
        engines.add(r.engine)
    label = engines.pop() if len(engines) == 1 else ("mixed" if engines else "batch")
    return BatchResult(
        cost=cost,
        status=status,
        expanded=counts[:, 0].copy(),
        generated=counts[:, 1].copy(),
        reopened=counts[:, 2].copy(),
        time_s=time.perf_counter() - t0,
        engine=label,
        _paths=paths,
    )


def _batched(domain, problems, h, direction, weight, max_expansions, reopen, cost, status, counts, paths):
    """Run what the compiled batch loop can (grouped by graph); return the indices left over."""
    compiled = _engine()
    if not compiled.available() or direction not in ("forward", "backward"):
        return list(range(len(problems)))
    if not (weight >= 1.0 and math.isfinite(weight)):
        return list(range(len(problems)))  # best_first raises the clear error
    groups: dict[int, tuple[Any, list]] = {}
    rest = []
    for i, p in enumerate(problems):
        graph = domain.array_graph(p, direction=direction)
        if graph is None or graph.lattice is None:
            rest.append(i)
            continue
        form = h.array_form(domain, p, graph, direction=direction)
        if form is None or form.kind not in (compiled.ZERO, compiled.OCTILE):
            rest.append(i)
            continue
        groups.setdefault(id(graph), (graph, []))[1].append((i, form))
    limit = math.inf if max_expansions is None else float(max_expansions)
    names = np.array(STATUS_NAMES)
    for graph, members in groups.values():
        by_kind: dict[tuple, list] = {}
        for i, form in members:
            by_kind.setdefault((form.kind, float(form.k)), []).append((i, form))
        for (kind, k), group in by_kind.items():
            idx = np.array([i for i, _ in group], dtype=np.int64)
            ends = [
                (problems[i].start, problems[i].goal) if direction == "forward" else (problems[i].goal, problems[i].start)
                for i in idx.tolist()
            ]
            roots = np.array([graph.node_of(a) for a, _ in ends], dtype=np.int64)
            goals = np.array([graph.node_of(b) for _, b in ends], dtype=np.int64)
            targets = np.array([form.target for _, form in group], dtype=np.float64).reshape(-1, 2)
            st, cnt, cst, ptr, nodes = compiled.lattice.batch(
                graph, kind, k, targets, roots, goals, weight=weight, limit=limit, reopen=reopen, rel_tol=_REL_TOL
            )
            cost[idx] = cst
            status[idx] = names[np.minimum(st, 2)]
            counts[idx] = cnt
            for j, i in enumerate(idx.tolist()):
                if st[j] == compiled.FOUND:
                    seg = nodes[ptr[j] : ptr[j + 1]]
                    paths[i] = (graph, seg if direction == "forward" else seg[::-1])
    return rest


"""Many queries in one call: :func:`astar_many`.

Planning every agent of a MAPF instance, every start to a depot, or an evaluation loop pays the fixed
cost of one call from Python per query (checks, heuristic set-up, result objects), which on small
maps is larger than the search. :func:`astar_many` pays it once per map: on a grid-shaped graph
with a closed-form heuristic (``h_adm``, zero) every query of the map runs in one compiled call, and
the results come back as arrays with a per-query view.
"""

from __future__ import annotations

import array
import dataclasses
import itertools
import math
import operator
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from learnheur.domain import Domain, Problem, Queries, State
from learnheur.heuristics.base import AdmissibleHeuristic, ZeroHeuristic, as_heuristic
from learnheur.search.astar import _REL_TOL, _bounded, _engine, best_first, check_search_arguments

__all__ = ["BatchResult", "QueryResult", "astar_many"]

#: ``BatchResult.status`` values, indexed by the compiled engine's status codes.
STATUS_NAMES = ("found", "unreachable", "node_limit")
_STATUS = np.array(STATUS_NAMES)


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
    _paths: list = dataclasses.field(repr=False)  # per query: a list of states, or None
    #: Per batch call: ``(graph, path nodes, path offsets, forward)``; ``_where[i] = (call, j)`` names
    #: query ``i``'s path there (``-1``: ``_paths[i]`` holds it), built into states on first read;
    #: ``_where is None`` with one call: query ``i`` is that call's entry ``i``.
    _groups: list = dataclasses.field(default_factory=list, repr=False)
    _where: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.cost)

    @property
    def found(self) -> np.ndarray:
        """``bool[m]``: which queries found a path."""
        return self.status == "found"

    def path(self, i: int) -> list[State] | None:
        """The path of query ``i`` (start first), or ``None``."""
        p = self._paths[i]
        if p is not None or not self._groups:
            return p
        if self._where is None:  # one batch call ran every query: query i is its entry i
            if self.status[i] != "found":
                return None
            call, j = 0, i
        else:
            if self._where[i, 0] < 0:
                return None
            call, j = self._where[i].tolist()
            self._where[i, 0] = -1
        graph, nodes, ptr, forward = self._groups[call]
        seg = nodes[ptr[j] : ptr[j + 1]]
        p = self._paths[i] = graph.states(seg if forward else seg[::-1])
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
    threads: int = 1,
) -> BatchResult:
    """A* for many queries: the result of ``astar(domain, p, ...)`` for every ``p`` of ``problems``.

    Every argument means what it means for :func:`~learnheur.search.astar` and applies to every
    query; every query gets the answer ``astar`` gives it (path, cost, status and counters are
    identical; the test suite checks it). Queries on one map (problems made with
    ``with_endpoints``, or otherwise sharing the domain's cached graph) with a closed-form heuristic
    (the domain's ``h_adm`` or zero) on a grid-shaped graph run in one compiled call, which saves the
    per-call cost of Python; any other query runs through ``astar`` one by one. ``problems`` given
    as :class:`~learnheur.Queries` (``base.queries(starts, goals)``: one scenario, its starts and
    goals as integer arrays) skip the per-query Python that remains, about 0.45 us a query.

    ``threads`` (an int, or -1 for every core) splits each map's compiled call over that many
    threads, at most one a core; the compiled loops release the GIL, so on n free cores a batch
    of long searches takes about 1/n of the time (on a batch that takes about a millisecond, waking
    the threads costs about as much as it saves). Each thread keeps a workspace of the map's size
    with the graph. The answers do not depend on it; queries that run one by one ignore it.

    Raises :class:`ValueError` naming the query for a blocked or out-of-range start or goal, and for
    a ``threads`` that is neither a positive int nor -1.

    Examples
    --------
    >>> import numpy as np, learnheur
    >>> grid = learnheur.make("GridWorld-v0")
    >>> base = grid.problem(np.zeros((8, 8), bool), (0, 0), (7, 7))
    >>> batch = learnheur.astar_many(grid, [base.with_endpoints((0, 0), g) for g in [(7, 7), (0, 5)]])
    >>> batch.cost.tolist(), batch.status.tolist(), batch[1].path[-1]
    ([14.0, 5.0], ['found', 'found'], (0, 5))
    >>> learnheur.astar_many(grid, base.queries([[0, 0], [0, 0]], [[7, 7], [0, 5]])).cost.tolist()
    [14.0, 5.0]
    """
    t0 = time.perf_counter()
    if not isinstance(problems, Queries):
        problems = list(problems)
    check_search_arguments(direction, weight, 1.0, max_expansions, engine)
    threads = _threads(threads)
    h = as_heuristic(_bounded(heuristic, eps))
    m = len(problems)
    compiled = _engine()
    ran = []  # (indices, the batch call's arrays or None) per map
    if engine != "python" and m and compiled.available():
        ran = [
            (idx, _run_group(domain, problems, idx, h, direction, weight, max_expansions, reopen, threads))
            for idx in _by_map(problems)
        ]
    if len(ran) == 1 and ran[0][1] is not None:  # one map: its compiled call's arrays are the result
        st, cnt, cst, group = ran[0][1]
        return BatchResult(
            cost=cst,
            status=_STATUS[np.minimum(st, 2)],
            expanded=cnt[:, 0].copy(),
            generated=cnt[:, 1].copy(),
            reopened=cnt[:, 2].copy(),
            time_s=time.perf_counter() - t0,
            engine="batch",
            _paths=[None] * m,
            _groups=[group],
            _where=None,
        )
    out = {
        "cost": np.full(m, math.inf),
        "status": np.empty(m, dtype="<U11"),
        "counts": np.zeros((m, 3), dtype=np.int64),
        "paths": [None] * m,
        "groups": [],
        "where": np.full((m, 2), -1, dtype=np.int64),
    }
    engines: set[str] = set()
    rest = [] if ran else list(range(m))
    for idx, batch in ran:
        if batch is None:
            rest.extend(idx)
            continue
        engines.add("batch")
        st, cnt, cst, group = batch
        where = np.asarray(idx, dtype=np.int64)
        out["cost"][where] = cst
        out["status"][where] = _STATUS[np.minimum(st, 2)]
        out["counts"][where] = cnt
        found = np.flatnonzero(st == compiled.FOUND)
        at = out["where"]
        at[where[found], 0] = len(out["groups"])
        at[where[found], 1] = found
        out["groups"].append(group)
    rest.sort()
    for i in rest:
        try:  # best_first checks the query's start and goal; its error is named after the query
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
        except ValueError as err:
            raise ValueError(f"query {i}: {err}") from None
        out["cost"][i], out["status"][i], out["paths"][i] = r.cost, r.status, r.path
        out["counts"][i] = (r.expanded, r.generated, r.reopened)
        engines.add(r.engine)
    label = engines.pop() if len(engines) == 1 else ("mixed" if engines else "batch")
    counts = out["counts"]
    return BatchResult(
        cost=out["cost"],
        status=out["status"],
        expanded=counts[:, 0].copy(),
        generated=counts[:, 1].copy(),
        reopened=counts[:, 2].copy(),
        time_s=time.perf_counter() - t0,
        engine=label,
        _paths=out["paths"],
        _groups=out["groups"],
        _where=out["where"],
    )


def _by_map(problems: list[Problem] | Queries) -> list:
    """The queries grouped by map, as lists of indices (a ``range`` when all share one): problems
    sharing a cache share the domain's graph."""
    if isinstance(problems, Queries):
        return [range(len(problems))]
    first = problems[0].cache
    for p in problems:  # a plain loop: half the time of all() over a generator
        if p.cache is not first:
            break
    else:
        return [range(len(problems))]
    groups: dict[int, list[int]] = {}
    for i, p in enumerate(problems):
        groups.setdefault(id(p.cache), []).append(i)
    return list(groups.values())


def _threads(threads) -> int:
    """``threads`` as a count of threads (-1: every core); ValueError otherwise."""
    whole = isinstance(threads, (int, np.integer)) and not isinstance(threads, (bool, np.bool_))
    if not whole or not (threads >= 1 or threads == -1):
        raise ValueError(f"threads must be a positive int or -1 (every core), got {threads!r}")
    return int(threads) if threads != -1 else _cores()


def _cores() -> int:
    from learnheur.search.lattice import CORES

    return CORES


def _run_group(domain, problems, idx, h, direction, weight, max_expansions, reopen, threads):
    """Run the queries ``idx`` (one map) in one compiled batch call: ``(status, counts, cost, (graph,
    path nodes, path offsets, forward))``, in the order of ``idx``; ``None`` when this group cannot (no
    lattice graph, no closed-form heuristic, no vectorised state check)."""
    compiled = _engine()
    arrays = isinstance(problems, Queries)  # one scenario, its endpoints as arrays already
    rep = problems.base if arrays else problems[idx[0]]
    graph = domain.array_graph(rep, direction=direction)
    if graph is None or graph.lattice is None or graph.nodes_of is None:
        return None
    group = problems if len(idx) == len(problems) else [problems[i] for i in idx]
    n = len(group)
    if arrays:
        rows = np.concatenate([problems.starts, problems.goals])
    else:
        states = list(map(_START, group))
        states += map(_GOAL, group)
        rows = _as_rows(states)
    if rows is None:
        return None  # states that are not rows of integers: the per-query path checks them
    starts, goals = rows[:n], rows[n:]
    ends = graph.nodes_of(rows)
    start_nodes, goal_nodes = ends[:n], ends[n:]
    if ends.min(initial=0) < 0:  # say now what is wrong with the first bad query, before any search runs
        bad = np.flatnonzero((start_nodes < 0) | (goal_nodes < 0))
        i = idx[int(bad[0])]
        p = problems[i]
        try:
            domain.validate_state(p, p.start, role="start")
            domain.validate_state(p, p.goal, role="goal")
        except ValueError as err:
            raise ValueError(f"query {i}: {err}") from None
        return None
    forward = direction == "forward"
    form = _closed_form(
        domain,
        h,
        group,
        graph,
        goals if forward else starts,
        direction,
        goal_nodes if forward else start_nodes,
    )
    if form is None:
        return None
    kind, k, xy, table = form
    limit = math.inf if max_expansions is None else float(max_expansions)
    st, cnt, cst, ptr, nodes = compiled.lattice.batch(
        graph,
        kind,
        k,
        xy if xy is not None else np.zeros((len(group), 2)),
        start_nodes if forward else goal_nodes,
        goal_nodes if forward else start_nodes,
        weight=weight,
        limit=limit,
        reopen=reopen,
        rel_tol=_REL_TOL,
        threads=threads,
        table=table,
    )
    return st, cnt, cst, (graph, nodes, ptr, forward)


_START = operator.attrgetter("start")
_GOAL = operator.attrgetter("goal")


def _as_rows(states):
    """States as an ``(m, d)`` integer array, or ``None`` if they are not all rows of integers."""
    if states and type(states[0]) is tuple and len(set(map(len, states))) == 1:
        # the common case, tuples of integers of one length, without numpy's type inference: an
        # int64 buffer takes any integer (a float raises TypeError, a big one OverflowError), 2.6x
        # faster than np.array on the list
        try:
            flat = array.array("q", list(itertools.chain.from_iterable(states)))
        except (TypeError, OverflowError):
            pass
        else:
            return np.frombuffer(flat, dtype=np.int64).reshape(len(states), -1)
    try:
        a = np.asarray(states)
    except (ValueError, TypeError):
        return None
    if a.ndim != 2 or a.dtype.kind not in "iu":
        return None
    return a.astype(np.int64, copy=False)


def _landmark_form(forms, target_nodes):
    """``(LANDMARK, k, xy, table)`` when every form is a ``LANDMARK`` one over one landmark table with
    its query's own target node (a landmark heuristic on a grid), else ``None``."""
    compiled = _engine()
    first = forms[0]
    if first is None or first.kind != compiled.LANDMARK:
        return None
    table, k = first.table, float(first.k)
    for f, t in zip(forms, target_nodes.tolist()):
        if f is None or f.kind != compiled.LANDMARK or f.table is not table or f.k != k or f.node != t:
            return None
    return compiled.LANDMARK, k, np.array([f.target for f in forms], dtype=np.float64), table


def _closed_form(domain, h, group, graph, targets, direction, target_nodes):
    """``(kind, k, xy, table)`` of ``h`` for every query of the group, what the batch loop evaluates
    itself: one closed form (zero, or a lattice metric such as Manhattan or octile; ``table`` is
    ``None``), or one landmark bound (``LANDMARK`` over its landmark ``table``); else ``None``."""
    compiled = _engine()
    cls = type(h)
    if isinstance(h, AdmissibleHeuristic) and cls.array_form is AdmissibleHeuristic.array_form:
        closed = domain.lower_bound_batch(group[0], targets, direction=direction)
    elif isinstance(h, ZeroHeuristic) and cls.array_form is ZeroHeuristic.array_form:
        closed = compiled.ZERO, 0.0, None
    else:
        forms = [h.array_form(domain, p, graph, direction=direction) for p in group]
        closed = compiled.closed_form(forms)
        if closed is None:
            return _landmark_form(forms, target_nodes)
    return None if closed is None else (*closed, None)

"""Landmark (differential) heuristics: exact distances to a few states of the map, and the triangle
inequality.

The strongest admissible bound a practitioner builds for a fixed map without learning (Goldberg and
Harrelson's ALT, Sturtevant et al.'s differential heuristics): pick ``k`` landmark states once per map,
store the exact cost from and to each of them (``k`` exhaustive searches), and bound the cost from
``v`` to ``g`` below by

* ``d(v, L) - d(g, L)``, since ``d(v, L) <= d(v, g) + d(g, L)``, and
* ``d(L, g) - d(L, v)``, since ``d(L, g) <= d(L, v) + d(v, g)``,

for every landmark ``L``. On a reversible domain (``DomainSpecs.reversible``: a grid) both are
``|D_L(v) - D_L(g)|`` and one search per landmark serves. The bound sees walls, dead ends and
corridors that ``h_adm`` does not; it costs memory (``k`` values per state) and a per-map
preprocessing instead of training, and it is per map: a new map needs new searches.
"""

from __future__ import annotations

import heapq
import math
import threading

import numpy as np

from learnheur._cache import per_goal
from learnheur.domain import Domain, Problem, State
from learnheur.heuristics.base import AdmissibleHeuristic, BatchFn, Heuristic, _check_direction, with_scalar

__all__ = ["DifferentialHeuristic", "LandmarkTables"]


class LandmarkTables:
    """One map's landmarks and their exact distances, over the nodes of the domain's forward
    :class:`~learnheur.search.compiled.ArrayGraph`.

    ``to_[v, i]`` is the least cost from node ``v`` to landmark ``i``, ``from_[v, i]`` from the
    landmark to ``v`` (node-major: one pass per goal reads each node's row once) (the same array on a reversible domain); ``inf`` where there is no path.
    ``seconds`` is what the searches took.
    """

    def __init__(self, graph, landmarks: np.ndarray, to_: np.ndarray, from_: np.ndarray, seconds: float):
        self.graph = graph
        self.landmarks = landmarks
        self.to_ = to_
        self.from_ = from_
        self.seconds = seconds
        from learnheur.search import compiled

        #: the distances packed for the compiled loops, of which ``to_`` and ``from_`` are views
        if to_ is from_:
            self.packed = compiled.landmark_table(to_)
            self.to_ = self.from_ = compiled.landmark_rows(self.packed)
        else:  # directed: both tables in one array (``compiled.directed_landmark_table``)
            self.packed = compiled.directed_landmark_table(to_, from_)
            self.to_, self.from_ = compiled.directed_landmark_rows(self.packed)

    @property
    def reversible(self) -> bool:
        return self.to_ is self.from_

    @property
    def nbytes(self) -> int:
        return int(self.packed.nbytes)

    def bound(self, target: int, direction: str, lower: np.ndarray) -> np.ndarray:
        """``max(lower, the landmark bound)`` for every node, to ``target`` (forward) or from it
        (backward), as a new array; ``inf`` where a node provably cannot reach ``target`` (or be
        reached from it)."""
        from learnheur.search.compiled import landmark_bound

        out = np.array(lower, dtype=np.float64)  # a copy: the caller's array is left alone
        return landmark_bound(self.to_, self.from_, target, direction == "forward", out)


class DifferentialHeuristic(Heuristic):
    """``max(h_adm, max over k landmarks of the triangle-inequality bounds)``, per map.

    Guarantee
    ---------
    **Admissible** and **consistent**: each landmark's two terms never exceed the exact cost (the
    triangle inequality of exact distances) and change along an edge by at most its cost (the same
    inequality once more), and a maximum of admissible, consistent bounds with the domain's ``h_adm``
    (or ``lower``, if it is consistent) is both. A* with it is therefore optimal and closes every node once, and it can serve as the
    lower bound of :class:`~learnheur.heuristics.BoundedHeuristic` (``clip(h, this, eps * this)``),
    :class:`~learnheur.heuristics.WeightedHeuristic` and
    :class:`~learnheur.heuristics.Safeguarded` (``bound=``). A node that provably cannot reach the goal
    (a landmark the goal reaches is out of its reach) gets ``inf``; consistency is claimed for the nodes
    that can reach the goal. The distances are sums of the graph's float costs, so with costs that are
    not whole numbers the bound may exceed the exact cost by float rounding (about ``1e-15`` relative).

    Cost
    ----
    The first query of a map runs ``k + 1`` exhaustive searches (``2k + 1`` on a domain that is not
    reversible) on the domain's :meth:`~learnheur.domain.Domain.array_graph` and keeps ``k`` (or
    ``2k``) values per node: 32 landmarks on a 512x512 grid take about 50 MB (float64). The tables are
    cached in the problem's cache, which problems made with ``with_endpoints`` share, and
    :meth:`prepare` builds them up front. On a grid the compiled engine then computes the bound where
    it generates a node (``k`` subtractions); elsewhere each goal costs one pass over the tables
    (cached for the latest goals).

    Parameters
    ----------
    landmarks
        How many landmarks (``k >= 1``).
    seed
        Draws the state the first landmark is farthest from.
    lower
        An admissible bound to take the maximum with instead of ``h_adm``: on
        ``DoubleIntegrator-v0`` its ``ObstacleAwareBound``, say. The result is consistent when
        ``lower`` is.

    Landmarks are placed farthest-first: the first is the state farthest from a random one, each next
    one the state farthest from those chosen: on a reversible domain within the largest connected
    component, on a directed one within the states that reach and are reached from the random state
    (the largest such set of up to 8 draws). Elsewhere the bound is ``h_adm``.

    Examples
    --------
    >>> import numpy as np, learnheur
    >>> from learnheur.heuristics import DifferentialHeuristic
    >>> grid = learnheur.make("GridWorld-v0")
    >>> p = grid.sample_problem(np.random.default_rng(0))
    >>> dh = DifferentialHeuristic(landmarks=8)
    >>> learnheur.astar(grid, p, dh).cost == learnheur.astar(grid, p).cost
    True
    """

    admissible = True

    def __init__(self, landmarks: int = 16, *, seed: int = 0, lower: Heuristic | None = None):
        if isinstance(landmarks, bool) or not isinstance(landmarks, (int, np.integer)) or landmarks < 1:
            raise ValueError(f"landmarks must be a whole number >= 1, got {landmarks!r}")
        if lower is not None and not (isinstance(lower, Heuristic) and lower.admissible):
            raise ValueError(f"lower must be an admissible learnheur Heuristic, got {lower!r}")
        self.k = int(landmarks)
        self.seed = int(seed)
        self.lower = lower
        self.name = f"differential-{self.k}" + (
            "" if lower is None else f"+{getattr(lower, 'name', 'bound')}"
        )
        self._lower = lower if lower is not None else AdmissibleHeuristic()
        self._owner = ("learnheur.landmarks", self.k, self.seed, None if lower is None else repr(lower))
        self._lock = threading.Lock()

    @property
    def consistent(self) -> bool:  # type: ignore[override]
        """Consistent when its lower bound is (``h_adm`` where the domain says so)."""
        return self.lower is None or bool(self.lower.consistent)

    def __repr__(self) -> str:
        extra = "" if self.lower is None else f", lower={self.lower!r}"
        return f"DifferentialHeuristic(landmarks={self.k}, seed={self.seed}{extra})"

    # ------------------------------------------------------------------ per map
    def prepare(self, domain: Domain, problem: Problem) -> LandmarkTables:
        """The map's landmarks and distance tables (made now if this map has none yet)."""
        key = domain.cache_key(f"learnheur.landmarks.{self.k}.{self.seed}")  # the graph is the domain's
        made = problem.cache.get(key)
        if made is not None:
            return made
        with self._lock:
            made = problem.cache.get(key)
            if made is None:
                made = problem.cache[key] = _build(domain, problem, self.k, self.seed)
        return made

    def landmark_states(self, domain: Domain, problem: Problem) -> list[State]:
        """The landmarks of ``problem``'s map, as states."""
        t = self.prepare(domain, problem)
        return t.graph.states(t.landmarks)

    def table(
        self, domain: Domain, problem: Problem, target: State, direction: str = "forward"
    ) -> np.ndarray:
        """The heuristic over every node of the forward graph, to ``target`` (or from it, backward)."""
        _check_direction(direction)
        t = self.prepare(domain, problem)
        slot = per_goal(problem.cache, (self._owner, domain.cache_key("")), (direction, domain.key(target)))
        made = slot.get("table")
        if made is None:
            node = t.graph.node_of(target)
            if node is None or node < 0:
                raise ValueError(f"{target!r} is not a state of this map's graph")
            lower = self._lower_values(domain, problem, target, direction, t.graph)
            made = slot["table"] = t.bound(int(node), direction, lower)
        return made

    def _lower_values(self, domain, problem, target, direction, graph) -> np.ndarray:
        """``lower`` (else ``h_adm``) to ``target`` (forward) or from it (backward) at every node."""
        q = problem
        if target != (problem.goal if direction == "forward" else problem.start):
            q = (
                problem.with_endpoints(problem.start, target)
                if direction == "forward"
                else (problem.with_endpoints(target, problem.goal))
            )
        form = self._lower.array_form(domain, q, graph, direction=direction)
        if form is not None:
            return form.values(graph.coords)
        states = graph.states(np.arange(len(graph.indptr) - 1))  # no array form: per state
        return np.asarray(self._lower.bind(domain, q, direction=direction)(states), dtype=np.float64)

    # ------------------------------------------------------------------ the Heuristic protocol
    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        target = problem.goal if direction == "forward" else problem.start
        table = self.table(domain, problem, target, direction)
        node_of = self.prepare(domain, problem).graph.node_of
        lower = self._lower.bind(domain, problem, direction=direction)
        scalar = getattr(lower, "scalar", None)

        def one(s: State) -> float:
            v = node_of(s)
            if v is None or v < 0:  # not a node of the map's graph: h_adm alone
                return scalar(s) if scalar is not None else lower([s])[0]
            return float(table[v])

        return with_scalar(lambda states: [one(s) for s in states], one)

    def array_form(self, domain, problem, graph, *, direction="forward"):
        """The compiled loops compute the bound where they generate a node: on a reversible domain
        whose ``h_adm`` is a closed form (grids) ``LANDMARK`` (``k`` subtractions a node, nothing per
        goal), on a directed one over a base table (``h_adm``'s or ``lower``'s, a field layout's
        included) ``LANDMARK_DIRECTED`` (``2k``); else a table over every node per goal (one pass,
        cached)."""
        from learnheur.search import compiled

        t = self.prepare(domain, problem)
        if graph is not t.graph and not _same_nodes(graph, t.graph):
            return None  # another node numbering: the per-state path serves
        target = problem.goal if direction == "forward" else problem.start
        node = t.graph.node_of(target)
        if compiled.available() and node is not None and node >= 0:
            lo = self._lower.array_form(domain, problem, graph, direction=direction)
            if t.reversible and self.lower is None and lo is not None and lo.kind == compiled.OCTILE:
                return compiled.ArrayHeuristic(
                    compiled.LANDMARK, k=lo.k, target=lo.target, table=t.packed, node=int(node)
                )
            if not t.reversible and lo is not None and lo.kind in (compiled.TABLE, compiled.INDEXED):
                # the base as it is (a field layout's table stays one), the landmarks read per node
                return compiled.ArrayHeuristic(
                    compiled.LANDMARK_DIRECTED,
                    k=1.0 if direction == "forward" else -1.0,
                    table=lo.table,
                    index=lo.index,
                    lm=t.packed,
                    node=int(node),
                )
        return compiled.ArrayHeuristic(compiled.TABLE, table=self.table(domain, problem, target, direction))


def _same_nodes(a, b) -> bool:
    """Whether two array graphs number the same states alike (a domain's forward and backward graph)."""
    key = "_same_nodes_as"
    if a.__dict__.get(key) is b:
        return True
    same = len(a.indptr) == len(b.indptr) and np.array_equal(a.coords, b.coords)
    if same:
        a.__dict__[key] = b
    return same


def _build(domain: Domain, problem: Problem, k: int, seed: int) -> LandmarkTables:
    import time

    t0 = time.perf_counter()
    graph = domain.array_graph(problem, direction="forward")
    if graph is None:
        raise ValueError(
            f"{domain.id} has no array_graph(): a DifferentialHeuristic needs the map as arrays to search it exhaustively"
        )
    n = len(graph.indptr) - 1
    if n == 0:
        raise ValueError("the map has no states: no landmark can be placed")
    reversible = bool(getattr(domain.specs, "reversible", False))
    transposed = None if reversible else _transpose(graph)
    costs = np.asarray(graph.costs, dtype=np.float64)
    # a directed graph's two tables: float32 where whole-number costs keep the distances exact (up to
    # 2**24), half the memory; a reversible graph's table is packed as float64 for the loops
    exact32 = bool(np.all(costs == np.round(costs))) and float(costs.max(initial=0)) * n < 2**24
    dtype = np.float32 if exact32 and not reversible else np.float64

    rng = np.random.default_rng(seed)
    pool = np.arange(n)
    if reversible:
        from learnheur.search import compiled

        labels = compiled.components(graph) if compiled.available() else _components(graph)
        pool = np.flatnonzero(labels == np.bincount(labels).argmax())
    seed_state = int(rng.choice(pool))
    if reversible:
        first = _distances(graph, seed_state)
        allowed = np.isfinite(first)
    else:  # (its first draw is left unsearched, so placements stay those of earlier versions)
        # a directed graph: landmarks only where the random state both reaches and is reached from
        # (its strongly connected part), the largest of up to 8 draws; a state reachable only at the
        # end of a long trajectory would otherwise be "farthest" and see little of the map
        best = None
        for _ in range(8):
            r = int(rng.choice(pool))
            d_from, d_to = _distances(graph, r), _distances(transposed, r)
            both = np.isfinite(d_from) & np.isfinite(d_to)
            if best is None or both.sum() > best[1].sum():
                best = (d_from, both)
            if both.mean() > 0.5:
                break
        first, allowed = best
    chosen: list[int] = []
    to_rows: list[np.ndarray] = []
    from_rows: list[np.ndarray] = []
    nearest = first  # distance from the chosen set (the random state before any is chosen)
    for _ in range(k):
        score = np.where(allowed & np.isfinite(nearest), nearest, -1.0)
        score[chosen] = -1.0
        best = int(score.argmax())
        if score[best] < 0:
            break  # fewer reachable states than landmarks
        chosen.append(best)
        d_from = _distances(graph, best)
        from_rows.append(d_from.astype(dtype))
        to_rows.append(from_rows[-1] if reversible else _distances(transposed, best).astype(dtype))
        nearest = np.fmin(nearest, d_from) if len(chosen) > 1 else d_from
    from_ = np.ascontiguousarray(np.stack(from_rows, axis=1))
    to_ = from_ if reversible else np.ascontiguousarray(np.stack(to_rows, axis=1))
    return LandmarkTables(graph, np.asarray(chosen, dtype=np.int64), to_, from_, time.perf_counter() - t0)


def _transpose(graph):
    """The graph with every transition reversed (predecessors as arrays), the same node numbering."""
    from learnheur.search.compiled import ArrayGraph

    n = len(graph.indptr) - 1
    indptr = np.asarray(graph.indptr, dtype=np.int64)
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    order = np.argsort(graph.indices, kind="stable")
    t_indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(graph.indices, minlength=n), out=t_indptr[1:])
    return ArrayGraph(
        t_indptr,
        rows[order].astype(graph.indices.dtype, copy=False),
        np.asarray(graph.costs)[order],
        graph.coords,
        graph.node_of,
        graph.state_of,
    )


def _distances(graph, source: int) -> np.ndarray:
    """Exact least costs from ``source`` to every node along the graph's transitions (``inf``: none)."""
    from learnheur.search import compiled

    if compiled.available():
        out = compiled.run(
            graph,
            compiled.ArrayHeuristic(compiled.ZERO),
            source,
            source,
            weight=1.0,
            prolong=math.inf,
            max_expansions=None,
            reopen=False,
            rel_tol=1e-9,
        )
        return out.full_g()
    dist = np.full(len(graph.indptr) - 1, np.inf)  # numba absent: Dijkstra in Python
    dist[source] = 0.0
    heap = [(0.0, source)]
    indptr, indices, costs = graph.indptr, graph.indices, graph.costs
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for e in range(indptr[u], indptr[u + 1]):
            v, nd = int(indices[e]), d + float(costs[e])
            if nd < dist[v]:
                dist[v] = nd
                heapq.heappush(heap, (nd, v))
    return dist


def _components(graph) -> np.ndarray:
    """Component labels of a symmetric graph, without numba."""
    n = len(graph.indptr) - 1
    labels = np.full(n, -1, dtype=np.int64)
    for s in range(n):
        if labels[s] >= 0:
            continue
        labels[s] = s
        stack = [s]
        while stack:
            u = stack.pop()
            for v in graph.indices[graph.indptr[u] : graph.indptr[u + 1]].tolist():
                if labels[v] < 0:
                    labels[v] = s
                    stack.append(v)
    return labels

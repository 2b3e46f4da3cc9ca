"""Explorers: searches whose by-product is a set of labelled states (training examples).

Each explorer turns one :class:`~learnheur.domain.Problem` into samples ``(state, cost_to_go, exact)``
where ``cost_to_go`` is the cost from ``state`` to ``problem.goal``. All of them run the one engine,
:func:`learnheur.search.best_first`, *backwards* from the goal, so the ``g`` of every node reached is a
cost-to-go and no path has to be reconstructed.

==================  ================================================  ========================
explorer            what it keeps                                     the paper's name
==================  ================================================  ========================
BackwardPHS         CLOSED and OPEN of a prolonged backward A*        D_PHS (Algorithm 1)
OptimalPath         the nodes of one optimal path                     D_VAN
BackwardDijkstra    the whole space that can reach the goal           exhaustive baseline
==================  ================================================  ========================
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from learnheur.domain import Domain, Problem, State
from learnheur.heuristics.base import AdmissibleHeuristic, ZeroHeuristic
from learnheur.search.astar import SearchResult, best_first

__all__ = [
    "EXPLORERS",
    "BackwardDijkstra",
    "BackwardPHS",
    "Exploration",
    "Explorer",
    "OptimalPath",
    "DEFAULT_K_EXPL",
    "Sample",
    "from_search",
    "make_explorer",
]


@dataclasses.dataclass(frozen=True)
class Sample:
    """One training example: a state and its cost-to-go to the problem's goal.

    ``exact`` is ``True`` when ``cost_to_go`` is the optimal cost; ``False`` when it is only an upper
    bound (a node still on OPEN, whose best path may not have been found yet).
    """

    state: State
    cost_to_go: float
    exact: bool


class Exploration(Sequence[Sample]):
    """The samples one explorer drew from one problem, as a sequence of :class:`Sample`.

    The columns are also available as ``states`` (list), ``cost_to_go`` (float64 array) and ``exact``
    (bool array), which is what datasets store.
    """

    def __init__(
        self,
        problem: Problem,
        states: list[State],
        cost_to_go: np.ndarray,
        exact: np.ndarray,
        search: SearchResult | None,
    ):
        self.problem = problem
        self.states = states
        self.cost_to_go = np.asarray(cost_to_go, dtype=np.float64)
        self.exact = np.asarray(exact, dtype=bool)
        self.search = search

    def __len__(self) -> int:
        return len(self.states)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return Sample(self.states[i], float(self.cost_to_go[i]), bool(self.exact[i]))

    def __iter__(self) -> Iterator[Sample]:
        for s, c, e in zip(self.states, self.cost_to_go.tolist(), self.exact.tolist()):
            yield Sample(s, c, e)

    @property
    def reached_start(self) -> bool:
        """Whether the backward search reached ``problem.start``."""
        return self.search is not None and self.search.closed_at_target is not None

    def __repr__(self) -> str:
        return f"Exploration({len(self)} samples, {int(self.exact.sum())} exact)"


class Explorer:
    """Base class: ``__init__`` stores configuration, :meth:`explore` does the work."""

    #: Short name used by the CLI and recorded in dataset manifests.
    name: str = ""

    def explore(self, domain: Domain, problem: Problem) -> Exploration:
        raise NotImplementedError

    def params(self) -> dict[str, Any]:
        """JSON-serialisable configuration (recorded in dataset manifests)."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self.params() == other.params()  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self).__name__, tuple(sorted(self.params().items()))))


def from_search(
    problem: Problem, search: SearchResult, *, exact_closed: bool, include_open: bool
) -> Exploration:
    """The samples of a finished backward search: every CLOSED node (in closing order) with its ``g``,
    marked exact when ``exact_closed``, then with ``include_open`` every OPEN node (an upper bound).
    The explorers are this applied to one search each; a custom search loop can use it the same way."""
    if search.arrays is not None:  # compiled engine: read the per-node arrays directly
        a = search.arrays
        nodes = a["closed_order"]()
        n_closed = len(nodes)
        if include_open:
            reached = a["reached_nodes"]
            nodes = np.concatenate([nodes, reached[~a["closed"][reached]]])
        state_of = a["graph"].state_of
        exact = np.zeros(len(nodes), dtype=bool)
        exact[:n_closed] = exact_closed
        return Exploration(problem, [state_of(v) for v in nodes.tolist()], a["g"][nodes], exact, search)
    closed = list(search.closed)
    keys = closed + (search.open_keys if include_open else [])
    states = [search.states[k] for k in keys]
    g = search.g
    cost = np.fromiter((g[k] for k in keys), dtype=np.float64, count=len(keys))
    exact = np.zeros(len(keys), dtype=bool)
    exact[: len(closed)] = exact_closed
    return Exploration(problem, states, cost, exact, search)


#: The prolongation factor that gives the paper's 10.2x D_VAN on its grid world (docs/studies/dataset-sizes.md);
#: the one default of ``BackwardPHS``, ``learnheur generate`` and ``reproduce``.
DEFAULT_K_EXPL = 4.25


class BackwardPHS(Explorer):
    """Backward Prolonged Heuristic Search (the paper's Algorithm 1).

    A* runs from the goal towards the start with ``h_adm`` to the start. It does not stop when the
    start is closed: with ``n`` nodes in CLOSED at that moment it goes on until CLOSED holds
    ``k_expl * n`` nodes (or the region that can reach the goal is exhausted). Every node of CLOSED
    and OPEN becomes a sample with its ``g``, which in a backward search is its cost-to-go.

    Exactness: when the domain's ``h_adm`` is consistent (``domain.specs.consistent_lower_bound``),
    every CLOSED node was closed with its optimal cost, so CLOSED samples are marked ``exact``.
    OPEN samples are upper bounds (``exact = False``); ``include_open=False`` drops them.

    Parameters
    ----------
    k_expl
        Prolongation factor, ``>= 1``; ``1`` is plain backward A*. Default :data:`DEFAULT_K_EXPL` (4.25).
    include_open
        Keep the OPEN nodes (upper-bound labels), as the paper does.
    """

    name = "phs"

    def __init__(self, k_expl: float = DEFAULT_K_EXPL, include_open: bool = True):
        if not (isinstance(k_expl, (int, float)) and k_expl >= 1.0):
            raise ValueError(f"k_expl must be a number >= 1, got {k_expl!r}")
        self.k_expl = float(k_expl)
        self.include_open = bool(include_open)

    def params(self) -> dict[str, Any]:
        return {"k_expl": self.k_expl, "include_open": self.include_open}

    def explore(self, domain: Domain, problem: Problem) -> Exploration:
        search = best_first(domain, problem, AdmissibleHeuristic(), direction="backward", prolong=self.k_expl)
        return from_search(
            problem, search, exact_closed=domain.specs.consistent_lower_bound, include_open=self.include_open
        )


class OptimalPath(Explorer):
    """The nodes of one optimal path from start to goal, each labelled with its exact cost-to-go.

    The baseline of the paper (its D_VAN, after Groshev et al.): what a plain planner leaves behind.
    Every suffix of an optimal path is optimal, so every label is exact.
    """

    name = "optimal-path"

    def explore(self, domain: Domain, problem: Problem) -> Exploration:
        search = best_first(domain, problem, AdmissibleHeuristic(), direction="backward")
        if search.path is None:
            return Exploration(problem, [], np.zeros(0), np.zeros(0, bool), search)
        identity = type(domain).key is Domain.key
        cost = [search.g[s if identity else domain.key(s)] for s in search.path]
        return Exploration(problem, list(search.path), np.asarray(cost), np.ones(len(cost), bool), search)


class BackwardDijkstra(Explorer):
    """Dijkstra's algorithm from the goal over predecessors, exhausting the space that reaches it.

    Every reachable state gets its exact cost-to-go (the exhaustive baseline of Choudhury et al.).
    """

    name = "dijkstra"

    def explore(self, domain: Domain, problem: Problem) -> Exploration:
        search = best_first(domain, problem, ZeroHeuristic(), direction="backward", prolong=math.inf)
        return from_search(problem, search, exact_closed=True, include_open=False)


EXPLORERS: dict[str, type[Explorer]] = {
    BackwardPHS.name: BackwardPHS,
    OptimalPath.name: OptimalPath,
    BackwardDijkstra.name: BackwardDijkstra,
}


def make_explorer(name: str, **params: Any) -> Explorer:
    """Build an explorer by its short name (``phs``, ``optimal-path``, ``dijkstra``)."""
    try:
        cls = EXPLORERS[name]
    except KeyError:
        raise ValueError(f"unknown explorer {name!r}; choose one of {', '.join(EXPLORERS)}") from None
    try:
        return cls(**params)
    except TypeError as exc:
        raise ValueError(f"explorer {name!r}: {exc}") from exc

"""The abstract model a planner searches: :class:`Domain`, :class:`Problem` and :class:`DomainSpecs`.

A domain is a *model*, not an environment: every method is a pure function of its arguments. There is
no hidden current state, so one domain instance serves any number of problems, threads and processes.

OMPL users will recognise the split:

=============================================  ===============================================
OMPL                                           learnheur
=============================================  ===============================================
``StateSpace`` + validity checker + motions    :class:`Domain` (states, successors, costs)
``ProblemDefinition`` (start, goal)            :class:`Problem` (start, goal, context)
``OptimizationObjective`` cost heuristic       :meth:`Domain.lower_bound` (``h_adm``)
``PlannerSpecs``                               :class:`DomainSpecs` (capabilities as data)
=============================================  ===============================================
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["Domain", "DomainSpecs", "Problem", "Queries", "State", "Transition"]

#: A state is any value the domain understands; it must be hashable or the domain must define :meth:`Domain.key`.
State = Any
#: ``(next_state, cost)`` as yielded by :meth:`Domain.successors` and :meth:`Domain.predecessors`.
Transition = tuple[State, float]


@dataclasses.dataclass(frozen=True)
class DomainSpecs:
    """What a domain can do, as data (like OMPL's ``PlannerSpecs``).

    Attributes
    ----------
    reversible
        ``predecessors`` equal ``successors`` (same neighbours, same costs). Search code never relies on
        it; it only lets tools skip work.
    consistent_lower_bound
        :meth:`Domain.lower_bound` is consistent (monotone) in *both* directions:
        ``h(s, t) <= c(s, s') + h(s', t)`` and ``h(s, t) <= h(s, t') + c(t', t)``, on every edge except
        those of the search's root (leaving the start forward, entering the goal backward: the root is
        expanded first, whatever its value). Backward search then closes every node with its exact
        cost-to-go, so explorers mark CLOSED samples as exact.
    map_shaped
        Problems carry a 2-D occupancy context (``context["occupancy"]``), :meth:`Domain.encode` yields
        images, and every state begins with its ``(row, col)`` cell, so map-shaped (convolutional)
        models apply and tools can draw states on the map.
    state_dim
        Length of the vector :meth:`Domain.states_to_array` makes of one state.
    field_symmetry
        ``"d4"``: the 8 rotations and reflections of the map commute with the domain: a transformed map
        with its transformed goal has the transformed :meth:`Domain.encode_fields`,
        :meth:`Domain.lower_bound_fields` and cost-to-go field, each turned by
        :meth:`Domain.turn_fields`. By default that turns the images and every field slot keeps its
        meaning (a 4- or 8-connected grid); a lattice whose slots are velocities overrides it to
        permute the slots as the turn moves the velocities (``DoubleIntegrator-v0``). Map-shaped
        training may then augment with these transforms (``TrainConfig.augment``), and a learned
        field may be averaged over them (``symmetrize``); :func:`learnheur.testing.check_domain`
        checks the encoders' part of the claim. ``"mirror"``:
        one involution the domain defines in :meth:`Domain.mirror_fields` and
        :meth:`Domain.mirror_context` commutes with it (``Highway-v0``: the order of the lanes), and
        training may augment with it. ``None``: no claim.
    field_window
        ``None``: a map-shaped model's forward pass covers the whole map. A margin of cells: searches
        of this domain stay close to the box around start and goal, so
        :class:`~learnheur.heuristics.LearnedHeuristic` (``window="auto"``, its default) runs the
        model on that box grown by this margin (the field is the admissible base outside it). A hint
        chosen by measurement; no guarantee depends on it.
    field_augment
        Where the domain claims a ``field_symmetry``: whether the ``"auto"`` training preset uses it,
        turning each batch (``TrainConfig.augment``) and averaging the field over the turns at
        inference (``symmetrize``, ``"d4"`` only). Explicit options win either way. A hint chosen by
        measurement (``DoubleIntegrator-v0``: off, see its ``specs``); no guarantee depends on it.
    """

    reversible: bool = False
    consistent_lower_bound: bool = False
    map_shaped: bool = False
    state_dim: int = 1
    field_symmetry: str | None = None
    field_window: int | None = None
    field_augment: bool = True

    def __post_init__(self) -> None:
        w = self.field_window
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 0):
            raise ValueError(f"DomainSpecs.field_window must be None or a margin of cells >= 0, got {w!r}")
        if self.field_symmetry not in FIELD_SYMMETRIES:
            raise ValueError(
                f"DomainSpecs.field_symmetry must be one of {FIELD_SYMMETRIES}, got {self.field_symmetry!r}"
            )


#: The symmetry groups a domain may claim in :attr:`DomainSpecs.field_symmetry`.
FIELD_SYMMETRIES = (None, "d4", "mirror")


def require_d4(domain: Domain, what: str) -> None:
    """``ValueError`` unless ``domain`` claims ``specs.field_symmetry == "d4"`` (``what`` needs it)."""
    if domain.specs.field_symmetry != "d4":
        raise ValueError(
            f"{what} needs a domain whose fields are symmetric under the map's rotations and reflections "
            f"(specs.field_symmetry='d4'); {domain.id} claims {domain.specs.field_symmetry!r}"
        )


#: The 8 elements of the square's symmetry group (``"d4"``), as ``(quarter turns, then mirror the columns)``.
D4 = tuple((k, m) for m in (False, True) for k in range(4))


def d4_transform(a, element: int, *, inverse: bool = False):
    """Apply ``D4[element]`` (or its inverse) to the last two (row, column) axes of ``a``.

    ``a`` is a numpy array or a torch tensor (turned with torch's own functions, so it stays on its
    device and in the autograd graph). Quarter turns of a non-square map swap its height and width.
    """
    k, mirror = D4[element]
    if isinstance(a, np.ndarray):

        def rot(x, q):
            return np.rot90(x, q, axes=(-2, -1))

        def flip(x):
            return np.flip(x, axis=-1)
    else:  # a torch tensor; torch is only imported by whoever made one
        import torch

        def rot(x, q):
            return torch.rot90(x, q, dims=(-2, -1))

        def flip(x):
            return torch.flip(x, dims=(-1,))

    if inverse:
        a = flip(a) if mirror else a
        return rot(a, -k) if k else a
    a = rot(a, k) if k else a
    return flip(a) if mirror else a


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """One query: a start, a goal and the scenario's context (OMPL's ``ProblemDefinition`` plus the world).

    Parameters
    ----------
    start, goal
        States of the domain that built the problem.
    context
        Named arrays that describe the scenario, e.g. ``{"occupancy": bool array}`` for a grid. Datasets
        store them once per problem, never once per sample.
    cache
        Scratch space a domain may fill with data derived from the context (a padded copy of the map, an
        adjacency table). Never part of the problem's identity and never saved.
    """

    start: State
    goal: State
    context: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    cache: dict = dataclasses.field(default_factory=dict, repr=False)

    def with_endpoints(self, start: State, goal: State) -> Problem:
        """The same scenario with another start and goal (the derived cache is shared)."""
        return Problem(start, goal, self.context, self.cache)

    def queries(self, starts, goals) -> Queries:
        """Many queries of this scenario, their starts and goals given as ``(m, d)`` integer arrays:
        a :class:`Queries`, the form :func:`~learnheur.astar_many` plans without per-query Python."""
        return Queries(self, starts, goals)


class Queries(Sequence[Problem]):
    """``m`` start-goal pairs on one scenario, held as two ``(m, d)`` int64 arrays (read-only).

    A sequence of problems: item ``i`` is ``base.with_endpoints(starts[i], goals[i])``, each state a
    tuple of ``d`` Python ints (the state form of the grid, ``DoubleIntegrator-v0`` and ``Highway-v0``),
    and a slice is a :class:`Queries` again. Every function that takes a list of problems takes it;
    :func:`~learnheur.astar_many` reads the arrays directly, without making the problems (on a 32x32
    map that is about a third of a batch call's Python). Made with :meth:`Problem.queries`.

    Raises :class:`ValueError` unless ``starts`` and ``goals`` are integer arrays of one ``(m, d)``
    shape.
    """

    def __init__(self, base: Problem, starts, goals):
        s, g = np.asarray(starts), np.asarray(goals)
        for name, a in (("starts", s), ("goals", g)):
            if a.ndim != 2 or (a.size and a.dtype.kind not in "iu"):
                raise ValueError(f"Queries: {name} must be an (m, d) integer array, got shape {a.shape}, dtype {a.dtype}")
        if s.shape != g.shape:
            raise ValueError(f"Queries: starts {s.shape} and goals {g.shape} differ in shape")
        self.base = base
        self.starts = s.astype(np.int64)  # a copy: the caller's array may change afterwards
        self.goals = g.astype(np.int64)
        self.starts.flags.writeable = False
        self.goals.flags.writeable = False

    def __len__(self) -> int:
        return len(self.starts)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return Queries(self.base, self.starts[i], self.goals[i])
        return self.base.with_endpoints(tuple(self.starts[i].tolist()), tuple(self.goals[i].tolist()))

    def __repr__(self) -> str:
        return f"Queries({len(self)} on one scenario)"


class Domain(ABC):
    """A known model of a system: states, transitions with costs, and an admissible heuristic.

    Subclasses implement :meth:`sample_problem`, :meth:`successors`, :meth:`predecessors` and
    :meth:`lower_bound`; the rest has working defaults. Run :func:`learnheur.testing.check_domain` on
    a new domain: it checks every contract stated here.

    Contracts
    ---------
    * Costs are finite and strictly positive.
    * ``t`` is among ``predecessors(p, s)`` with cost ``c`` exactly when ``s`` is among
      ``successors(p, t)`` with cost ``c`` (predecessors invert successors; they differ from successors
      when the dynamics are not reversible).
    * ``lower_bound(p, s, t)`` never exceeds the cost of the cheapest path from ``s`` to ``t``
      (admissible). A domain that declares ``specs.consistent_lower_bound`` also guarantees consistency.
    * ``sample_problem(rng)`` is a deterministic function of the generator's state, and the goal of the
      problem it returns is reachable from its start.
    """

    #: Capabilities; override in subclasses.
    specs: DomainSpecs = DomainSpecs()
    #: Set by :func:`learnheur.make` to the id the domain was made under (``None`` when built by hand).
    id: str | None = None

    # ------------------------------------------------------------------ required
    @abstractmethod
    def sample_problem(self, rng: np.random.Generator) -> Problem:
        """A new scenario (the paper's ``NewScenario``): start, goal and context, goal reachable."""

    @abstractmethod
    def successors(self, problem: Problem, state: State) -> Iterable[Transition]:
        """``(next_state, cost)`` for every transition that leaves ``state``."""

    @abstractmethod
    def predecessors(self, problem: Problem, state: State) -> Iterable[Transition]:
        """``(previous_state, cost)`` for every transition that enters ``state`` (inverse dynamics)."""

    @abstractmethod
    def lower_bound(self, problem: Problem, state: State, target: State) -> float:
        """Admissible estimate ``h_adm`` of the cheapest cost from ``state`` to ``target``."""

    # ------------------------------------------------------------------ defaults
    def lower_bound_to(self, problem: Problem, target: State) -> Callable[[State], float]:
        """``s -> lower_bound(problem, s, target)``; override with a closed form for speed."""
        lb = self.lower_bound
        return lambda s: lb(problem, s, target)

    def lower_bound_from(self, problem: Problem, source: State) -> Callable[[State], float]:
        """``s -> lower_bound(problem, source, s)`` (what backward search needs); override for speed."""
        lb = self.lower_bound
        return lambda s: lb(problem, source, s)

    def key(self, state: State) -> Hashable:
        """A hashable identity for ``state``; the default is the state itself."""
        return state

    def validate_state(self, problem: Problem, state: State, *, role: str = "state") -> None:
        """Raise :class:`ValueError` naming ``role`` if ``state`` is not a valid state of ``problem``.

        The default accepts every state; domains with bounds or obstacles override it.
        """
        return None

    def params(self) -> dict[str, Any]:
        """JSON-serialisable parameters that rebuild this domain with :func:`learnheur.make`."""
        return {}

    def cache_params(self) -> dict[str, Any]:
        """The parameters that shape what the domain caches on a problem (:meth:`cache_key`):
        :meth:`params` by default. A domain leaves out a parameter that only changes what is read from
        that data (a learned field's inputs, say), so domains differing in it share the data."""
        return self.params()

    def cache_key(self, name: str) -> tuple:
        """A key of ``problem.cache`` for data that depends on this domain's parameters (a graph, a
        move table). Problems, and their caches, outlive the domain that made them: one map's queries
        may be planned with a 4- and an 8-connected grid, so the key says which domain's data it is
        (its class and :meth:`cache_params`, read once: parameters are fixed once a domain is built)."""
        tag = self.__dict__.get("_learnheur_cache_tag")
        if tag is None:
            import json

            tag = (type(self).__qualname__, json.dumps(self.cache_params(), sort_keys=True, default=str))
            self.__dict__["_learnheur_cache_tag"] = tag
        return (name, tag)

    def states_to_array(self, states: Sequence[State]) -> np.ndarray:
        """Stack states into an ``(n, specs.state_dim)`` array (for datasets)."""
        arr = np.asarray(list(states), dtype=np.float64)
        return arr.reshape(len(states), self.specs.state_dim)

    def array_to_states(self, array: np.ndarray) -> list[State]:
        """Inverse of :meth:`states_to_array`."""
        return [tuple(row) for row in np.asarray(array).tolist()]

    def encode(self, problem: Problem, states: Sequence[State]) -> np.ndarray:
        """Network input for ``states`` of ``problem``: an ``(n, ...)`` float32 array.

        The domain knows its geometry; models only ever see these tensors.
        """
        raise NotImplementedError(f"{type(self).__name__} does not define an encoder")

    def array_graph(self, problem: Problem, *, direction: str = "forward"):
        """The problem as a :class:`~learnheur.search.compiled.ArrayGraph` (opt-in fast path), or ``None``.

        A domain that returns one gets the compiled search engine. Its CSR rows must list each node's
        successors (``direction="forward"``) or predecessors (``"backward"``) in the order
        :meth:`successors` / :meth:`predecessors` yield them, with the same costs.
        """
        return None

    def lower_bound_array(self, problem: Problem, target: State, *, direction: str = "forward"):
        """``lower_bound`` to ``target`` (forward) or from it (backward) as an
        :class:`~learnheur.search.compiled.ArrayHeuristic`, for the compiled engine; ``None`` if none."""
        return None

    def lower_bound_batch(self, problem: Problem, targets: np.ndarray, *, direction: str = "forward"):
        """:meth:`lower_bound_array` for many targets on ``problem``'s map at once (the batch engine):
        ``targets`` is an ``(m, d)`` integer array, one state per row (as ``ArrayGraph.nodes_of``
        takes them). Returns ``(kind, k, xy)`` with ``xy`` an ``(m, 2)`` array of the points the
        closed form measures from, or ``None`` when the forms are not one closed form. The default
        asks :meth:`lower_bound_array` target by target (each row as a tuple of ints); a domain
        overrides it to skip the per-target objects."""
        from learnheur.search.compiled import closed_form

        rows = np.asarray(targets).tolist()
        return closed_form([self.lower_bound_array(problem, tuple(t), direction=direction) for t in rows])

    def encode_arrays(
        self, context: Mapping[str, np.ndarray], goal: np.ndarray, state: np.ndarray
    ) -> np.ndarray:
        """Vectorised :meth:`encode` over dataset rows: row ``i`` has its own context, goal and state.

        ``context[name][i]``, ``goal[i]`` and ``state[i]`` are as stored in a dataset. The default loops
        over rows; domains with array-shaped states should override it (training calls it per batch).
        """
        rows = []
        for i in range(len(state)):
            start, goal_i = self.array_to_states(np.stack([state[i], goal[i]]))
            p = Problem(start, goal_i, {k: v[i] for k, v in context.items()})
            rows.append(self.encode(p, [start]))
        return np.concatenate(rows)

    def enumerate_states(self, problem: Problem) -> list[State]:
        """Every state of ``problem`` when the space is small and finite (e.g. the free cells of a map).

        Learned heuristics use it to evaluate a whole field in one batch. Optional.
        """
        raise NotImplementedError(f"{type(self).__name__} cannot enumerate its states")

    def sample_state(self, problem: Problem, rng: np.random.Generator, *, role: str = "state") -> State | None:
        """A random state of ``problem``'s map, drawn as :meth:`sample_problem` draws its ``role``
        (``"start"`` or ``"goal"``), or ``None`` when the map has none. Per-map trials (the safeguard
        of a learned heuristic) plan random queries drawn with it, checked with ``connected`` where
        the domain has one.

        The default draws uniformly from :meth:`enumerate_states`, enumerated once per map and kept
        in ``problem.cache``. A domain whose sampler draws from a narrower set (goals at rest, say), or
        whose state space is too large to list, overrides it. Optional.
        """
        states = problem.cache.get(self.cache_key("learnheur.states"))
        if states is None:
            states = problem.cache[self.cache_key("learnheur.states")] = self.enumerate_states(problem)
        return states[int(rng.integers(len(states)))] if states else None

    def encoder_info(self) -> dict[str, Any]:
        """Name, version and shape of :meth:`encode`'s output; checkpoints record and check it."""
        raise NotImplementedError(f"{type(self).__name__} does not define an encoder")

    # ------------------------------------------------------------------ map-shaped models (optional)
    def field_encoder_info(self) -> dict[str, Any]:
        """Name, version, ``channels`` and ``values_per_cell`` of :meth:`encode_fields` (no map size:
        map-shaped models run on any size). Checkpoints of map-shaped models record and check it."""
        raise NotImplementedError(f"{type(self).__name__} does not define a field encoder")

    def encode_fields(self, context: Mapping[str, np.ndarray], goal: np.ndarray) -> np.ndarray:
        """Inputs of a map-shaped model, ``(n, C, H, W)`` float32: one image per row of
        ``context[name]`` (``(n, ...)``) and ``goal`` (``(n, state_dim)``)."""
        raise NotImplementedError(f"{type(self).__name__} does not define a field encoder")

    def lower_bound_fields(self, context: Mapping[str, np.ndarray], goal: np.ndarray) -> np.ndarray:
        """``h_adm`` to each row's goal from every state slot of the field, ``(n, V, H, W)`` float32
        (any value where no state exists: it is never read)."""
        raise NotImplementedError(f"{type(self).__name__} does not define a field encoder")

    def base_fields(self, context: Mapping[str, np.ndarray], goal: np.ndarray) -> np.ndarray:
        """The admissible bound map-shaped models build on, ``(n, V, H, W)`` float32 and finite.

        At least :meth:`lower_bound_fields` and never above the exact cost-to-go (checked by
        :func:`~learnheur.testing.check_domain`); a model's ``"factor"`` output is this times a factor
        ``>= 1``. Defaults to :meth:`lower_bound_fields`; a domain with a stronger bound that is
        cheap for a whole map (one search over the map's cells, not its states) returns it here.
        """
        return self.lower_bound_fields(context, goal)

    def field_inputs(
        self, context: Mapping[str, np.ndarray], goal: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(encode_fields(...), base_fields(...))`` in one call: what a map-shaped model is fed.

        Training and learned heuristics call this, so a domain whose encoder and base share work (a
        search over the map per goal) can do it once by overriding it; the result must equal the two
        hooks' (:func:`~learnheur.testing.check_domain` checks it).
        """
        return self.encode_fields(context, goal), self.base_fields(context, goal)

    def turn_fields(self, images, element: int, kind: str, *, inverse: bool = False):
        """``specs.field_symmetry == "d4"``: images ``(..., C, H, W)`` (numpy or torch) of
        :meth:`encode_fields` (``kind="input"``) or of a field (``kind="field"``: bounds, labels,
        predictions) turned into those of the problem whose map and goal are turned by ``D4[element]``
        (``inverse``: turned back).

        The default turns the images (:func:`d4_transform`): every channel and slot keeps its
        meaning. A domain whose field slots are directions (velocities) also permutes the slots
        there, so that the turned field at a turned state is the field at the state."""
        return d4_transform(images, element, inverse=inverse)

    def mirror_context(self, context: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``specs.field_symmetry == "mirror"``: the batched context (``(n, ...)`` arrays) of the
        mirrored problems."""
        raise NotImplementedError(f"{type(self).__name__} claims no mirror symmetry")

    def mirror_fields(self, images, kind: str):
        """``specs.field_symmetry == "mirror"``: images ``(n, C, H, W)`` (numpy or torch) of
        :meth:`encode_fields` (``kind="input"``) or of a field (``kind="field"``: bounds, labels,
        masks) turned into those of the mirrored problems. Its own inverse."""
        raise NotImplementedError(f"{type(self).__name__} claims no mirror symmetry")

    def field_index(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(slot, row, col)`` of each row of a state array in a ``(V, H, W)`` field.

        ``slot = -1`` marks a state the field does not hold: an absorbing goal-region state such as
        ``Highway-v0``'s ``GOAL``, whose cost-to-go is 0. Training skips such labels and learned
        heuristics give them 0 (admissible for any state)."""
        raise NotImplementedError(f"{type(self).__name__} does not define a field encoder")

    def field_positions(self, states: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
        """Each row's flat position in a ``(V, H, W)`` field, int64: ``(slot * H + row) * W + col``
        from :meth:`field_index`, and ``V * H * W`` (the *outside slot*, one past the field) for a
        state the field does not hold. The compiled engine reads a field at these positions, made once
        per graph. The default combines :meth:`field_index` in one pass; a domain may override it
        with one pass over its states (``Highway-v0``); :func:`~learnheur.testing.check_domain`
        checks that the two agree."""
        from learnheur.search.compiled import flat_positions

        return flat_positions(*self.field_index(states), shape)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"

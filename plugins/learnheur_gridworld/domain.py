"""``GridWorld-v0``: the paper's grid world, and grids loaded from real maps."""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learnheur.domain import Domain, DomainSpecs, Problem, Transition
from learnheur_gridworld.maps import MovingAIQuery, load_map, load_movingai_map, load_movingai_scen, load_mpd

#: Neural A*'s bands of distance to the goal (hard, medium, easy), as fractions of the map's largest.
NEURAL_ASTAR_BANDS = (1.0, 0.85, 0.70, 0.55)

__all__ = ["GridWorld"]

Cell = tuple[int, int]
_FOUR = ((-1, 0), (1, 0), (0, -1), (0, 1))
_ARRAY_FORM: Any = None  # (compiled.OCTILE, compiled.ArrayHeuristic), imported on first use (numba)
_DIAG = ((-1, -1), (-1, 1), (1, -1), (1, 1))
ENCODER_NAME = "grid-obstacle-current-goal"
ENCODER_VERSION = 1
FIELD_ENCODER_NAME = "grid-obstacle-goal-hadm"
FIELD_ENCODER_VERSION = 1
FIELD_SCALE = 32.0


class GridWorld(Domain):
    """A 2-D occupancy grid, 4- or 8-connected; states are ``(row, col)`` pairs of ints.

    The defaults are the paper's: 30x30 cells, each blocked with probability 0.33, 4-connected, unit
    cost. :meth:`sample_problem` draws a new random map with a free start and a free goal and draws
    again until the goal is reachable from the start.

    Parameters
    ----------
    size
        ``n`` for an ``n x n`` map, or ``(height, width)``. Ignored when ``map_file`` is given.
    density
        Probability that a cell of a sampled map is blocked, in ``[0, 1)`` (for ``family="random"``;
        the other families read it as their clutter level, see :mod:`learnheur.mapgen`).
    family
        The procedural map family random maps are drawn from: ``"random"`` (uniform clutter, the
        paper's maps and the default) or any other name of :data:`learnheur.mapgen.NAMES` (rooms,
        corridors, bug traps, caves, city blocks, open terrain, ``"mixed"``, and ``"multiscale"``:
        all of them with features 1, 2 or 4 times as wide). Not with ``map_file``.
    connectivity
        ``4`` (unit moves) or ``8`` (adds diagonals, which never cut a blocked corner).
    diagonal_cost
        Cost of a diagonal move when ``connectivity == 8``: ``sqrt(2)`` by default (octile), ``1`` for
        the all-moves-cost-1 model of the MP dataset.
    map_file
        A MovingAI ``.map`` or an MP-dataset ``.npz``: problems are then drawn on those maps (a random
        map of the split for ``.npz``) with random connected start and goal.
    map_split
        ``train``, ``val`` or ``test``: which split of an ``.npz`` to draw from.
    crop
        With ``map_file``: draw each problem on a random ``crop`` window of the map (``n`` or
        ``(height, width)``) instead of the whole map, start and goal inside the window and connected
        within it. The way to learn a large map's texture from images a CPU trains on.
    crop_region
        With ``crop``: ``(row0, col0, row1, col1)``, the part of the map (rows ``row0 .. row1 - 1``,
        columns ``col0 .. col1 - 1``) every window lies in; the whole map by default. Hold a region
        back for testing by training on the rest.
    corner_cutting
        Let a diagonal pass between two blocked cells (``connectivity == 8`` only). Off by default
        (MovingAI's rule); the MP dataset's reference distances allow it.

    Heuristic
    ---------
    :meth:`lower_bound` is the Manhattan distance (4-connected), the octile distance (8-connected,
    ``sqrt(2)`` diagonals) or the Chebyshev distance (8-connected, unit diagonals). Each is the exact
    cost on an empty grid, hence admissible, and satisfies the triangle inequality over single moves,
    hence consistent in both directions.

    Examples
    --------
    >>> import numpy as np
    >>> from learnheur_gridworld import GridWorld
    >>> grid = GridWorld(size=5)
    >>> p = grid.sample_problem(np.random.default_rng(0))
    >>> p.context["occupancy"].shape
    (5, 5)
    >>> sorted(grid.successors(grid.problem(np.zeros((2, 2), bool), (0, 0), (1, 1)), (0, 0)))
    [((0, 1), 1.0), ((1, 0), 1.0)]
    """

    specs = DomainSpecs(
        reversible=True, consistent_lower_bound=True, map_shaped=True, state_dim=2, field_symmetry="d4"
    )

    def __init__(
        self,
        size: int | Sequence[int] = 30,
        density: float = 0.33,
        connectivity: int = 4,
        diagonal_cost: float | None = None,
        map_file: str | os.PathLike | None = None,
        map_split: str = "train",
        corner_cutting: bool = False,
        max_resample: int = 10_000,
        crop: int | Sequence[int] | None = None,
        crop_region: Sequence[int] | None = None,
        family: str = "random",
    ):
        from learnheur.mapgen import check_family

        self.family = check_family(family)
        if family != "random" and map_file is not None:
            raise ValueError("family draws procedural maps; it does not apply with map_file")
        if connectivity not in (4, 8):
            raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
        if diagonal_cost is not None and connectivity == 4:
            raise ValueError("diagonal_cost only applies to connectivity 8")
        if diagonal_cost is None:
            diagonal_cost = math.sqrt(2.0) if connectivity == 8 else None
        elif not (math.isfinite(diagonal_cost) and diagonal_cost > 0):
            raise ValueError(f"diagonal_cost must be a positive number, got {diagonal_cost!r}")
        if not (isinstance(density, (int, float)) and 0.0 <= density < 1.0):
            raise ValueError(f"density must be in [0, 1), got {density!r}")
        if corner_cutting and connectivity == 4:
            raise ValueError("corner_cutting only applies to connectivity 8")
        if int(max_resample) < 1:
            raise ValueError("max_resample must be >= 1")
        self.connectivity = int(connectivity)
        self.diagonal_cost = None if diagonal_cost is None else float(diagonal_cost)
        self.density = float(density)
        self.max_resample = int(max_resample)
        self.corner_cutting = bool(corner_cutting)
        self.map_split = map_split
        self.map_file = None if map_file is None else str(map_file)
        self._maps: np.ndarray | None = None
        self.crop: tuple[int, int] | None = None
        self.crop_region: tuple[int, int, int, int] | None = None
        if self.map_file is not None:
            self._maps = load_map(self.map_file, map_split)
            self.size = tuple(int(x) for x in self._maps.shape[1:])
        else:
            self.size = _parse_size(size)
        if crop is not None:
            self.crop, self.crop_region = self._check_crop(crop, crop_region)
            self.size = self.crop
        elif crop_region is not None:
            raise ValueError("crop_region only applies with crop")
        moves: list[tuple[int, int, float]] = [(dr, dc, 1.0) for dr, dc in _FOUR]
        if self.connectivity == 8:
            moves += [(dr, dc, self.diagonal_cost) for dr, dc in _DIAG]
        self._moves = tuple(moves)
        # Every bound below is dr + dc + k * min(dr, dc): Manhattan (k = 0), octile (sqrt 2 - 2),
        # Chebyshev (-1). A diagonal dearer than two straight moves is never worth taking.
        self._k = 0.0 if self.connectivity == 4 else min(self.diagonal_cost, 2.0) - 2.0  # type: ignore[type-var]

    # ------------------------------------------------------------------ problems
    def params(self) -> dict[str, Any]:
        return {
            "size": list(self.size),
            "density": self.density,
            "connectivity": self.connectivity,
            "diagonal_cost": self.diagonal_cost if self.connectivity == 8 else None,
            "map_file": self.map_file,
            "map_split": self.map_split,
            "corner_cutting": self.corner_cutting,
            **({"family": self.family} if self.family != "random" else {}),
            # only when set, so that datasets, checkpoints and calibrations made before the option
            # existed still match a domain made without it
            **(
                {"crop": list(self.crop), "crop_region": list(self.crop_region)}
                if self.crop is not None
                else {}
            ),
        }

    def _check_crop(self, crop, region) -> tuple[tuple[int, int], tuple[int, int, int, int]]:
        if self._maps is None:
            raise ValueError("crop needs map_file: it draws windows of a loaded map")
        try:
            ch, cw = _parse_size(crop)
        except ValueError as exc:
            raise ValueError(f"crop: {exc}") from None
        mh, mw = self.size
        if region is None:
            region = (0, 0, mh, mw)
        try:
            r0, c0, r1, c1 = (int(v) for v in region)
        except (TypeError, ValueError):
            raise ValueError(f"crop_region must be (row0, col0, row1, col1), got {region!r}") from None
        if not (0 <= r0 < r1 <= mh and 0 <= c0 < c1 <= mw):
            raise ValueError(f"crop_region {region!r} is not a non-empty window of the {mh}x{mw} map")
        if r1 - r0 < ch or c1 - c0 < cw:
            raise ValueError(f"crop {ch}x{cw} does not fit in crop_region {r1 - r0}x{c1 - c0}")
        return (ch, cw), (r0, c0, r1, c1)

    def problem(self, occupancy: Any, start: Sequence[int], goal: Sequence[int]) -> Problem:
        """A problem from user data: ``occupancy`` a 2-D bool array (``True`` = blocked).

        Raises :class:`ValueError` naming the problem for a malformed map or a start or goal that is
        out of range or blocked. Reachability is not checked here: :func:`learnheur.astar` reports an
        unreachable goal in its result.
        """
        occ = _as_occupancy(occupancy)
        p = Problem(_as_cell(start, "start"), _as_cell(goal, "goal"), {"occupancy": occ})
        self.validate_state(p, p.start, role="start")
        self.validate_state(p, p.goal, role="goal")
        return p

    def problems_from_scen(
        self, scen_file: str | os.PathLike, map_file: str | os.PathLike | None = None
    ) -> list[Problem]:
        """The queries of a MovingAI ``.scen`` file as problems (the map is found beside it by default)."""
        queries: list[MovingAIQuery] = load_movingai_scen(scen_file)
        if not queries:
            return []
        if map_file is None:
            map_file = Path(scen_file).parent / Path(queries[0].map_name).name  # names may carry a folder
        occ = load_movingai_map(map_file)
        base = self.problem(occ, queries[0].start, queries[0].goal)
        problems = []
        for q in queries:
            if (q.height, q.width) != occ.shape:
                raise ValueError(
                    f"{scen_file}: query for a {q.height}x{q.width} map, but {map_file} is {occ.shape}"
                )
            p = base.with_endpoints(q.start, q.goal)
            self.validate_state(p, p.start, role="start")
            self.validate_state(p, p.goal, role="goal")
            problems.append(p)
        return problems

    def problems_from_mpd(
        self,
        path: str | os.PathLike,
        split: str = "test",
        *,
        protocol: str = "neural-astar",
        starts: int = 5,
        seed: int = 0,
    ) -> list[Problem]:
        """Problems on the maps of one split of an MP-dataset ``.npz``, each with the map's stored goal.

        ``protocol="neural-astar"`` (Neural A*'s evaluation): for each map, ``starts`` starts drawn with
        replacement in each of three bands of cost-to-go, [55 %, 70 %), [70 %, 85 %) and [85 %, 100 %]
        of the map's largest (band edges truncated to integers as Neural A*'s
        ``get_hard_medium_easy_masks`` does), so ``3 * starts`` problems per map, hard band first.
        ``protocol="random"``: ``starts`` distinct uniformly random cells that reach the goal.
        Cost-to-go is this domain's own (exact, by backward Dijkstra); with
        ``connectivity=8, diagonal_cost=1, corner_cutting=True`` it is the dataset's stored one.
        Problems of one map share a cache (:meth:`Problem.with_endpoints`), so a map-shaped model
        computes one field per map. Maps whose goal is blocked or reaches no other cell are skipped.
        """
        from learnheur.heuristics.base import ZeroHeuristic
        from learnheur.search.astar import best_first

        if protocol not in ("neural-astar", "random"):
            raise ValueError(f"protocol must be 'neural-astar' or 'random', not {protocol!r}")
        if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
            raise ValueError(f"starts must be a positive integer, got {starts!r}")
        maps, goals = load_mpd(path, split)
        if tuple(maps.shape[1:]) != self.size:
            raise ValueError(f"{path}: {maps.shape[1]}x{maps.shape[2]} maps, but this domain is {self.size}")
        rng = np.random.default_rng(seed)
        out: list[Problem] = []
        for occ, goal in zip(maps, goals):
            g = (int(goal[0]), int(goal[1]))
            if occ[g]:
                continue
            base = self.problem(occ, g, g)
            dist = best_first(self, base, ZeroHeuristic(), direction="backward", prolong=math.inf).g
            cells = [s for s in dist if s != g]
            if not cells:
                continue
            if protocol == "random":
                picks = list(rng.choice(len(cells), size=min(starts, len(cells)), replace=False))
            else:
                # Neural A* bands the negated cost-to-go: band i holds t[i] <= -d < t[i + 1],
                # t = int(-max_d * NEURAL_ASTAR_BANDS) (truncation toward zero).
                neg = -np.array([dist[s] for s in cells])
                t = (np.array(NEURAL_ASTAR_BANDS) * neg.min()).astype(int)
                picks = []
                for i in range(3):
                    band = np.flatnonzero((t[i] <= neg) & (neg < t[i + 1]))
                    if len(band):
                        picks.extend(rng.choice(band, size=starts, replace=True))
            out.extend(base.with_endpoints(cells[int(i)], g) for i in picks)
        return out

    def sample_problem(self, rng: np.random.Generator) -> Problem:
        """A random scenario with free, connected start and goal (resampled until they are)."""
        for _ in range(self.max_resample):
            if self._maps is None and self.family == "random":
                occ = rng.random(self.size) < self.density  # the paper's sampler, bit for bit
            elif self._maps is None:
                from learnheur.mapgen import generate

                occ = generate(self.family, rng, self.size, self.density)
            else:
                occ = self._maps[int(rng.integers(len(self._maps)))] if len(self._maps) > 1 else self._maps[0]
                if self.crop is not None:
                    (ch, cw), (r0, c0, r1, c1) = self.crop, self.crop_region
                    r, c = int(rng.integers(r0, r1 - ch + 1)), int(rng.integers(c0, c1 - cw + 1))
                    occ = np.ascontiguousarray(occ[r : r + ch, c : c + cw])
            free = np.flatnonzero(~occ.ravel())
            if len(free) < 2:
                continue
            i, j = rng.choice(len(free), size=2, replace=False)
            w = occ.shape[1]
            start = (int(free[i] // w), int(free[i] % w))
            goal = (int(free[j] // w), int(free[j] % w))
            p = Problem(start, goal, {"occupancy": occ})
            if self.connected(p, start, goal):
                return p
        raise ValueError(
            f"could not sample a problem with a reachable goal in {self.max_resample} tries "
            f"(size {self.size}, density {self.density}): the parameters make connected maps too rare"
        )

    # ------------------------------------------------------------------ model
    def _free(self, problem: Problem) -> list[list[bool]]:
        """The map as padded nested lists of 'free' flags: the fastest lookup pure Python has."""
        free = problem.cache.get("gridworld.free")
        if free is None:
            occ = problem.context["occupancy"]
            padded = np.zeros((occ.shape[0] + 2, occ.shape[1] + 2), dtype=bool)
            padded[1:-1, 1:-1] = ~occ
            free = padded.tolist()
            problem.cache["gridworld.free"] = free
        return free

    def successors(self, problem: Problem, state: Cell) -> Iterable[Transition]:
        free = self._free(problem)
        r, c = state
        out = []
        if self.connectivity == 4:
            if free[r][c + 1]:
                out.append(((r - 1, c), 1.0))
            if free[r + 2][c + 1]:
                out.append(((r + 1, c), 1.0))
            if free[r + 1][c]:
                out.append(((r, c - 1), 1.0))
            if free[r + 1][c + 2]:
                out.append(((r, c + 1), 1.0))
            return out
        pr, pc = r + 1, c + 1
        cut = self.corner_cutting
        for dr, dc, cost in self._moves:
            if not free[pr + dr][pc + dc]:
                continue
            if dr and dc and not cut and not (free[pr + dr][pc] and free[pr][pc + dc]):
                continue  # a diagonal may not cut a blocked corner
            out.append(((r + dr, c + dc), cost))
        return out

    # Every move is reversible at the same cost (the corner rule is symmetric in the two end cells).
    predecessors = successors

    def lower_bound(self, problem: Problem, state: Cell, target: Cell) -> float:
        dr = abs(state[0] - target[0])
        dc = abs(state[1] - target[1])
        if self.connectivity == 4:
            return float(dr + dc)
        return dr + dc + self._k * min(dr, dc)

    def lower_bound_to(self, problem: Problem, target: Cell):
        tr, tc = target
        if self.connectivity == 4:
            return lambda s: float(abs(s[0] - tr) + abs(s[1] - tc))
        k = self._k

        def octile(s: Cell) -> float:
            dr, dc = abs(s[0] - tr), abs(s[1] - tc)
            return dr + dc + k * (dr if dr < dc else dc)

        return octile

    # The bound is symmetric in its two arguments.
    lower_bound_from = lower_bound_to

    def validate_state(self, problem: Problem, state: Any, *, role: str = "state") -> None:
        occ = problem.context["occupancy"]
        if type(state) is tuple and len(state) == 2 and type(state[0]) is int and type(state[1]) is int:
            r, c = state  # the common case, checked without the generic tests below
            if 0 <= r < occ.shape[0] and 0 <= c < occ.shape[1] and not occ[r, c]:
                return
        if not (
            isinstance(state, tuple)
            and len(state) == 2
            and all(isinstance(v, (int, np.integer)) for v in state)
        ):
            raise ValueError(f"{role} must be a (row, col) pair of ints, got {state!r}")
        r, c = state
        if not (0 <= r < occ.shape[0] and 0 <= c < occ.shape[1]):
            raise ValueError(f"{role} {state} is outside the {occ.shape[0]}x{occ.shape[1]} map")
        if occ[r, c]:
            raise ValueError(f"{role} {state} is a blocked cell")

    def connected(self, problem: Problem, a: Cell, b: Cell) -> bool:
        """Whether cell ``b`` is reachable from ``a`` on ``problem``'s map: component labels of the map's graph with numba (computed once per map and
        cached), else a breadth-first search (moves are symmetric, so one direction suffices)."""
        if a == b:
            return True
        from learnheur.search import compiled

        if compiled.available():
            graph = self.array_graph(problem)
            labels = compiled.components(graph)
            return bool(labels[graph.node_of(a)] == labels[graph.node_of(b)])
        seen = {a}
        frontier = deque([a])
        succ = self.successors
        while frontier:
            for s, _ in succ(problem, frontier.popleft()):
                if s not in seen:
                    if s == b:
                        return True
                    seen.add(s)
                    frontier.append(s)
        return False

    # ------------------------------------------------------------------ compiled fast path
    def array_graph(self, problem: Problem, *, direction: str = "forward"):
        """CSR graph of the free cells, row-major node ids, neighbours in :meth:`successors` order.

        Built once per map with numpy and cached on the problem (problems made with
        ``with_endpoints`` share it). Moves are symmetric, so both directions use one graph.
        """
        graph = problem.cache.get(self.cache_key("gridworld.graph"))
        if graph is not None:
            return graph
        from learnheur.search.compiled import ArrayGraph

        occ = problem.context["occupancy"]
        h, w = occ.shape
        free = ~occ
        padded = np.zeros((h + 2, w + 2), dtype=bool)
        padded[1:-1, 1:-1] = free
        ids = np.full((h + 2, w + 2), -1, dtype=np.int64)
        cells = np.argwhere(free)
        ids[cells[:, 0] + 1, cells[:, 1] + 1] = np.arange(len(cells))
        pr, pc = cells[:, 0] + 1, cells[:, 1] + 1
        valid, target, cost = [], [], []
        for dr, dc, c in self._moves:
            ok = padded[pr + dr, pc + dc]
            if dr and dc and not self.corner_cutting:
                ok &= padded[pr + dr, pc] & padded[pr, pc + dc]
            valid.append(ok)
            target.append(ids[pr + dr, pc + dc])
            cost.append(np.full(len(cells), c))
        valid_m = np.stack(valid, axis=1)
        indptr = np.zeros(len(cells) + 1, dtype=np.int64)
        np.cumsum(valid_m.sum(axis=1), out=indptr[1:])
        indices = np.stack(target, axis=1)[valid_m]
        costs = np.stack(cost, axis=1)[valid_m].astype(np.float64)
        inner_ids = ids[1:-1, 1:-1]
        rows, cols = cells[:, 0].tolist(), cells[:, 1].tolist()  # Python ints, made once in C

        def state_of(v: int) -> Cell:
            return (rows[v], cols[v])

        def node_of(state) -> int:
            r, c = state
            return inner_ids.item(r, c) if 0 <= r < h and 0 <= c < w else -1

        cell_rows, cell_cols = cells[:, 0].astype(np.int64), cells[:, 1].astype(np.int64)

        def states_of(nodes: np.ndarray) -> list[Cell]:
            return list(zip(cell_rows[nodes].tolist(), cell_cols[nodes].tolist()))

        flat_ids = inner_ids.ravel()

        def nodes_of(cells: np.ndarray) -> np.ndarray:
            """Node ids of an ``(m, 2)`` integer array of cells; -1 for a blocked or outside cell."""
            try:  # all inside (the common case): one checked C call, no masks
                return flat_ids.take(np.ravel_multi_index(cells.T, (h, w))).astype(np.int64, copy=False)
            except ValueError:
                pass
            r, c = cells[:, 0], cells[:, 1]
            inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            out = np.full(len(cells), -1, dtype=np.int64)
            out[inside] = inner_ids[r[inside], c[inside]]
            return out

        coords = np.ascontiguousarray(cells, dtype=np.float64)
        graph = ArrayGraph(
            indptr,
            indices,
            costs,
            coords,
            node_of,
            state_of,
            lattice=self._lattice(padded, ids),
            states_of=states_of,
            nodes_of=nodes_of,
        )
        problem.cache[self.cache_key("gridworld.graph")] = graph
        return graph

    def _lattice(self, padded: np.ndarray, ids: np.ndarray):
        """The same graph as index arithmetic on the padded map (the compiled engine's fast loops)."""
        from learnheur.search.lattice import Lattice

        width = padded.shape[1]
        node_of_cell = ids.ravel().astype(np.int32)
        return Lattice(
            free=np.ascontiguousarray(padded.ravel().astype(np.uint8)),
            width=int(width),
            dr=np.array([m[0] for m in self._moves], dtype=np.int64),
            dc=np.array([m[1] for m in self._moves], dtype=np.int64),
            costs=np.array([m[2] for m in self._moves], dtype=np.float64),
            guard=np.array(
                [bool(m[0] and m[1] and not self.corner_cutting) for m in self._moves], dtype=np.uint8
            ),
            node_of_cell=node_of_cell,
            cell_of_node=np.flatnonzero(node_of_cell >= 0).astype(np.int64),
        )

    def lower_bound_array(self, problem: Problem, target: Cell, *, direction: str = "forward"):
        global _ARRAY_FORM
        if _ARRAY_FORM is None:  # imported once: an import statement costs every call ~0.3 us
            from learnheur.search.compiled import OCTILE, ArrayHeuristic

            _ARRAY_FORM = OCTILE, ArrayHeuristic
        octile, make = _ARRAY_FORM
        return make(octile, self._k, (float(target[0]), float(target[1])))

    def lower_bound_batch(self, problem: Problem, targets, *, direction: str = "forward"):
        from learnheur.search.compiled import OCTILE

        return OCTILE, self._k, np.asarray(targets, dtype=np.float64).reshape(-1, 2)

    # ------------------------------------------------------------------ arrays and encoding
    def states_to_array(self, states: Sequence[Cell]) -> np.ndarray:
        return np.asarray(states, dtype=np.int32).reshape(len(states), 2)

    def array_to_states(self, array: np.ndarray) -> list[Cell]:
        return [(int(r), int(c)) for r, c in np.asarray(array).tolist()]

    def encoder_info(self) -> dict[str, Any]:
        return {
            "name": ENCODER_NAME,
            "version": ENCODER_VERSION,
            "channels": ["obstacle", "current", "goal"],
            "shape": [3, *self.size],
        }

    def encode_arrays(self, context, goal, state) -> np.ndarray:
        occ = np.asarray(context["occupancy"])
        n = len(state)
        x = np.zeros((n, 3) + occ.shape[1:], dtype=np.float32)
        x[:, 0] = occ
        rows = np.arange(n)
        st = np.asarray(state, dtype=np.int64)
        gl = np.asarray(goal, dtype=np.int64)
        x[rows, 1, st[:, 0], st[:, 1]] = 1.0
        x[rows, 2, gl[:, 0], gl[:, 1]] = 1.0
        return x

    def field_encoder_info(self) -> dict[str, Any]:
        return {
            "name": FIELD_ENCODER_NAME,
            "version": FIELD_ENCODER_VERSION,
            "channels": ["obstacle", "goal", f"h_adm / {FIELD_SCALE:g}"],
            "values_per_cell": 1,
            "connectivity": self.connectivity,
        }

    def lower_bound_fields(self, context, goal) -> np.ndarray:
        """``h_adm`` from every cell to each row's goal, ``(n, 1, H, W)``."""
        occ = np.asarray(context["occupancy"])
        n, h, w = occ.shape
        gl = np.asarray(goal, dtype=np.float64).reshape(n, 2)
        dr = np.abs(np.arange(h)[None, :, None] - gl[:, 0, None, None])
        dc = np.abs(np.arange(w)[None, None, :] - gl[:, 1, None, None])
        return (dr + dc + self._k * np.minimum(dr, dc)).astype(np.float32)[:, None]

    def encode_fields(self, context, goal) -> np.ndarray:
        """``(n, 3, H, W)``: obstacles, a one-hot of the goal, and ``h_adm`` to the goal / 32."""
        occ = np.asarray(context["occupancy"])
        n = occ.shape[0]
        gl = np.asarray(goal, dtype=np.int64).reshape(n, 2)
        x = np.zeros((n, 3) + occ.shape[1:], dtype=np.float32)
        x[:, 0] = occ
        x[np.arange(n), 1, gl[:, 0], gl[:, 1]] = 1.0
        x[:, 2] = self.lower_bound_fields(context, goal)[:, 0] / FIELD_SCALE
        return x

    def field_index(self, states: np.ndarray):
        st = np.asarray(states, dtype=np.int64).reshape(-1, 2)
        return np.zeros(len(st), dtype=np.int64), st[:, 0], st[:, 1]

    def enumerate_states(self, problem: Problem) -> list[Cell]:
        return [(int(r), int(c)) for r, c in np.argwhere(~problem.context["occupancy"])]

    def encode(self, problem: Problem, states: Sequence[Cell]) -> np.ndarray:
        """``(n, 3, H, W)`` float32: obstacles, a one-hot of the state, a one-hot of the goal."""
        occ = problem.context["occupancy"]
        n = len(states)
        x = np.zeros((n, 3) + occ.shape, dtype=np.float32)
        x[:, 0] = occ
        if n:
            cells = self.states_to_array(states)
            x[np.arange(n), 1, cells[:, 0], cells[:, 1]] = 1.0
        x[:, 2, problem.goal[0], problem.goal[1]] = 1.0
        return x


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


def _as_occupancy(occupancy: Any) -> np.ndarray:
    occ = np.asarray(occupancy)
    if occ.ndim != 2 or occ.size == 0:
        raise ValueError(f"occupancy must be a non-empty 2-D array (True = blocked), got shape {occ.shape}")
    if occ.dtype != bool:
        if not np.issubdtype(occ.dtype, np.number) or not np.all((occ == 0) | (occ == 1)):
            raise ValueError("occupancy must be boolean (True = blocked) or hold only 0 and 1")
        occ = occ.astype(bool)
    return occ


def _as_cell(state: Any, role: str) -> Cell:
    try:
        r, c = state
        if int(r) != r or int(c) != c:
            raise ValueError
        return (int(r), int(c))
    except (TypeError, ValueError):
        raise ValueError(f"{role} must be a (row, col) pair of ints, got {state!r}") from None

"""The obstacle-aware minimum-time bound of the double integrator, and its parts.

``h_adm`` of :class:`~learnheur_kinodynamic.DoubleIntegrator` knows the dynamics and ignores the
obstacles; a king-move (8-connected) distance knows the obstacles and ignores the dynamics. This
module combines the two into a bound that knows both, cheaply: one breadth-first search per goal.

Why it is admissible
--------------------
Let ``d8(x)`` be the 8-connected breadth-first distance from the goal cell over free cells, corner
cutting allowed. A step with velocity ``v`` sweeps a segment whose touched cells (all free, or the
step is not allowed) contain the step's Bresenham line, a king-move chain of ``|v|_inf`` moves from
the old cell to the new one. So along any trajectory ``d8`` falls by at most ``|v_{k+1}|_inf`` per
step, and ``s = |v|_inf`` changes by at most ``max_accel`` per step (``|a|_inf <= max_accel``). The
1-D relaxation "remaining distance ``d``, speed ``s``; a step picks ``s'`` within ``max_accel`` of
``s`` in ``[0, max_speed]`` and leaves ``d' >= d - s'``; done at ``d = 0, s = e``", ``e`` the goal
velocity's ``|v|_inf`` (0 for a goal at rest), therefore contains the image of every trajectory
that ends on the goal, step for step, and its exact step count ``T(d, s)``
(:func:`stopping_time_table` with ``end_speed=e``) is at most the number of steps of any such
trajectory. (A goal in motion needs its own ``e``: the table for ``e = 0`` counts the steps to
stop, which a trajectory that arrives moving does not take, and over-estimates it.) Every step costs at least 1, so ``T(d8(x), |v|_inf)`` is **admissible**; it is an exact
distance of that relaxation, whose one-step images have cost 1 <= the real step's cost, so it is
also **consistent**, and so is its maximum with ``h_adm`` (the maximum of consistent bounds is).
The test suite checks both against exact backward Dijkstra on random maps.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from learnheur.heuristics.base import Heuristic, with_scalar

__all__ = ["ObstacleAwareBound", "king_distance", "stopping_time_table"]

try:  # pragma: no cover - exercised when numba is installed
    import numba

    @numba.njit(cache=True, nogil=True)
    def _king_bfs_numba(free, gr, gc):  # pragma: no cover - compiled
        h, w = free.shape
        dist = np.full((h, w), -1, np.int64)
        qr = np.empty(h * w, np.int64)
        qc = np.empty(h * w, np.int64)
        dist[gr, gc] = 0
        qr[0], qc[0] = gr, gc
        head, tail = 0, 1
        while head < tail:
            r, c = qr[head], qc[head]
            head += 1
            nd = dist[r, c] + 1
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    r2, c2 = r + dr, c + dc
                    if 0 <= r2 < h and 0 <= c2 < w and free[r2, c2] and dist[r2, c2] < 0:
                        dist[r2, c2] = nd
                        qr[tail], qc[tail] = r2, c2
                        tail += 1
        return dist

    @numba.njit(cache=True, nogil=True)
    def _base_numba(by_row, by_col, d8, stop, speeds, unreachable, out):  # pragma: no cover - compiled
        # out[k, r, c] = max(float32(max(by_row[k, r], by_col[k, c])), T), T = stop[speeds[k], d8[r, c]]
        # (``unreachable`` where d8 < 0): h_adm and the obstacle-aware bound of every slot in one pass
        nv, h, w = out.shape
        for k in range(nv):
            sk = speeds[k]
            for r in range(h):
                a = by_row[k, r]
                for c in range(w):
                    b = by_col[k, c]
                    m = np.float32(a if a > b else b)
                    d = d8[r, c]
                    t = stop[sk, d] if d >= 0 else unreachable
                    out[k, r, c] = t if t > m else m
        return out

except ImportError:  # pragma: no cover
    _king_bfs_numba = None
    _base_numba = None


def _king_bfs_python(free: np.ndarray, gr: int, gc: int) -> np.ndarray:
    h, w = free.shape
    dist = np.full((h, w), -1, np.int64)
    fl = free.tolist()
    dl = dist.tolist()
    dl[gr][gc] = 0
    q = deque([(gr, gc)])
    while q:
        r, c = q.popleft()
        nd = dl[r][c] + 1
        for r2 in (r - 1, r, r + 1):
            if 0 <= r2 < h:
                row, drow = fl[r2], dl[r2]
                for c2 in (c - 1, c, c + 1):
                    if 0 <= c2 < w and row[c2] and drow[c2] < 0:
                        drow[c2] = nd
                        q.append((r2, c2))
    return np.asarray(dl, dtype=np.int64)


def king_distance(occupancy: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """``d8``: 8-connected breadth-first distance (corner cutting allowed) from ``goal`` over free cells.

    Returns an int64 ``(H, W)`` array, ``-1`` on blocked cells and on cells the goal cannot be reached
    from. Compiled with numba when it is installed (about 1 ms on 256x256), pure Python otherwise.

    >>> import numpy as np
    >>> occ = np.array([[0, 1, 0], [0, 1, 0], [0, 0, 0]], bool)
    >>> king_distance(occ, (0, 0)).tolist()
    [[0, -1, 4], [1, -1, 3], [2, 2, 3]]
    """
    free = ~np.asarray(occupancy, dtype=bool)
    gr, gc = int(goal[0]), int(goal[1])
    if not (0 <= gr < free.shape[0] and 0 <= gc < free.shape[1]) or not free[gr, gc]:
        raise ValueError(f"goal cell {(gr, gc)} is outside the map or blocked")
    if _king_bfs_numba is not None:
        return _king_bfs_numba(np.ascontiguousarray(free), gr, gc)
    return _king_bfs_python(free, gr, gc)


def stopping_time_table(max_speed: int, max_accel: int, reach: int, end_speed: int = 0) -> np.ndarray:
    """``T[d, s]``: the least steps that cover distance ``d`` and end at speed ``end_speed`` (0: stop),
    from speed ``s``.

    The 1-D relaxation of the module docstring: a step picks a speed ``s'`` with
    ``|s' - s| <= max_accel`` and ``0 <= s' <= max_speed`` and covers at most ``s'``; the motion ends
    at distance 0 and speed ``end_speed``. Shape ``(reach + 1, max_speed + 1)``, exact: value iteration over the
    first ``4 * max_speed * (max_speed + 1)`` distances, then ``T[d] = T[d - max_speed] + 1`` (past the
    distance needed to reach top speed and stop, one more step at top speed is the cheapest way to
    cover ``max_speed`` more). The recurrence is checked on the computed prefix here, and against
    value iteration to ``d = 2000`` in the tests.

    >>> stopping_time_table(2, 1, 5)[:, 0].tolist()  # from rest: speeds 1, 2, 1, 1, 0 cover 5
    [0.0, 2.0, 3.0, 4.0, 4.0, 5.0]
    """
    if max_speed < 1 or max_accel < 1 or reach < 0:
        raise ValueError("max_speed and max_accel must be >= 1 and reach >= 0")
    if not 0 <= end_speed <= max_speed:
        raise ValueError(f"end_speed must be in [0, max_speed={max_speed}], got {end_speed}")
    vm = int(max_speed)
    prefix = min(int(reach), 4 * vm * (vm + 1))
    t = _value_iteration(vm, int(max_accel), max(prefix, 2 * vm), int(end_speed))
    if reach + 1 <= len(t):
        return t[: reach + 1]
    tail = t[-vm:]
    if not np.array_equal(tail, t[-2 * vm : -vm] + 1.0):  # pragma: no cover - a proof obligation
        raise AssertionError("internal: the stopping-time table is not periodic where it must be")
    d = np.arange(len(t), reach + 1)
    k = (d - (len(t) - vm)) // vm  # top-speed steps added to a distance of the last block
    return np.concatenate([t, t[d - k * vm] + k[:, None]])


def _value_iteration(max_speed: int, max_accel: int, reach: int, end_speed: int = 0) -> np.ndarray:
    t = np.full((reach + 1, max_speed + 1), np.inf)
    t[0, end_speed] = 0.0
    d = np.arange(reach + 1)
    while True:
        new = t.copy()
        for s2 in range(max_speed + 1):
            # arriving at speed s2 leaves distance max(0, d - s2): value T[that, s2]
            via = t[np.maximum(d - s2, 0), s2] + 1.0
            lo, hi = max(0, s2 - max_accel), min(max_speed, s2 + max_accel)
            new[:, lo : hi + 1] = np.minimum(new[:, lo : hi + 1], via[:, None])
        if np.array_equal(new, t):
            return t
        t = new


class ObstacleAwareBound(Heuristic):
    """``max(h_adm, T(d8, |v|_inf))``: the double integrator's minimum-time bound that sees obstacles.

    The strongest cheap admissible bound we know for :class:`~learnheur_kinodynamic.DoubleIntegrator`
    (the module docstring proves it admissible and consistent); a practitioner's first alternative to
    learning. Binding costs one breadth-first search over the map's cells per goal, cached on the
    problem. Forward direction only (it bounds the cost *to* the goal).

    >>> import numpy as np
    >>> from learnheur_kinodynamic import DoubleIntegrator
    >>> di = DoubleIntegrator(size=5, max_speed=2)
    >>> occ = np.zeros((5, 5), bool); occ[:4, 2] = True   # a wall with a gap at the bottom
    >>> p = di.problem(occ, (0, 0), (0, 4))
    >>> di.lower_bound(p, p.start, p.goal), ObstacleAwareBound().bind(di, p)([p.start])[0]
    (4.0, 6.0)
    """

    admissible = True
    consistent = True
    name = "obstacle-aware"

    def bind(self, domain, problem, *, direction: str = "forward"):
        if direction != "forward":
            raise ValueError("the obstacle-aware bound estimates the cost to the goal: use it forward")
        field = domain.obstacle_bound_field(problem)
        lower = domain.lower_bound_to(problem, problem.goal)
        vm, nv = domain.max_speed, 2 * domain.max_speed + 1
        fl = field.tolist()

        def one(s) -> float:
            a = lower(s)
            b = fl[(s[2] + vm) * nv + s[3] + vm][s[0]][s[1]]
            return a if a > b else b

        return with_scalar(lambda states: [one(s) for s in states], one)

    def array_form(self, domain, problem, graph, *, direction="forward"):
        if direction != "forward":
            return None
        from learnheur.search.compiled import INDEXED, ArrayHeuristic, field_positions

        # max(h_adm, T) per (velocity slot, cell), read at each node's slot: no gather over the nodes
        table = domain.obstacle_bound_slots(problem)
        h, w = domain.size
        pos = field_positions(domain, graph, (len(table) // (h * w), h, w))
        return ArrayHeuristic(INDEXED, table=table, index=pos)

    def __repr__(self) -> str:
        return "ObstacleAwareBound()"

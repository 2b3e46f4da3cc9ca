"""A traffic-aware bound for :class:`~learnheur_driving.highway.Highway`: the car in every lane at once.

``h_adm`` of ``Highway-v0`` ignores the traffic. This module's bound keeps it, and drops only which
lane the car is in: one cheap backward pass over ``(t, s, v)`` per problem.

Why it is admissible and consistent
-----------------------------------
The relaxation has states ``(t, s, v)`` and the real accelerations; a relaxed move from ``(t, s, v)``
with ``v' = v + a`` is allowed when *some* lane holds the whole move: its sweep (or, with
``substeps``, its footprint at each instant) is free in that lane. It ends in the region when some
lane has a region cell at ``s'`` and ``t + 1`` and ``v'`` lie in the windows, and costs 1. Every real
move uses one lane for the whole move (a lane change both, each of which holds it), so it is a relaxed
move of cost at most its own. Hence the relaxation's exact cost-to-go ``R(t, s, v)`` never exceeds
the real cost (**admissible**) and satisfies ``R(x) <= 1 + R(x') <= c(x, x') + R(x')`` on every real
move (**consistent**). States from which the relaxation cannot arrive get ``horizon``: they cannot
arrive for real either, and neither can their successors, so the constant keeps both properties.
``R`` is at least ``h_adm`` (its relaxation is coarser), and takes the traffic into account where it
closes every lane at once.
"""

from __future__ import annotations

import numpy as np

from learnheur.heuristics.base import Heuristic, with_scalar
from learnheur_driving.highway import GOAL, _footprint

__all__ = ["CACHE_KEY", "AnyLaneBound", "any_lane_table"]

#: Where :func:`any_lane_table` keeps its table in a problem's cache.
CACHE_KEY = "highway.any_lane"

try:  # pragma: no cover - exercised when numba is installed
    import numba

    @numba.njit(cache=True, nogil=True)
    def _any_lane_numba(pre, cells, window, lanes, max_brake, max_accel, max_speed, ego_length, out):
        # the numpy pass of any_lane_table, state by state (the same values; tested): out comes as inf
        t_lo, t_hi, v_lo, v_hi = window[0], window[1], window[2], window[3]
        horizon, g, nv = out.shape
        road = len(cells)
        for t in range(horizon - 2, -1, -1):
            in_time = t_lo <= t + 1 <= t_hi
            for s in range(g):
                a = max(s - ego_length + 1, 0)
                for v in range(nv):
                    best = np.inf
                    for acc in range(-max_brake, max_accel + 1):
                        v2 = v + acc
                        if v2 < 0 or v2 > max_speed:
                            continue
                        s2 = s + v2
                        b = min(s2, road - 1)
                        held = False
                        for lane in range(lanes):
                            if (
                                pre[t, lane, b + 1] == pre[t, lane, a]
                                and pre[t + 1, lane, b + 1] == pre[t + 1, lane, a]
                            ):
                                held = True
                                break
                        if not held:
                            continue
                        if cells[b] and in_time and v_lo <= v2 <= v_hi:
                            val = 1.0
                        elif s2 < g:
                            val = 1.0 + out[t + 1, s2, v2]
                        else:
                            continue
                        if val < best:
                            best = val
                    out[t, s, v] = best
        return out

except ImportError:  # pragma: no cover
    _any_lane_numba = None


def any_lane_table(domain, problem) -> np.ndarray:
    """``R(t, s, v)`` of the module docstring, ``(horizon, goal_distance, max_speed + 1)`` float64,
    ``horizon`` where the relaxation cannot arrive; cached on the problem."""
    made = problem.cache.get(CACHE_KEY)
    if made is not None:
        return made
    hw = domain
    T, G, V, R = hw.horizon, hw.goal_distance, hw.max_speed + 1, hw.road
    cells = problem.context["goal_cells"].any(axis=0)  # (road,): a region cell in some lane
    t_lo, t_hi, v_lo, v_hi = (int(x) for x in problem.context["goal_window"])
    pre = hw._prefix(problem).astype(np.int64)
    sub = hw._substep_prefix(problem).astype(np.int64) if hw.substeps is not None else None
    s = np.arange(G)[:, None]
    v = np.arange(V)[None, :]
    out = np.full((T, G, V), np.inf)
    if sub is None and _any_lane_numba is not None:  # compiled: 0.2 ms against 16 on the default road
        window = np.array([t_lo, t_hi, v_lo, v_hi], dtype=np.int64)
        _any_lane_numba(
            pre, cells, window, hw.lanes, hw.max_brake, hw.max_accel, hw.max_speed, hw.ego_length, out
        )
        table = np.where(np.isfinite(out), out, float(T))
        problem.cache[CACHE_KEY] = table
        return table

    def free(p, lane, a, b):
        a, b = np.maximum(a, 0), np.minimum(b, R - 1)
        return p[lane, b + 1] == p[lane, a]

    for t in range(T - 2, -1, -1):
        best = np.full((G, V), np.inf)
        for acc in range(-hw.max_brake, hw.max_accel + 1):
            v2 = v + acc
            ok_v = (v2 >= 0) & (v2 <= hw.max_speed)
            v2c = np.clip(v2, 0, hw.max_speed)
            s2 = s + v2c  # (G, V)
            rear = s - hw.ego_length + 1
            some_lane = np.zeros((G, V), dtype=bool)
            for lane in range(hw.lanes):
                if sub is None:
                    held = free(pre[t], lane, rear, s2) & free(pre[t + 1], lane, rear, s2)
                else:
                    held = np.ones((G, V), dtype=bool)
                    for j in range(hw.substeps + 1):
                        lo, hi = _footprint(s, v2c, j, hw.substeps, hw.ego_length)
                        held &= free(sub[t, j], lane, lo, hi)
                some_lane |= held
            valid = ok_v & some_lane
            arrive = (
                valid & cells[np.minimum(s2, R - 1)] & (t_lo <= t + 1 <= t_hi) & (v2c >= v_lo) & (v2c <= v_hi)
            )
            inside = valid & ~arrive & (s2 < G)
            nxt = np.where(inside, out[t + 1][np.minimum(s2, G - 1), v2c], np.inf)
            best = np.minimum(best, np.where(arrive, 1.0, 1.0 + nxt))
        out[t] = best
    table = np.where(np.isfinite(out), out, float(T))
    problem.cache[CACHE_KEY] = table
    return table


class AnyLaneBound(Heuristic):
    """``Highway-v0``'s traffic-aware admissible and consistent bound: the exact cost-to-go of the car
    allowed in every lane at once (the module docstring proves both properties).

    One backward pass over ``(t, s, v)`` per problem, cached on it; forward direction only. It is
    never below ``h_adm`` and beats it where the traffic closes every lane at once, or where the
    region can only be reached by waiting for a gap."""

    admissible = True
    consistent = True
    name = "any-lane"

    def bind(self, domain, problem, *, direction: str = "forward"):
        if direction != "forward":
            raise ValueError("the any-lane bound estimates the cost to the goal region: use it forward")
        table = any_lane_table(domain, problem)

        def one(x) -> float:
            return 0.0 if x == GOAL else float(table[x[0], x[1], x[3]])

        return with_scalar(lambda states: [one(x) for x in states], one)

    def array_form(self, domain, problem, graph, *, direction="forward"):
        if direction != "forward":
            return None
        from learnheur.search.compiled import TABLE, ArrayHeuristic

        return ArrayHeuristic(TABLE, table=domain.node_table(problem, any_lane_table(domain, problem)))

    def __repr__(self) -> str:
        return "AnyLaneBound()"

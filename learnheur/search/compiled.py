"""The engine's compiled fast path: the same best-first loop over integer node ids, in numba.

A domain opts in by describing a problem as an :class:`ArrayGraph` (CSR adjacency in the same
neighbour order as its ``successors``, plus node coordinates); a heuristic opts in by giving an
:class:`ArrayHeuristic` (a closed-form lattice metric on the coordinates, or a precomputed value per
node). :func:`learnheur.search.best_first` then runs this loop instead of the Python one. The two
paths implement the same algorithm step for step (same priorities, same tie-breaking, same
re-opening and stopping rules), so they return identical results; the test suite checks it.

numba is optional (``pip install "learnheur[fast]"``); without it every search takes the Python path.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Hashable, Iterator, Mapping
from typing import Any

import numpy as np

__all__ = ["ArrayGraph", "ArrayHeuristic", "Outcome", "available", "components", "run"]

try:  # pragma: no cover - exercised when numba is installed
    import numba

    _NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    _NUMBA = False

#: Heuristic kinds understood by the compiled loop.
ZERO, OCTILE, TABLE, INDEXED, LANDMARK, LANDMARK_DIRECTED = 0, 1, 2, 3, 4, 5

#: Status codes the compiled loops return: the target was closed; the reachable space was exhausted;
#: the node limit was reached; an array ran out of room (the caller retries with more); the bucket
#: loop met a case it leaves to the heap loop (a closed node got cheaper: re-opening).
FOUND, UNREACHABLE, NODE_LIMIT, OUT_OF_ROOM, HAND_OVER = 0, 1, 2, 3, 4


def available() -> bool:
    """Whether the compiled path can run (numba is importable)."""
    return _NUMBA


def derived(graph, key: str, build):
    """``build()``, computed once per graph and kept with it: arrays that depend on the graph alone
    (the field position of each node, say), which every goal's heuristic table reuses."""
    value = graph.__dict__.get(key)
    if value is None:
        value = graph.__dict__[key] = build()
    return value


def flat_positions(slot, row, col, shape) -> np.ndarray:
    """``(slot * H + row) * W + col`` for each state of a ``(V, H, W)`` field, ``V * H * W`` (the
    outside slot) where ``slot < 0``: :meth:`Domain.field_positions`'s default, in one pass."""
    slot, row, col = (np.asarray(a, dtype=np.int64) for a in (slot, row, col))
    v, h, w = (int(x) for x in shape)
    if _NUMBA:
        return _flat_positions_numba(slot, row, col, h, w, v * h * w, np.empty(len(slot), np.int64))
    return np.where(slot < 0, v * h * w, (slot * h + row) * w + col)


def field_positions(domain, graph, shape) -> np.ndarray:
    """Each node's flat position in a ``(V, H, W)`` field of ``domain``
    (:meth:`Domain.field_positions` of its coordinates), made once per graph and kept with it. A
    node the field does not hold (an absorbing goal state, whose cost-to-go is 0 by ``field_index``'s
    contract) gets ``V * H * W``, the *outside slot* one past the field: a table in the field's
    layout with one more entry, 0, there (what :func:`clipped_field` makes) is read at these
    positions for every node (``INDEXED``)."""
    shape = tuple(int(x) for x in shape)
    return derived(graph, f"_field_positions{shape}", lambda: domain.field_positions(graph.coords, shape))


def max_of_takes(a: np.ndarray, ia: np.ndarray, b: np.ndarray, ib: np.ndarray) -> np.ndarray:
    """``np.maximum(a.take(ia), b.take(ib))`` in one compiled pass (flat ``a`` and ``b``; float64):
    a table gathered from two small per-goal tables at positions made once per graph, as
    DoubleIntegrator-v0's ``h_adm`` (1.4 against 8.0 ms for its 1.35 million states on 256x256)."""
    a = np.ascontiguousarray(a, dtype=np.float64).ravel()
    b = np.ascontiguousarray(b, dtype=np.float64).ravel()
    if _NUMBA:
        return _max_of_takes_numba(a, ia, b, ib, np.empty(len(ia), np.float64))
    return np.maximum(a.take(ia), b.take(ib))


def landmark_bound(
    to_: np.ndarray, from_: np.ndarray, target: int, forward: bool, out: np.ndarray, scale: float = 1.0
) -> np.ndarray:
    """Raise ``out`` (one float64 per node, ``h_adm`` say) to the landmark bound times ``scale``
    (``> 0``; weighted A*'s weight), in place, in one pass.

    ``to_[v, i]`` / ``from_[v, i]``: exact cost from node ``v`` to landmark ``i`` / from it to ``v``
    (``inf``: no path; the same array on a reversible graph). Forward (the cost from ``v`` to
    ``target``): ``max_i max(to_[v, i] - to_[target, i], from_[target, i] - from_[v, i])``; backward
    (from ``target`` to ``v``): ``max_i max(to_[target, i] - to_[v, i], from_[v, i] - from_[target, i])``.
    A term that is ``inf - inf`` says nothing and is skipped. See
    :class:`learnheur.heuristics.DifferentialHeuristic` for why it is admissible.
    """
    if _NUMBA:
        _landmark_bound_numba(to_, from_, to_ is from_, int(target), bool(forward), out, float(scale))
        return out
    with np.errstate(invalid="ignore"):
        sign = float(scale) if forward else -float(scale)
        a = sign * (to_.astype(np.float64) - to_[target])
        b = sign * (from_[target].astype(np.float64) - from_)
        best = np.fmax.reduce(np.fmax(a, b), axis=1) if to_.shape[1] else np.full(len(out), -np.inf)
    np.fmax(out, best, out=out)  # NaN (no landmark says anything) leaves out as it is
    return out


def clipped_field(out, box, base, factor, eps) -> tuple[np.ndarray, int, bool]:
    """A learned field clipped to its base in the field's own layout: ``clip(factor * f, b, eps * b)``
    at every ``(slot, row, column)``, flat float64, for an ``INDEXED`` heuristic.

    ``base`` is the ``(V, H, W)`` base; ``out`` the model's output, ``(V, H, W)`` or, with ``box =
    (r0, r1, c0, c1)``, over those rows and columns only, the field being the base outside them (so
    there the value is ``clip(factor * b, b, eps * b)``). The table has ``V * H * W + 1`` entries:
    the last, the outside slot of :func:`field_positions`, is 0 (the states the field does not hold
    are goal states). One pass over the field's cells, with no full-map copy of the field and no
    gather at every node: 2.6 ms for the 1.6 million slots of a 256x256 ``DoubleIntegrator-v0`` map.
    Returns ``(table, bad, whole)``: ``bad`` the flat position of the first non-finite inflated value
    (``-1`` if none), ``whole`` whether every base value is a whole number below ``2**24`` (so that a
    float32 base equals the float64 bound it was made from, where that bound is whole).
    """
    base = np.ascontiguousarray(base)
    v, h, w = base.shape
    r0, r1, c0, c1 = (0, h, 0, w) if box is None else (int(b) for b in box)
    if out.shape != (v, r1 - r0, c1 - c0):
        raise ValueError(f"the model's output has shape {out.shape}, not the box's {(v, r1 - r0, c1 - c0)}")
    table = np.empty(v * h * w + 1, np.float64)
    table[-1] = 0.0  # the outside slot
    if _NUMBA:
        bad, whole = _clipped_box_numba(
            np.ascontiguousarray(out), r0, r1, c0, c1, base, float(factor), float(eps), table
        )
        return table, int(bad), bool(whole)
    val = base.astype(np.float64) * factor
    val[:, r0:r1, c0:c1] = out * np.float64(factor)
    lo = base.astype(np.float64)
    broken = ~np.isfinite(val)
    bad = int(np.flatnonzero(broken.ravel())[0]) if broken.any() else -1
    np.minimum(np.maximum(val, lo), eps * lo, out=table[:-1].reshape(v, h, w))
    whole = bool(np.array_equal(lo, np.rint(lo)) and np.abs(lo).max(initial=0) < 2**24)
    return table, bad, whole


if _NUMBA:  # pragma: no branch

    @numba.njit(cache=True, nogil=True)
    def _max_of_takes_numba(a, ia, b, ib, out):  # pragma: no cover
        for i in range(len(ia)):
            x = a[ia[i]]
            y = b[ib[i]]
            out[i] = x if x > y else y
        return out

    @numba.njit(cache=True, nogil=True)
    def _landmark_bound_numba(to_, from_, same, target, forward, out, scale):  # pragma: no cover
        n, k = to_.shape
        tt = to_[target].copy()
        tf = from_[target].copy()
        sign = scale if forward else -scale
        for v in range(n):
            best = out[v]
            if same:  # reversible: both terms are |D(v) - D(target)|, one read a landmark
                for i in range(k):
                    x = scale * abs(np.float64(to_[v, i]) - tt[i])
                    if x > best:  # False for NaN (inf - inf): that landmark says nothing
                        best = x
            else:
                for i in range(k):
                    x = sign * (np.float64(to_[v, i]) - tt[i])
                    y = sign * (np.float64(tf[i]) - from_[v, i])
                    if x > best:
                        best = x
                    if y > best:
                        best = y
            out[v] = best

    @numba.njit(cache=True, nogil=True)
    def _flat_positions_numba(slot, r, c, h, w, outside_slot, pos):  # pragma: no cover
        for i in range(len(slot)):
            pos[i] = outside_slot if slot[i] < 0 else (slot[i] * h + r[i]) * w + c[i]
        return pos

    @numba.njit(cache=True, nogil=True)
    def _clipped_box_numba(out, r0, r1, c0, c1, base, factor, eps, table):  # pragma: no cover
        nv, h, w = base.shape
        bad = -1
        whole = True
        i = 0
        for k in range(nv):
            for r in range(h):
                inside_row = r0 <= r < r1
                for c in range(w):
                    lo = np.float64(base[k, r, c])
                    if whole and not (abs(lo) < 16777216.0 and lo == np.floor(lo)):
                        whole = False
                    if inside_row and c0 <= c < c1:
                        v = np.float64(out[k, r - r0, c - c0]) * factor
                        if not np.isfinite(v):
                            if bad < 0:
                                bad = i
                            v = 0.0
                    else:
                        v = lo * factor
                    hi = eps * lo
                    table[i] = hi if v > hi else (lo if v < lo else v)
                    i += 1
        return bad, whole


@dataclasses.dataclass
class ArrayGraph:
    """A problem as arrays: nodes ``0..n-1``, CSR transitions, and one coordinate row per node.

    ``indices[indptr[i]:indptr[i+1]]`` are the nodes one transition away from node ``i`` (successors
    for a forward graph, predecessors for a backward one), in the order the domain yields them, with
    costs ``costs[...]``. ``coords[i]`` is node ``i`` as the domain's state array; ``node_of`` maps a
    state key to its node id.
    """

    indptr: np.ndarray
    indices: np.ndarray
    costs: np.ndarray
    coords: np.ndarray
    #: callable: state -> node id, or -1 (or an exception) for every state that
    #: ``Domain.validate_state`` refuses: a start and goal that are nodes need no other check
    node_of: Any
    state_of: Any  # callable: node id -> state
    #: The same graph as index arithmetic on a grid (:class:`learnheur.search.lattice.Lattice`), when
    #: it is one: the engine then runs the lattice loops, which give the same results faster.
    lattice: Any = None
    #: Optional: node ids (an int array) -> list of states, faster than ``state_of`` one by one.
    states_of: Any = None
    #: Optional: an ``(m, d)`` integer array of states -> their node ids, ``-1`` exactly where
    #: ``Domain.validate_state`` would refuse the state (the batch engine's vectorised check).
    nodes_of: Any = None

    def states(self, nodes: np.ndarray) -> list:
        """The states of ``nodes`` (an array of node ids), in order."""
        if self.states_of is not None and len(nodes) > 32:  # vectorised pays from a few dozen on
            return self.states_of(nodes)
        state_of = self.state_of
        return [state_of(v) for v in nodes.tolist()]


@dataclasses.dataclass
class ArrayHeuristic:
    """A heuristic the compiled loop evaluates itself.

    ``kind == ZERO``: 0. ``kind == OCTILE``: ``dx + dy + k * min(dx, dy)`` between a node's first
    two coordinates and ``target`` (``k = 0`` Manhattan, ``k = sqrt(2) - 2`` octile, ``k = -1``
    Chebyshev). ``kind == TABLE``: ``table[node]``. ``kind == INDEXED``: ``table[index[node]]``, a
    table over another index space that several nodes, or none, may share, read at positions
    ``index`` made once per graph: a map-shaped field clipped in its own ``(V, H, W)`` layout, which
    then needs no gather over every node per goal (the CSR loop reads it where it generates a node;
    the lattice and batch loops take :meth:`as_table`). ``kind == LANDMARK``: the ``OCTILE`` value,
    raised to ``max_i |D[node, i] - D[self.node, i]|`` over the landmark distances of a reversible
    graph, packed per map in ``table`` (:func:`landmark_table`), computed where a node is generated:
    no pass over every node per goal. ``kind == LANDMARK_DIRECTED`` (the CSR loop only): a base per
    node (``table[node]``, or ``table[index[node]]`` with an ``index``) raised to the landmark terms
    of a directed graph, ``to_`` and ``from_`` distances packed in ``lm``
    (:func:`directed_landmark_table`), forward (``k > 0``: towards ``node``) or backward (``k < 0``:
    from it), the terms times ``|k|`` (1, or weighted A*'s weight, the base then weighted alike). The loops evaluate both landmark kinds only for searches whose target is ``self.node``
    (any other search takes :meth:`as_table`).
    """

    kind: int
    k: float = 0.0
    target: tuple[float, float] = (0.0, 0.0)
    table: np.ndarray | None = None
    index: np.ndarray | None = None
    node: int = -1
    lm: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.index is not None and self.kind not in (INDEXED, LANDMARK_DIRECTED):
            raise ValueError("only an INDEXED (or LANDMARK_DIRECTED) heuristic takes an index")
        if self.kind == INDEXED and self.index is None:
            raise ValueError("an INDEXED heuristic takes an index")
        if self.kind == LANDMARK and (self.table is None or self.node < 0):
            raise ValueError("a LANDMARK heuristic takes a packed landmark table and its target node")
        if self.kind == LANDMARK_DIRECTED and (self.table is None or self.lm is None or self.node < 0):
            raise ValueError("a LANDMARK_DIRECTED heuristic takes a base table, a packed landmark table and its target node")

    def values(self, coords: np.ndarray) -> np.ndarray:
        """The heuristic for every node at once (vectorised)."""
        if self.kind == ZERO:
            return np.zeros(len(coords))
        if self.kind == TABLE:
            return np.asarray(self.table, dtype=np.float64)
        if self.kind == INDEXED:
            return np.asarray(self.table, dtype=np.float64).take(self.index)
        if self.kind == LANDMARK_DIRECTED:
            base = np.asarray(self.table, dtype=np.float64)
            out = base.take(self.index) if self.index is not None else base.copy()
            to_, from_ = directed_landmark_rows(self.lm)
            return landmark_bound(to_, from_, self.node, self.k > 0, out, abs(self.k))
        dx = np.abs(coords[:, 0] - self.target[0])
        dy = np.abs(coords[:, 1] - self.target[1])
        out = dx + dy + self.k * np.minimum(dx, dy)
        if self.kind == LANDMARK:
            d = landmark_rows(self.table)
            landmark_bound(d, d, self.node, True, out)
        return out

    def as_table(self, coords: np.ndarray | None = None) -> ArrayHeuristic:
        """This heuristic with an ``INDEXED`` table gathered to one value per node (``TABLE``), and a
        ``LANDMARK`` one evaluated at every node when given the graph's ``coords`` (without them it
        stays as it is: the loops evaluate it); any other kind as it is."""
        if self.kind in (LANDMARK, LANDMARK_DIRECTED):
            return self if coords is None else ArrayHeuristic(TABLE, table=self.values(coords))
        if self.kind != INDEXED:
            return self
        return ArrayHeuristic(TABLE, table=np.asarray(self.table, dtype=np.float64).take(self.index))


def landmark_table(distances: np.ndarray) -> np.ndarray:
    """Landmark distances ``(n, k)`` of a reversible graph packed for the ``LANDMARK`` kind: the rows
    as one float64 array, then ``k`` (the loops read the count from the last entry)."""
    d = np.asarray(distances, dtype=np.float64)
    n, k = d.shape
    out = np.empty(n * k + 1, np.float64)
    out[:-1] = d.ravel()
    out[-1] = k
    return out


def landmark_rows(table: np.ndarray) -> np.ndarray:
    """The ``(n, k)`` distances of a :func:`landmark_table` (a view)."""
    k = int(table[-1])
    return table[:-1].reshape(-1, k)


def directed_landmark_table(to_: np.ndarray, from_: np.ndarray) -> np.ndarray:
    """A directed graph's landmark distances ``to_`` and ``from_`` (``(n, k)`` each, one dtype) packed
    for ``LANDMARK_DIRECTED``: both row-major, then ``k``."""
    n, k = to_.shape
    out = np.empty(2 * n * k + 1, to_.dtype)
    out[: n * k] = to_.ravel()
    out[n * k : 2 * n * k] = from_.ravel()
    out[-1] = k
    return out


def directed_landmark_rows(lm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``to_`` and ``from_`` views of a :func:`directed_landmark_table`."""
    k = int(lm[-1])
    n = (len(lm) - 1) // (2 * k)
    return lm[: n * k].reshape(n, k), lm[n * k : 2 * n * k].reshape(n, k)


def closed_form(forms) -> tuple | None:
    """``(kind, k, xy)`` when every :class:`ArrayHeuristic` of ``forms`` is one closed form (zero, or
    one lattice metric towards per-form targets ``xy``, an ``(m, 2)`` array), else ``None``: what the
    batch loop evaluates itself."""
    if not forms or any(f is None or f.kind not in (ZERO, OCTILE) for f in forms):
        return None
    if len({(f.kind, float(f.k)) for f in forms}) != 1:
        return None
    return forms[0].kind, float(forms[0].k), np.array([f.target for f in forms], dtype=np.float64)


if _NUMBA:

    @numba.njit(cache=True, nogil=True, inline="always")
    def _h(hkind, hk, tx, ty, table, index, coords, v, tnode, lm):
        if hkind == ZERO:
            return 0.0
        if hkind == TABLE:
            return table[v]
        if hkind == INDEXED:
            return table[index[v]]
        if hkind == LANDMARK_DIRECTED:
            return _directed_landmark_h(lm, v, tnode, table[index[v]] if len(index) > 1 else table[v], hk)
        dx = abs(coords[v, 0] - tx)
        dy = abs(coords[v, 1] - ty)
        h = dx + dy + hk * (dx if dx < dy else dy)
        if hkind == LANDMARK:
            return _landmark_h(table, v, tnode, h)
        return h

    @numba.njit(cache=True, nogil=True, inline="always")
    def _directed_landmark_h(lm, v, tnode, h, sign):
        """``max(h, sign * (to[v] - to[t]), sign * (from[t] - from[v]))`` over the landmarks of a
        :func:`directed_landmark_table` (NaN terms skipped)."""
        k = np.int64(lm[len(lm) - 1])
        nk = ((len(lm) - 1) // (2 * k)) * k
        a = np.int64(v) * k
        b = np.int64(tnode) * k
        for i in range(k):
            x = sign * (np.float64(lm[a + i]) - lm[b + i])
            y = sign * (np.float64(lm[nk + b + i]) - lm[nk + a + i])
            if x > h:
                h = x
            if y > h:
                h = y
        return h

    @numba.njit(cache=True, nogil=True, inline="always")
    def _landmark_h(table, v, tnode, h):
        """``max(h, max_i |D[v, i] - D[tnode, i]|)`` over a :func:`landmark_table` (NaN terms, from
        two unreachable ends, are skipped)."""
        k = np.int64(table[len(table) - 1])
        a = np.int64(v) * k
        b = np.int64(tnode) * k
        for i in range(k):
            x = abs(table[a + i] - table[b + i])
            if x > h:
                h = x
        return h

    @numba.njit(cache=True, nogil=True, inline="always")
    def _before(fa, ga, ia, fb, gb, ib):
        """Whether entry a comes off OPEN before entry b: smaller f, then larger g, then the later push."""
        return fa < fb or (fa == fb and (ga > gb or (ga == gb and ia > ib)))

    @numba.njit(cache=True, nogil=True, inline="always")
    def _put(hp, i, f, g, pid, node):
        """Write one heap slot: keys ``(f, g, push id)`` and the node."""
        hp[i, 0] = f
        hp[i, 1] = g
        hp[i, 2] = pid
        hp[i, 3] = node

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def _loop(
        indptr,
        indices,
        costs,
        coords,
        hkind,
        hk,
        tx,
        ty,
        table,
        index,
        lm,
        root,
        target,
        weight,
        prolong,
        limit,
        reopen,
        rel,
        close_list,
        hp,
        g,
        parent,
        closed,
        last_close,
        reach_list,
    ):
        # g, parent, closed and last_close come clean (inf, -1, False, -1: a CSRWorkspace), reach_list
        # with room for every node; the caller resets the entries of the nodes reached afterwards.
        # close_list and hp (a (cap, 4) array) are scratch with room for cap closings and pushes.
        # The binary heap holds its keys inline (f, g, push id) next to the node, so a sift reads
        # neighbouring memory instead of following entry ids. Push ids grow with every push, so "pushed
        # later" is "larger id": the tie-break needs no counter of its own. Arrays are sized once
        # (reassigning them inside the loop costs numba dearly); when the search needs more room the loop
        # returns status 3 and the caller runs it again with larger arrays.
        cap = min(len(close_list), len(hp))  # hp: one row per heap slot: f, g, push id, node

        n_pushed = 1
        _put(hp, 0, weight * _h(hkind, hk, tx, ty, table, index, coords, root, target, lm), 0.0, 0, root)
        size = 1
        g[root] = 0.0
        reach_list[0] = root
        n_reached = 1
        expanded = 0
        reopened = 0
        n_closed = 0
        n_events = 0
        closed_at_target = -1
        stop_at = np.inf
        status = UNREACHABLE
        while size > 0:
            k = np.int64(hp[0, 3])
            gtop = hp[0, 1]
            size -= 1
            if size > 0:  # sift the last entry down from the root (hole method, its keys in registers)
                fm = hp[size, 0]
                gm = hp[size, 1]
                im = hp[size, 2]
                nm = hp[size, 3]
                i = 0
                while True:
                    c = 2 * i + 1
                    if c >= size:
                        break
                    if c + 1 < size and _before(
                        hp[c + 1, 0], hp[c + 1, 1], hp[c + 1, 2], hp[c, 0], hp[c, 1], hp[c, 2]
                    ):
                        c += 1
                    if _before(hp[c, 0], hp[c, 1], hp[c, 2], fm, gm, im):
                        _put(hp, i, hp[c, 0], hp[c, 1], hp[c, 2], hp[c, 3])
                        i = c
                    else:
                        break
                _put(hp, i, fm, gm, im, nm)
            if closed[k]:
                continue
            gk = g[k]
            if gtop > gk:
                continue
            if expanded >= limit:
                status = NODE_LIMIT
                break
            closed[k] = True
            n_closed += 1
            if n_events == cap:
                status = OUT_OF_ROOM
                break
            close_list[n_events] = k
            last_close[k] = n_events
            n_events += 1
            expanded += 1
            if k == target and closed_at_target < 0:
                closed_at_target = n_closed
                stop_at = prolong * closed_at_target
            if n_closed >= stop_at:
                break
            for e in range(indptr[k], indptr[k + 1]):
                v = indices[e]
                g2 = gk + costs[e]
                old = g[v]
                if old != np.inf:
                    if g2 >= old - rel * (1.0 + old):
                        continue
                    if closed[v]:
                        if not reopen:
                            continue
                        closed[v] = False
                        n_closed -= 1
                        reopened += 1
                else:
                    reach_list[n_reached] = v
                    n_reached += 1
                g[v] = g2
                parent[v] = k
                if n_pushed == cap:
                    status = OUT_OF_ROOM
                    break
                f = g2 + weight * _h(hkind, hk, tx, ty, table, index, coords, v, target, lm)
                new = n_pushed
                n_pushed += 1
                i = size
                size += 1
                while i > 0:  # sift up (hole method); the new entry is the latest push, so it wins ties
                    p = (i - 1) >> 1
                    if f < hp[p, 0] or (f == hp[p, 0] and g2 >= hp[p, 1]):
                        _put(hp, i, hp[p, 0], hp[p, 1], hp[p, 2], hp[p, 3])
                        i = p
                    else:
                        break
                _put(hp, i, f, g2, new, v)
            if status == OUT_OF_ROOM:
                break
        if closed_at_target >= 0 and status != 3:
            status = FOUND
        return (
            status,
            g,
            parent,
            closed,
            reach_list[:n_reached],
            close_list[:n_events],
            last_close,
            expanded,
            n_pushed - 1,
            reopened,
            closed_at_target,
        )

    @numba.njit(cache=True, nogil=True)
    def _bucket_sort(head, bucket, eg, nxt, keys, order, count):
        """Order one bucket's list by g descending, then entry id descending (the heap's tie rule).

        The list runs latest push first, so a counting sort on g that keeps list order within equal
        g gives exactly that order, in time linear in the entries and the g range; a bucket whose g
        values are spread thin is sorted by comparison instead."""
        m = 0
        e = head[bucket]
        glo = np.int32(2**31 - 1)
        ghi = np.int32(-1)
        while e >= 0:
            order[m] = e
            m += 1
            ge = eg[e]
            if ge < glo:
                glo = ge
            if ge > ghi:
                ghi = ge
            e = nxt[e]
        if m < 2:
            return
        span = ghi - glo + 1
        if span <= 4 * m + 64 and span < len(count):
            for j in range(span):
                count[j] = 0
            for i in range(m):
                count[ghi - eg[order[i]]] += 1
            total = 0
            for j in range(span):  # count -> first position of each g (largest g first)
                c = count[j]
                count[j] = total
                total += c
            for i in range(m):  # keys as scratch: position -> entry, stable in list order
                j = ghi - eg[order[i]]
                keys[count[j]] = order[i]
                count[j] += 1
            for i in range(m - 1):
                nxt[keys[i]] = keys[i + 1]
            nxt[keys[m - 1]] = -1
            head[bucket] = np.int32(keys[0])
            return
        for i in range(m):
            keys[i] = (np.int64(eg[order[i]]) << 31) | order[i]  # g and id in one key: both < 2**31
        part = keys[:m]
        part.sort()
        prev = np.int32(-1)
        for i in range(m):  # ascending keys, linked so the largest ends up at the head
            e = np.int32(part[i] & 0x7FFFFFFF)
            nxt[e] = prev
            prev = e
        head[bucket] = prev

    @numba.njit(cache=True, nogil=True)
    def _bucket_loop(
        indptr,
        indices,
        icosts,
        icoords,
        hkind,
        tx,
        ty,
        root,
        target,
        prolong,
        limit,
        g,
        parent,
        closed,
        last_close,
        reach_list,
        head,
        count,
        close_list,
        eg,
        en,
        nxt,
        keys,
        order,
    ):
        """The same search as ``_loop`` for whole-number costs and a whole-number consistent heuristic
        (zero or Manhattan on integer coordinates) at weight 1, with a bucket queue (Dial) on f.

        Pop order is ``_loop``'s exactly: f ascending, then g descending, then the later push. A bucket is
        sorted once when it becomes current; afterwards a push into it has a g at least that of every
        entry it held (g does not fall along an edge), so it is inserted among the few entries pushed
        by the same expansion, at its place in the order. Returns status 4 when a child's f falls below the current bucket or a closed node gets
        cheaper (the heuristic is inconsistent here): the caller then runs ``_loop``, which re-opens.
        ``eg`` .. ``order`` need room for a push per edge plus the root (status 3 guards the writes).

        Runs in a :class:`CSRWorkspace`: ``g``, ``parent``, ``closed``, ``last_close`` and
        ``reach_list`` are the heap loop's (they come clean and go out holding the search's values,
        as ``_loop`` leaves them; the caller resets them at the nodes reached; g holds whole numbers,
        exact in float64). The rest is a :class:`Scratch`: ``head`` (-1 per bucket, at least
        ``fcap`` of them) comes in and goes out all -1, whatever the status; ``count``,
        ``close_list`` (a slot per node) and the entry arrays ``eg`` .. ``order`` are written before
        they are read. Costs, f values and entry ids must stay below 2**31 (the caller checks); every
        per-entry array is int32, half the memory traffic of the heap loop's rows.
        """
        cap = len(eg)
        fcap = len(head)
        closed_at_target = -1
        # f0 < fcap: the caller's _bucket_form bounds every heuristic value by 2 * span.
        f0 = 0 if hkind == ZERO else abs(icoords[root, 0] - tx) + abs(icoords[root, 1] - ty)
        fhi = f0  # the largest bucket pushed to: head is reset up to it at the end
        eg[0] = 0
        en[0] = root
        nxt[0] = -1
        head[f0] = 0
        n_entries = 1
        cur = f0
        remaining = 1
        g[root] = 0.0
        reach_list[0] = root
        n_reached = 1
        expanded = 0
        n_events = 0
        stop_at = np.inf
        status = UNREACHABLE
        sorted_cur = -1
        while remaining > 0:
            while head[cur] < 0:
                cur += 1
            if sorted_cur != cur:
                _bucket_sort(head, cur, eg, nxt, keys, order, count)
                sorted_cur = cur
            top = head[cur]
            head[cur] = nxt[top]
            remaining -= 1
            k = en[top]
            if last_close[k] >= 0:  # closed (this loop never re-opens)
                continue
            gk = np.int32(g[k])
            if eg[top] > gk:
                continue
            if expanded >= limit:
                status = NODE_LIMIT
                break
            close_list[n_events] = k
            last_close[k] = n_events
            n_events += 1
            expanded += 1
            if k == target and closed_at_target < 0:
                closed_at_target = expanded
                stop_at = prolong * closed_at_target
            if expanded >= stop_at:
                break
            for e in range(indptr[k], indptr[k + 1]):
                v = indices[e]
                g2 = gk + icosts[e]
                old = g[v]
                if old != np.inf:
                    if g2 >= old:
                        continue
                    if last_close[v] >= 0:
                        status = HAND_OVER  # a closed node got cheaper: leave it to _loop, which re-opens
                        break
                else:
                    reach_list[n_reached] = v
                    n_reached += 1
                g[v] = g2
                parent[v] = k
                if n_entries == cap:
                    status = OUT_OF_ROOM
                    break
                if hkind == ZERO:
                    f = g2
                else:
                    f = g2 + abs(icoords[v, 0] - tx) + abs(icoords[v, 1] - ty)
                if f < cur or f >= fcap:  # f < cur: inconsistent; f >= fcap cannot happen, guards the write
                    status = HAND_OVER
                    break
                if f > fhi:
                    fhi = f
                new = n_entries
                n_entries += 1
                eg[new] = g2
                en[new] = v
                remaining += 1
                if f != cur:  # a later bucket: sorted when it becomes current
                    nxt[new] = head[f]
                    head[f] = new
                    continue
                # The current bucket is sorted; the new entry goes before the first entry with g <= g2
                # (on equal g the later push wins). Only this expansion's earlier children can have a
                # larger g, so the walk is at most the node's degree long.
                prev = np.int32(-1)
                e2 = head[f]
                while e2 >= 0 and eg[e2] > g2:
                    prev = e2
                    e2 = nxt[e2]
                nxt[new] = e2
                if prev < 0:
                    head[f] = new
                else:
                    nxt[prev] = new
            if status >= 3:
                break
        if closed_at_target >= 0 and status < 3:
            status = FOUND
        for f in range(f0, fhi + 1):  # the buckets clean again for the next search
            head[f] = -1
        for i in range(n_events):  # the heap loop's closed flags
            closed[close_list[i]] = True
        return (
            status,
            g,
            parent,
            closed,
            reach_list[:n_reached],
            close_list[:n_events],
            last_close,
            expanded,
            n_entries - 1,
            0,
            closed_at_target,
        )

    @numba.njit(cache=True, nogil=True)
    def _components(indptr, indices):
        n = len(indptr) - 1
        label = np.full(n, -1, np.int32)
        queue = np.empty(n, np.int32)
        count = 0
        for s in range(n):
            if label[s] >= 0:
                continue
            label[s] = count
            queue[0] = s
            lo, hi = 0, 1
            while lo < hi:
                k = queue[lo]
                lo += 1
                for e in range(indptr[k], indptr[k + 1]):
                    v = indices[e]
                    if label[v] < 0:
                        label[v] = count
                        queue[hi] = v
                        hi += 1
            count += 1
        return label


if _NUMBA:

    @numba.njit(cache=True, nogil=True)
    def _harvest(g, parent, closed, last_close, reached, events, root, target, found):
        """A CSR search's outputs, read out of its workspace, which goes out clean (g inf, parent and
        last closing -1, closed False at the nodes reached): g and the closed flag per reached node;
        the nodes closed at the end, in the order of their last closing (what a dict of CLOSED iterates);
        the path, root to target, and the target's g when found (else an empty path and inf). One
        pass each, where numpy took four gathers, a filter and four scatters (40 ms of a 126 ms
        exhaustive search over 1.15 million states)."""
        m = 0
        keep = np.empty(len(events), np.int32)
        for i in range(len(events)):
            v = events[i]
            if last_close[v] == i and closed[v]:
                keep[m] = v
                m += 1
        length = 0
        if found:
            length = 1
            v = target
            while v != root:
                v = parent[v]
                length += 1
        path = np.empty(length, np.int32)
        v = target
        for i in range(length - 1, -1, -1):
            path[i] = v
            if i:
                v = parent[v]
        tcost = g[target] if found else np.inf
        nr = len(reached)
        g_r = np.empty(nr)
        closed_r = np.empty(nr, np.bool_)
        for i in range(nr):  # read out and reset in one pass
            v = reached[i]
            g_r[i] = g[v]
            closed_r[i] = closed[v]
            g[v] = np.inf
            parent[v] = -1
            closed[v] = False
            last_close[v] = -1
        return g_r, closed_r, keep[:m].copy(), path, tcost


def components(graph: ArrayGraph) -> np.ndarray:
    """Connected-component label per node of a graph whose transitions are symmetric (cached on it).

    Two nodes are mutually reachable iff their labels are equal. Needs numba (see :func:`available`).
    """
    labels = graph.__dict__.get("_components")
    if labels is None:
        labels = _components(graph.indptr, graph.indices)
        graph.__dict__["_components"] = labels
    return labels


def _bucket_form(graph: ArrayGraph, heuristic: ArrayHeuristic):
    """``(int32 costs, int32 coordinates, f capacity)`` when the bucket queue can run this search, else None.

    It can when every cost is a non-negative whole number, the heuristic is zero or Manhattan
    (``OCTILE`` with ``k = 0``) on whole-number coordinates and target, and every f value, g value and
    entry id fits in 31 bits (then ``h <= 2 * span``, so ``f < fcap``). The graph-side arrays are computed once per graph and cached on it.
    """
    if heuristic.kind == OCTILE:
        if heuristic.k != 0.0 or not all(float(t).is_integer() for t in heuristic.target):
            return None
    elif heuristic.kind != ZERO:
        return None
    form = graph.__dict__.get("_bucket_form", False)
    if form is False:
        form = None
        c = np.asarray(graph.costs, dtype=np.float64)
        xy = np.asarray(graph.coords, dtype=np.float64)[:, :2]
        n = len(graph.indptr) - 1
        cap = len(graph.indices) + n + 1
        if n and np.all(c >= 0) and np.all(c == np.round(c)) and np.all(xy == np.round(xy)):
            span = 2 * int(np.abs(xy).max(initial=0)) + 2
            fcap = 2 * span + int(c.max(initial=1)) * (n + 1) + 1
            if fcap < 2**31 - 1 and cap < 2**31 - 1:
                form = (c.astype(np.int32), np.ascontiguousarray(xy.astype(np.int32)), fcap, span)
        graph.__dict__["_bucket_form"] = form
    if form is None:
        return None
    if heuristic.kind == OCTILE and max(abs(t) for t in heuristic.target) > form[3] // 2:
        return None  # a target far off the coordinates could push f past the capacity
    return form[:3]


@dataclasses.dataclass
class Outcome:
    """What one compiled search returns, per-node outputs in node ids.

    ``reached`` lists the nodes reached, in the order first reached; ``g`` and ``closed`` (a flag,
    nonzero where closed at the end) are aligned with it. ``close_order``: the nodes closed at the end, in the order of their last closing.
    ``path``: node ids from the root to the target (empty when the target was not closed).
    ``full_g()`` / ``full_closed()`` give node-indexed arrays (inf / False where not reached).
    """

    status: int
    expanded: int
    generated: int
    reopened: int
    closed_at_target: int
    reached: np.ndarray
    g: np.ndarray
    closed: np.ndarray
    close_order: np.ndarray
    path: np.ndarray
    n: int
    cost: float  # g of the target when found, else inf

    def full_g(self) -> np.ndarray:
        out = np.full(self.n, np.inf)
        out[self.reached] = self.g
        return out

    def full_closed(self) -> np.ndarray:
        out = np.zeros(self.n, dtype=bool)
        out[self.reached] = self.closed != 0
        return out


def run(
    graph: ArrayGraph,
    heuristic: ArrayHeuristic,
    root: int,
    target: int,
    *,
    weight: float,
    prolong: float,
    max_expansions: int | None,
    reopen: bool,
    rel_tol: float,
    nodes: bool = True,
) -> Outcome:
    """Run the compiled search (the lattice loops when the graph has a lattice form, else the CSR
    loops) and return its :class:`Outcome`. ``nodes=False`` lets the lattice loops skip the per-node
    outputs (``reached``, ``g``, ``closed`` and ``close_order`` are then ``None``): path, cost and
    counters alone, which is what planning reads."""
    limit = np.inf if max_expansions is None else float(max_expansions)
    prolong = float(prolong) if math.isfinite(prolong) else np.inf
    n = len(graph.indptr) - 1
    if heuristic.kind in (LANDMARK, LANDMARK_DIRECTED) and heuristic.node != int(target):
        heuristic = heuristic.as_table(graph.coords)  # its per-node form serves another target
    if graph.lattice is not None:
        if heuristic.kind == LANDMARK_DIRECTED:  # the lattice loops read the reversible kind only
            heuristic = heuristic.as_table(graph.coords)
        heuristic = heuristic.as_table()
        st, ex, ge, ro, at, nr, m, length, cost, buf, g = lattice.run(
            graph,
            heuristic,
            int(root),
            int(target),
            weight=weight,
            prolong=prolong,
            limit=limit,
            reopen=reopen,
            rel_tol=rel_tol,
            full=nodes,
        )
        cost = cost if st == FOUND else math.inf
        if not nodes:
            return Outcome(st, ex, ge, ro, at, None, None, None, None, buf, n, cost)
        return Outcome(
            st,
            ex,
            ge,
            ro,
            at,
            buf[:nr],
            g,
            buf[nr : 2 * nr],
            buf[2 * nr : 2 * nr + m],
            buf[2 * nr + m :],
            n,
            cost,
        )
    pool = graph.__dict__.setdefault("_csr_workspaces", [])
    try:
        ws = pool.pop()  # atomic: a search running beside this one has taken another, or makes its own
    except IndexError:
        ws = CSRWorkspace(n)
    scratch = _take_scratch()
    try:
        status, g, parent, closed, reached, events, last_close, expanded, generated, reopened, at_target = (
            run_csr(
                graph,
                heuristic,
                root,
                target,
                weight=weight,
                prolong=prolong,
                limit=limit,
                reopen=reopen,
                rel_tol=rel_tol,
                workspace=ws,
                scratch=scratch,
            )
        )
        g_r, closed_r, order, path, tcost = _harvest(
            ws.g, ws.parent, ws.closed, ws.last_close, reached, events, int(root), int(target), status == FOUND
        )
        outcome = Outcome(
            int(status),
            int(expanded),
            int(generated),
            int(reopened),
            int(at_target),
            reached.copy(),  # a view of the workspace's list otherwise
            g_r,
            closed_r,
            order,
            path,
            n,
            float(tcost),
        )
    except BaseException:
        ws = None  # its state is unknown: dropped
        raise
    finally:
        if ws is not None and len(pool) < lattice.MAX_KEPT_WORKSPACES:
            pool.append(ws)
        _give_scratch(scratch)  # scratch is never read before it is written: safe even after an error
    return outcome


class CSRWorkspace:
    """The per-node arrays of the CSR loops, kept with a graph between searches: allocating and
    filling them costs about 1.4 ms a search on the 1.35 million states of a 256x256
    ``DoubleIntegrator-v0`` map, more than many whole searches. Clean between searches (``g = inf``,
    ``parent = last_close = -1``, ``closed = False``): :meth:`reset` restores the entries a search
    reached. What need not be clean (the closing list, the bucket queue's entries and buckets, the
    heap) is a :class:`Scratch`, shared by every graph. A graph keeps up to
    :data:`~learnheur.search.lattice.MAX_KEPT_WORKSPACES`; searches running at the same time each
    take their own."""

    __slots__ = ("g", "parent", "closed", "last_close", "reach")

    def __init__(self, n: int):
        self.g = np.full(n, np.inf)
        self.parent = np.full(n, -1, np.int32)
        self.closed = np.zeros(n, np.bool_)
        self.last_close = np.full(n, -1, np.int32)
        self.reach = np.empty(n, np.int32)

    def reset(self, reached: np.ndarray) -> None:
        """Clean the entries of ``reached`` (every node a search wrote to) again."""
        self.g[reached] = np.inf
        self.parent[reached] = -1
        self.closed[reached] = False
        self.last_close[reached] = -1

    @property
    def arrays(self) -> tuple:
        """``(g, parent, closed, last_close, reach)``: the last arguments of both loops."""
        return self.g, self.parent, self.closed, self.last_close, self.reach


class Scratch:
    """What a CSR search writes before it reads and nobody reads after: the closing list, the bucket
    queue's entries and sort histogram, the heap's rows; and the bucket queue's buckets, which its
    loop leaves all -1 after every search. Sized by the graph's bound on pushes (an edge each, plus
    the root), one serves every graph: kept in a pool of
    :data:`~learnheur.search.lattice.MAX_KEPT_WORKSPACES`, grown when a larger graph or a re-opening
    search needs more (never shrunk). The arrays are mapped, not filled, so what they hold is what
    searches wrote (:attr:`resident_bytes`); a scratch past :data:`MAX_SCRATCH_BYTES` of it is dropped
    after its search. Made per search, the heap rows of a 593,000-node lattice were 87 MB mapped and
    unmapped each time; kept per graph, they held memory for every problem a caller still holds."""

    __slots__ = ("close", "entries", "hp", "count", "head", "used")

    def __init__(self):
        self.head = np.empty(0, np.int32)
        self.close = np.empty(0, np.int32)
        self.entries = tuple(np.empty(0, dt) for dt in (np.int32, np.int32, np.int32, np.int64, np.int32))
        self.hp = np.empty((0, 4))
        self.count = np.zeros(1 << 16, np.int32)  # the bucket sort's histogram (zeroed where it is used)
        self.used = 0  # the most entries a search has written here

    def closes(self, n: int) -> np.ndarray:
        if len(self.close) < n:
            self.close = np.empty(n, np.int32)
        return self.close

    def bucket(self, fcap: int, n: int, room: int) -> tuple:
        """At least ``fcap`` buckets (all -1), ``count``, a closing list for ``n`` nodes and entry
        arrays (``eg, en, nxt, keys, order``) for ``room`` pushes: the bucket loop's arguments after
        its per-node ones."""
        if len(self.head) < fcap:
            self.head = np.full(fcap, -1, np.int32)
        if len(self.entries[0]) < room:
            self.entries = tuple(np.empty(room, a.dtype) for a in self.entries)
        return (self.head, self.count, self.closes(n)) + self.entries

    def heap(self, room: int) -> tuple:
        """A closing list and ``(room, 4)`` heap rows: the heap loop's scratch."""
        if len(self.hp) < room:
            self.hp = np.empty((room, 4))
        return self.closes(room), self.hp

    @property
    def resident_bytes(self) -> int:
        """At most what the arrays hold in memory: the entries searches have written (heap row,
        closing, bucket entry: 60 bytes each), the buckets and the histogram."""
        return 60 * self.used + self.head.nbytes + self.count.nbytes


#: A :class:`Scratch` whose searches have written more than this many bytes is dropped after its
#: search instead of kept.
MAX_SCRATCH_BYTES = 256 << 20

_SCRATCH: list[Scratch] = []


def _take_scratch() -> Scratch:
    try:
        return _SCRATCH.pop()  # atomic: a search beside this one takes another, or makes its own
    except IndexError:
        return Scratch()


def _give_scratch(scratch: Scratch) -> None:
    if scratch.resident_bytes <= MAX_SCRATCH_BYTES and len(_SCRATCH) < lattice.MAX_KEPT_WORKSPACES:
        _SCRATCH.append(scratch)


def run_csr(
    graph, heuristic, root, target, *, weight, prolong, limit, reopen, rel_tol, workspace=None, scratch=None
):
    """The CSR loops (bucket queue where it serves, else the heap); returns their raw arrays, in
    ``workspace`` (a clean :class:`CSRWorkspace`; a new one by default), which the caller resets at
    the nodes reached (the fifth output), and ``scratch`` (a :class:`Scratch`; a new one by
    default), which holds the closing order (the sixth) until the caller lets it go."""
    ws = CSRWorkspace(len(graph.indptr) - 1) if workspace is None else workspace
    sc = Scratch() if scratch is None else scratch
    n = len(graph.indptr) - 1
    table = heuristic.table if heuristic.table is not None else np.zeros(1)
    # Without re-opening a node is pushed at most once per incoming edge and closed once.
    cap = len(graph.indices) + len(graph.indptr) + 1
    bucket = _bucket_form(graph, heuristic) if weight == 1.0 else None
    if bucket is not None:
        icosts, icoords, fcap = bucket
        out = _bucket_loop(
            graph.indptr,
            graph.indices,
            icosts,
            icoords,
            heuristic.kind,
            int(heuristic.target[0]) if heuristic.kind != ZERO else 0,
            int(heuristic.target[1]) if heuristic.kind != ZERO else 0,
            int(root),
            int(target),
            prolong,
            limit,
            *ws.arrays,
            *sc.bucket(fcap, n, cap),  # room for every push: it never re-opens
        )
        sc.used = max(sc.used, out[8] + 1)
        if out[0] < OUT_OF_ROOM:  # found, unreachable or node limit
            return out
        ws.reset(out[4])  # handed over (an inconsistent heuristic): the heap loop starts clean
    room = cap
    while True:
        close_list, hp = sc.heap(room)
        out = _loop(
            graph.indptr,
            graph.indices,
            graph.costs,
            graph.coords,
            heuristic.kind,
            float(heuristic.k),
            float(heuristic.target[0]),
            float(heuristic.target[1]),
            np.asarray(table, dtype=np.float64),
            heuristic.index if heuristic.index is not None else _NO_INDEX,
            heuristic.lm if heuristic.lm is not None else _NO_LM,
            int(root),
            int(target),
            float(weight),
            prolong,
            limit,
            bool(reopen),
            float(rel_tol),
            close_list,
            hp,
            *ws.arrays,
        )
        sc.used = max(sc.used, out[8] + 1)
        if out[0] != OUT_OF_ROOM:
            return out
        ws.reset(out[4])  # the nodes it reached, before the run with more room
        room = 4 * min(len(close_list), len(hp))  # past cap only when re-opening pushes more


_NO_INDEX = np.zeros(1, np.int64)
_NO_LM = np.zeros(1, np.float32)

from learnheur.search import lattice  # noqa: E402  (it imports this module's constants)


class NodeMap(Mapping):
    """A read-only ``state -> value`` view over per-node arrays, iterated in a given node order.

    The compiled path returns these instead of dicts, so a search costs no per-node Python work
    unless its caller reads per-node results.
    """

    def __init__(self, graph: ArrayGraph, order, values):
        self._graph = graph
        self._order_src = order  # an array of node ids, or a function computing it on first use
        # node-indexed values (or a function computing them on first use), "state" (map to the state)
        # or "none" (map to None)
        self._values = values
        self._members: set | None = None

    @property
    def _order(self) -> np.ndarray:
        if callable(self._order_src):
            self._order_src = self._order_src()
        return self._order_src

    def _node(self, state: Hashable) -> int:
        v = self._graph.node_of(state)
        if v < 0 or not self._member(v):
            raise KeyError(state)
        return v

    def _member(self, v: int) -> bool:
        if self._members is None:
            self._members = set(self._order.tolist())
        return v in self._members

    def __getitem__(self, state):
        v = self._node(state)
        if callable(self._values):
            self._values = self._values()
        if isinstance(self._values, str):
            return self._graph.state_of(v) if self._values == "state" else None
        return float(self._values[v])

    def __contains__(self, state) -> bool:
        v = self._graph.node_of(state)
        return v >= 0 and self._member(v)

    def __iter__(self) -> Iterator:
        state_of = self._graph.state_of
        return (state_of(v) for v in self._order.tolist())

    def __len__(self) -> int:
        return len(self._order)

    def __repr__(self) -> str:
        return f"NodeMap({len(self)} nodes)"

    @property
    def nodes(self) -> np.ndarray:
        """The node ids, in iteration order."""
        return self._order

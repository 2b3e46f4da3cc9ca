"""The compiled loops for grid-shaped graphs: neighbours by index arithmetic, state kept between searches.

A domain whose graph is a 2-D grid of cells with one move set (:class:`GridWorld` and any lattice
like it) describes it as a :class:`Lattice` next to its CSR :class:`~learnheur.search.compiled.ArrayGraph`.
The loops here then run the same search as the CSR loops of :mod:`learnheur.search.compiled` (same
priorities, same tie-breaking, same re-opening and stopping rules, the same float arithmetic, so the
same results to the bit), with three differences that are all about speed:

* neighbours are ``cell + offset`` on a padded grid and a move's validity one byte read, instead of
  reading CSR rows and per-edge costs;
* the per-cell arrays (g, parent, closing order) live in a :class:`Workspace` kept with the graph and
  are reset only where a search wrote, so a short search on a large map costs what it touches, not
  the map's size;
* :func:`batch` plans many queries of one map in one compiled call.
"""

from __future__ import annotations

import dataclasses
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from learnheur.search.compiled import (
    _NUMBA,
    FOUND,
    HAND_OVER,
    INDEXED,
    LANDMARK,
    NODE_LIMIT,
    OCTILE,
    OUT_OF_ROOM,
    TABLE,
    UNREACHABLE,
    ZERO,
    numba,
)

__all__ = ["Lattice", "Workspace", "batch", "run"]


@dataclasses.dataclass
class Lattice:
    """A grid graph as index arithmetic.

    Cells are numbered row-major on the map padded by one blocked cell on every side, so a move
    never leaves the array: cell ``(r, c)`` is ``(r + 1) * width + c + 1``. A move ``m`` goes from
    cell ``p`` to ``p + dr[m] * width + dc[m]`` at cost ``costs[m]`` when
    that cell is free and, where ``guard[m]``, both cells it passes diagonally are free too. Moves
    are listed in the domain's successor order. ``node_of_cell`` and ``cell_of_node`` translate to
    the CSR graph's node ids (``-1`` for a blocked cell).
    """

    free: np.ndarray  # uint8 per padded cell, 1 = free
    width: int
    dr: np.ndarray  # int64 per move
    dc: np.ndarray
    costs: np.ndarray  # float64 per move
    guard: np.ndarray  # uint8 per move
    node_of_cell: np.ndarray  # int32 per padded cell
    cell_of_node: np.ndarray  # int64 per node

    def integer_costs(self):
        """The move costs as int32 when all are whole numbers (the bucket queue needs it), else None."""
        c = self.costs
        if np.all(c >= 0) and np.all(c == np.round(c)) and c.max(initial=0) < 2**20:
            return c.astype(np.int32)
        return None


class Workspace:
    """Per-cell arrays for one lattice, reused by every search on it and reset where a search wrote.

    Held with the graph; a search that finds it busy (another thread) makes its own. ``lat_args`` and
    ``args`` are the tuples the kernels take (the lattice's arrays, and these).
    """

    def __init__(self, lattice: Lattice, n_nodes: int):
        cells = len(lattice.free)
        fcap = _fcap(lattice, n_nodes)
        #: The move costs as int32 when the bucket queue can use them, else None.
        self.icosts = lattice.integer_costs()
        self.cell_of_node = np.ascontiguousarray(lattice.cell_of_node, dtype=np.int64)
        icosts = self.icosts if self.icosts is not None else np.zeros(len(lattice.dr), np.int32)
        masks = _move_masks(lattice)
        lat = (lattice.dr, lattice.dc, lattice.costs, icosts, lattice.guard, lattice.node_of_cell)
        # in the dtypes the loops are compiled for (a no-op for a Lattice built as documented); the
        # masks in the narrowest unsigned type that holds a bit per move
        self.lat_args = (masks,) + tuple(np.ascontiguousarray(a, dtype=dt) for a, dt in zip(lat, _TABLE_DTYPES[1:]))
        #: Whether the single-query entry point (``_one``, compiled for one byte of masks a cell) serves.
        self.one_ok = masks.dtype == np.uint8
        self.g = np.full(cells, np.inf)
        self.gi = np.full(cells, 2**31 - 1, np.int32)
        self.parent = np.full(cells, -1, np.int32)
        self.last_close = np.full(cells, -1, np.int32)
        self.pos = np.full(cells, -1, np.int32)  # the heap slot of each open cell
        self.reach = np.empty(cells, np.int32)
        self.head = np.full(max(fcap, 1), -1, np.int32)
        self.count = np.zeros(max(fcap, 1) + 1, np.int32)  # the bucket sort's histogram of g
        self.ring = np.full(_ring_size(lattice), -1, np.int32)  # the float bucket loop's buckets
        self.cap = n_nodes * len(lattice.dr) + 1  # pushes without re-opening: one per edge, plus the root
        self._entries(self.cap)
        self.lock = threading.Lock()

    def _entries(self, cap: int) -> None:
        self.cap = cap
        self.close = np.empty(cap, np.int32)
        self.eg = np.empty(cap, np.int32)
        self.en = np.empty(cap, np.int32)
        self.nxt = np.empty(cap, np.int32)
        self.keys = np.empty(cap, np.int64)
        self.order = np.empty(cap, np.int32)
        self.hp = np.empty((4, cap))  # f, g, push id, node of each heap slot: one row per field
        self.args = (
            self.g,
            self.gi,
            self.parent,
            self.last_close,
            self.reach,
            self.close,
            self.head,
            self.eg,
            self.en,
            self.nxt,
            self.keys,
            self.hp,
            self.order,
            self.count,
            self.pos,
        )
        extra = (self.cell_of_node, self.ring)
        self.table = _address_table(self.lat_args + self.args + extra) if self.one_ok else None

    def grow(self) -> None:
        self._entries(self.cap * 4)


#: dtype of each array in ``Workspace.lat_args + Workspace.args`` and ``cell_of_node``: the order
#: ``_one`` views ``Workspace.table`` in (its views name each dtype again: numba needs them compiled).
_TABLE_DTYPES = (
    (np.uint8, np.int64, np.int64, np.float64, np.int32, np.uint8, np.int32)  # lat_args (move masks first)
    + (np.float64, np.int32, np.int32, np.int32, np.int32, np.int32, np.int32)  # g .. head
    + (np.int32, np.int32, np.int32, np.int64, np.float64, np.int32, np.int32, np.int32)  # eg .. pos
    + (np.int64, np.int32)  # cell_of_node, ring
)


def _move_masks(lattice: Lattice) -> np.ndarray:
    """Per padded cell, bit ``m`` set where move ``m`` from it is valid (its cell free and, for a
    guarded move, both cells it passes), in the narrowest unsigned type with a bit per move: the
    loops read one mask a cell instead of up to three bytes a move. Measured A/B on the shared maps
    (one query per call, fastest of 7 rounds): 4.6 % faster on maze512 and 7-12 % on the other maps
    8-connected, 1.5-6 % 4-connected."""
    moves = len(lattice.dr)
    dtype = next((t for t in (np.uint8, np.uint16, np.uint32, np.uint64) if moves <= 8 * np.dtype(t).itemsize), None)
    if dtype is None:
        raise ValueError(f"a Lattice holds at most 64 moves, this one has {moves}")
    free = np.asarray(lattice.free, dtype=bool)
    w = int(lattice.width)
    rows = len(free) // w
    grid = free.reshape(rows, w)
    out = np.zeros((rows, w), dtype)
    inner = (slice(1, rows - 1), slice(1, w - 1))
    for m, (dr, dc, gd) in enumerate(zip(lattice.dr, lattice.dc, lattice.guard)):
        dr, dc = int(dr), int(dc)
        ok = grid[1 + dr : rows - 1 + dr, 1 + dc : w - 1 + dc].copy()
        if gd:
            ok &= grid[1 + dr : rows - 1 + dr, 1 : w - 1] & grid[1 : rows - 1, 1 + dc : w - 1 + dc]
        out[inner] |= ok.astype(dtype) << dtype(m)
    return out.reshape(-1)


def _address_table(arrays) -> np.ndarray:
    """``[address, last dimension] * len(arrays)`` as one int64 array: what the single-query entry
    point (``_one``) takes instead of the arrays themselves. Numba's dispatcher unboxes each array
    argument, about 0.1 us apiece; the loops take 22, and the table (those and the node-to-cell map)
    costs it one. The workspace that builds the table keeps every array alive, and rebuilds the
    table when it reallocates them (``grow``)."""
    out = np.empty(2 * len(arrays), np.int64)
    for i, (a, dt) in enumerate(zip(arrays, _TABLE_DTYPES)):
        if a.dtype != dt or not a.flags.c_contiguous:
            raise TypeError(f"workspace array {i} is {a.dtype}, {a.flags.c_contiguous=}; the table needs {np.dtype(dt)}")
        out[2 * i] = a.ctypes.data
        out[2 * i + 1] = a.shape[-1]
    return out


#: Buckets per unit of f in the float bucket loop (:func:`_fbucket`).
FSCALE = 16.0


def _ring_size(lattice: Lattice) -> int:
    """Buckets in the float bucket loop's ring: a power of two covering ``2 * max cost + 2`` units of
    f at :data:`FSCALE` buckets a unit (every open entry of a consistent search lies within ``2 *
    max cost`` of the smallest)."""
    span = (2.0 * float(lattice.costs.max(initial=1.0)) + 2.0) * FSCALE
    return 1 << max(4, int(np.ceil(np.log2(span))))


def _fcap(lattice: Lattice, n_nodes: int) -> int:
    """Buckets (of width 1 in f) needed: every f of a consistent search on the lattice is below it."""
    rows = len(lattice.free) // lattice.width
    span = 2 * max(rows, lattice.width) + 2
    return 2 * span + int(np.ceil(lattice.costs.max(initial=1.0))) * (n_nodes + 1) + 1


#: The cores of this machine (``os.cpu_count()`` costs about 8 us a call).
CORES = os.cpu_count() or 1

#: Workspaces a graph keeps for searches running at the same time (threads); one beyond is made for
#: its search and dropped after.
MAX_KEPT_WORKSPACES = max(2, CORES)


def workspace(graph) -> Workspace:
    """A free workspace of the graph, its lock taken (release it after). The graph keeps one for each
    search that has run at the same time as others (up to :data:`MAX_KEPT_WORKSPACES`), so a batch
    split over n threads allocates n workspaces once, not on every call."""
    kept = graph.__dict__.get("_workspaces")
    if kept is None:
        kept = graph.__dict__.setdefault("_workspaces", [])
    for ws in kept:  # another thread may append meanwhile: a list iterates over that safely
        if ws.lock.acquire(blocking=False):
            return ws
    ws = Workspace(graph.lattice, len(graph.indptr) - 1)
    ws.lock.acquire()
    with _KEEP_LOCK:
        if len(kept) < MAX_KEPT_WORKSPACES:
            kept.append(ws)
    return ws


_KEEP_LOCK = threading.Lock()


if _NUMBA:
    from llvmlite import ir as _ir
    from numba import types as _nt
    from numba.core.extending import intrinsic as _intrinsic

    from learnheur.search.compiled import _before, _bucket_sort, _landmark_h

    @_intrinsic
    def _ctz(typingctx, x):
        """The index of ``x``'s lowest set bit (``x`` a nonzero int64): one CPU instruction. The loops
        visit a node's moves by their set bits, lowest first, which is the order of a loop over every
        move that skips the cleared ones; on maze-like maps most bits are clear, and each skipped
        move was a branch the CPU could not predict."""

        def codegen(context, builder, signature, args):
            return builder.cttz(args[0], _ir.Constant(_ir.IntType(1), 1))

        return _nt.int64(_nt.int64), codegen

    #: The loops index their arrays with ``_u(i)``, an unsigned integer (``i`` is never negative
    #: there): numba then leaves out the wrap-around of negative indices (a shift, a mask and an add
    #: on every access). That took 7-9 % off the 8-connected loops' time and 15-25 % off the
    #: 4-connected ones (A/B on the 32x32 MAPF maps and den312d).
    _u = np.uint64

    @numba.njit(cache=True, nogil=True, inline="always")
    def _hcell(hkind, hk, tx, ty, table, node_of_cell, r, c, v, tnode):
        if hkind == ZERO:
            return 0.0
        if hkind == TABLE:
            return table[node_of_cell[v]]
        dx = abs(float(r) - tx)
        dy = abs(float(c) - ty)
        h = dx + dy + hk * (dx if dx < dy else dy)
        if hkind == LANDMARK:  # tnode: the target's node id
            return _landmark_h(table, node_of_cell[v], tnode, h)
        return h

    @numba.njit(cache=True, nogil=True, inline="always")
    def _hclosed(hkind, hk, tx, ty, r, c):
        """The closed forms alone (zero or a lattice metric): what the float bucket loop serves,
        without the table kinds' branches in its inner loop."""
        if hkind == ZERO:
            return 0.0
        dx = abs(float(r) - tx)
        dy = abs(float(c) - ty)
        return dx + dy + hk * (dx if dx < dy else dy)

    @numba.njit(cache=True, nogil=True)
    def _finish(
        status,
        n_reached,
        n_events,
        root,
        target,
        closed_at_target,
        node_of_cell,
        reach,
        parent,
        last_close,
        close,
    ):
        """Outputs in node ids, packed into one int32 buffer: ``reached | closed flags | final closing
        order | path`` (root to target), with the three lengths. ``n_reached = n_events = 0``: the
        path alone."""
        m = 0
        for i in range(n_events):  # the final closing order: a node's last closing, if it is closed
            if last_close[close[i]] == i:
                m += 1
        length = 0
        if closed_at_target >= 0 and status < OUT_OF_ROOM:
            length = 1
            v = target
            while v != root:
                v = parent[v]
                length += 1
        buf = np.empty(2 * n_reached + m + length, np.int32)
        for i in range(n_reached):
            v = reach[i]
            buf[i] = node_of_cell[v]
            buf[n_reached + i] = 1 if last_close[v] >= 0 else 0
        j = 2 * n_reached
        for i in range(n_events):
            v = close[i]
            if last_close[v] == i:
                buf[j] = node_of_cell[v]
                j += 1
        v = target
        for i in range(length - 1, -1, -1):
            buf[j + i] = node_of_cell[v]
            if i:
                v = parent[v]
        return buf, m, length

    @numba.njit(cache=True, nogil=True, inline="always")
    def _wrap_up(
        status, full, n_reached, n_events, root, target, closed_at_target, node_of_cell, reach, parent, last_close, close, g, unset
    ):
        """What every lattice loop returns after its search: the final status, the outputs (see
        ``_finish``) with the reached nodes' g as floats, the target's g (inf if unreached), and the
        per-cell arrays reset (``g`` to ``unset``, parent and last closing to -1); the queue resets
        its own. Returns ``(status, n_out, n_closed_order, path_length, g_target, buf, g_reached)``."""
        if closed_at_target >= 0 and status < OUT_OF_ROOM:
            status = FOUND
        n_out = n_reached if full else 0
        gvals = np.empty(n_out)
        for i in range(n_out):
            gvals[i] = float(g[reach[i]])
        buf, m, length = _finish(
            status,
            n_out,
            n_events if full else 0,
            root,
            target,
            closed_at_target,
            node_of_cell,
            reach,
            parent,
            last_close,
            close,
        )
        tcost = float(g[target]) if g[target] != unset else np.inf
        for i in range(n_reached):
            v = reach[i]
            g[v] = unset
            parent[v] = -1
        for i in range(n_events):
            last_close[close[i]] = -1
        return status, n_out, m, length, tcost, buf, gvals

    @numba.njit(cache=True, nogil=True, inline="always")
    def _hput(hp, pos, i, f, g, pid, node):
        hp[0, _u(i)] = f
        hp[1, _u(i)] = g
        hp[2, _u(i)] = pid
        hp[3, _u(i)] = node
        pos[_u(node)] = i

    @numba.njit(cache=True, nogil=True, inline="always")
    def _up(hp, pos, i, f, g, pid, node):
        """Sift the key ``(f, g, pid)`` of ``node`` up from slot ``i``; returns its final slot."""
        while i > 0:
            p = (i - 1) >> 2
            if _before(f, g, pid, hp[0, _u(p)], hp[1, _u(p)], hp[2, _u(p)]):
                _hput(hp, pos, i, hp[0, _u(p)], hp[1, _u(p)], hp[2, _u(p)], np.int64(hp[3, _u(p)]))
                i = p
            else:
                break
        _hput(hp, pos, i, f, g, pid, node)
        return i

    @numba.njit(cache=True, nogil=True, inline="always")
    def _down(hp, pos, size, i, f, g, pid, node):
        """Sift the key of ``node`` down from slot ``i`` of a 4-ary heap of ``size`` entries."""
        while True:
            c = 4 * i + 1
            if c >= size:
                break
            end = c + 4 if c + 4 < size else size
            for c2 in range(c + 1, end):
                if _before(hp[0, _u(c2)], hp[1, _u(c2)], hp[2, _u(c2)], hp[0, _u(c)], hp[1, _u(c)], hp[2, _u(c)]):
                    c = c2
            if _before(hp[0, _u(c)], hp[1, _u(c)], hp[2, _u(c)], f, g, pid):
                _hput(hp, pos, i, hp[0, _u(c)], hp[1, _u(c)], hp[2, _u(c)], np.int64(hp[3, _u(c)]))
                i = c
            else:
                break
        _hput(hp, pos, i, f, g, pid, node)

    @numba.njit(cache=True, nogil=True)
    def _heap(lat, ws, par, table):
        """``compiled._loop`` on a lattice, with a 4-ary heap that holds each open node once
        (decrease-key: a node reached more cheaply takes its new key, push id included, in place).
        That pops exactly the lazy heap's sequence, whose stale entries are never expanded, with a
        smaller heap. ``g``, ``parent``, ``last_close`` and ``pos`` come in reset (inf, -1, -1, -1)
        and go out reset; ``closed`` is ``last_close >= 0``, and a re-opened node's ``last_close``
        goes back to -1. Arguments are packed in tuples (``Workspace.lat_args``, ``.args``): one tuple costs the dispatcher far less than
        its members one by one."""
        masks, dr, dc, costs, _icosts, _guard, node_of_cell = lat
        (
            g,
            _gi,
            parent,
            last_close,
            reach,
            close,
            head,
            _eg,
            _en,
            nxt,
            _keys,
            hp,
            _order,
            _count,
            pos,
        ) = ws
        width, hkind, root, target, reopen, tx, ty, hk, weight, prolong, limit, rel, full = par
        cap = len(close)
        nm = len(dr)
        # Per move: the cell offset and the row and column steps the heuristic adds (the move
        # masks say which moves are valid). A fresh array, so the compiler knows no store to the
        # workspace changes it: 3-6 % faster than reading dr/dc in the loop (512x512 maps).
        moves = np.empty((3, nm), np.int64)
        for m in range(nm):
            moves[0, m] = dr[m] * width + dc[m]
            moves[1, m] = dr[m]
            moves[2, m] = dc[m]
        n_pushed = 1
        tnode = node_of_cell[target]
        f0 = weight * _hcell(
            hkind, hk, tx, ty, table, node_of_cell, root // width - 1, root % width - 1, root, tnode
        )
        _hput(hp, pos, 0, f0, 0.0, 0.0, root)
        size = 1
        g[root] = 0.0
        reach[0] = root
        n_reached = 1
        expanded = 0
        reopened = 0
        n_closed = 0
        n_events = 0
        closed_at_target = -1
        stop_at = np.inf
        status = UNREACHABLE
        while size > 0:
            k = np.int64(hp[3, 0])
            gtop = hp[1, 0]
            pos[_u(k)] = -1
            size -= 1
            if size > 0:
                _down(hp, pos, size, 0, hp[0, _u(size)], hp[1, _u(size)], hp[2, _u(size)], np.int64(hp[3, _u(size)]))
            if last_close[_u(k)] >= 0:
                continue
            gk = g[_u(k)]
            if gtop > gk:
                continue
            if expanded >= limit:
                status = NODE_LIMIT
                break
            n_closed += 1
            if n_events == cap:
                status = OUT_OF_ROOM
                break
            close[_u(n_events)] = k
            last_close[_u(k)] = n_events
            n_events += 1
            expanded += 1
            if k == target and closed_at_target < 0:
                closed_at_target = n_closed
                stop_at = prolong * closed_at_target
            if n_closed >= stop_at:
                break
            r = k // width - 1
            cc = k % width - 1
            bits = np.int64(masks[_u(k)])
            while bits != 0:
                m = _ctz(bits)
                bits &= bits - 1
                v = k + moves[0, _u(m)]
                g2 = gk + costs[_u(m)]
                old = g[_u(v)]
                if old != np.inf:
                    if g2 >= old - rel * (1.0 + old):
                        continue
                    if last_close[_u(v)] >= 0:
                        if not reopen:
                            continue
                        last_close[_u(v)] = -1
                        n_closed -= 1
                        reopened += 1
                else:
                    reach[_u(n_reached)] = v
                    n_reached += 1
                g[_u(v)] = g2
                parent[_u(v)] = k
                if n_pushed == cap:
                    status = OUT_OF_ROOM
                    break
                f = g2 + weight * _hcell(hkind, hk, tx, ty, table, node_of_cell, r + moves[1, _u(m)], cc + moves[2, _u(m)], v, tnode)
                new = n_pushed
                n_pushed += 1
                pv = pos[_u(v)]
                if pv >= 0:  # open: its key changes in place, up (or, on an equal f, down)
                    if _up(hp, pos, pv, f, g2, float(new), v) == pv:
                        _down(hp, pos, size, pv, f, g2, float(new), v)
                else:
                    _up(hp, pos, size, f, g2, float(new), v)
                    size += 1
            if status >= OUT_OF_ROOM:
                break
        for i in range(n_reached):
            pos[reach[i]] = -1
        status, n_out, m, length, tcost, buf, gvals = _wrap_up(
            status, full, n_reached, n_events, root, target, closed_at_target, node_of_cell, reach, parent, last_close, close, g, np.inf
        )
        return (
            status,
            expanded,
            n_pushed - 1,
            reopened,
            closed_at_target,
            n_out,
            m,
            length,
            tcost,
            buf,
            gvals,
        )

    @numba.njit(cache=True, nogil=True)
    def _bucket(lat, ws, par, table):
        """``compiled._bucket_loop`` on a lattice (whole-number costs, zero or Manhattan h, or
        Manhattan raised to a landmark bound of ``table``, weight 1), with the workspace reset on the
        way out. Returns HAND_OVER where the heap loop must run (an f off the buckets: a landmark
        bound of ``inf``, say)."""
        masks, dr, dc, _costs, icosts, _guard, node_of_cell = lat
        _g, gi, parent, last_close, reach, close, head, eg, en, nxt, keys, _hp, order, count, _pos = ws
        width, hkind, root, target, _reopen, ftx, fty, _hk, _weight, prolong, limit, _rel, full = par
        tx = np.int64(ftx)
        ty = np.int64(fty)
        cap = len(close)
        fcap = len(head)
        nm = len(dr)
        # the cell offsets, as in the heap loop (written out here too: made by a helper, the array
        # loses its speed-up)
        moves = np.empty((1, nm), np.int64)
        for m in range(nm):
            moves[0, m] = dr[m] * width + dc[m]
        BIG = np.int32(2**31 - 1)
        closed_at_target = -1
        r0 = root // width - 1
        c0 = root % width - 1
        f0 = 0 if hkind == ZERO else abs(r0 - tx) + abs(c0 - ty)
        tnode = node_of_cell[target]
        root_off = False
        if hkind == LANDMARK:  # whole numbers here (whole-number costs), inf where unreachable
            h0 = _landmark_h(table, node_of_cell[root], tnode, np.float64(f0))
            if h0 < fcap:
                f0 = np.int64(h0)
            else:  # off the buckets from the start: the heap loop runs it
                root_off = True
                f0 = 0
        eg[0] = 0
        en[0] = root
        nxt[0] = -1
        head[f0] = 0
        fmax = f0
        n_entries = 1
        cur = f0
        remaining = 1
        gi[root] = 0
        reach[0] = root
        n_reached = 1
        expanded = 0
        n_events = 0
        stop_at = np.inf
        status = UNREACHABLE
        if root_off:
            status = HAND_OVER
            remaining = 0
        sorted_cur = -1
        while remaining > 0:
            while head[_u(cur)] < 0:
                cur += 1
            if sorted_cur != cur:
                _bucket_sort(head, cur, eg, nxt, keys, order, count)
                sorted_cur = cur
            top = head[_u(cur)]
            head[_u(cur)] = nxt[_u(top)]
            remaining -= 1
            k = en[_u(top)]
            if last_close[_u(k)] >= 0:
                continue
            gk = gi[_u(k)]
            if eg[_u(top)] > gk:
                continue
            if expanded >= limit:
                status = NODE_LIMIT
                break
            if n_events == cap:
                status = OUT_OF_ROOM
                break
            close[_u(n_events)] = k
            last_close[_u(k)] = n_events
            n_events += 1
            expanded += 1
            if k == target and closed_at_target < 0:
                closed_at_target = expanded
                stop_at = prolong * closed_at_target
            if expanded >= stop_at:
                break
            r = k // width - 1
            c = k % width - 1
            bits = np.int64(masks[_u(k)])
            for m in range(nm):  # 4-connected, the set-bit loop measured 3 % slower on den312d: kept
                if (bits >> m) & 1 == 0:
                    continue
                v = k + moves[0, _u(m)]
                g2 = gk + icosts[_u(m)]
                old = gi[_u(v)]
                if old != BIG:
                    if g2 >= old:
                        continue
                    if last_close[_u(v)] >= 0:
                        status = HAND_OVER
                        break
                else:
                    reach[_u(n_reached)] = v
                    n_reached += 1
                gi[_u(v)] = g2
                parent[_u(v)] = k
                if n_entries == cap:
                    status = OUT_OF_ROOM
                    break
                if hkind == ZERO:
                    f = g2
                else:
                    f = g2 + abs(r + dr[_u(m)] - tx) + abs(c + dc[_u(m)] - ty)
                    if hkind == LANDMARK:
                        hv = _landmark_h(table, node_of_cell[_u(v)], tnode, np.float64(f - g2))
                        if not hv < fcap:  # inf (cannot reach the target) or past the buckets
                            status = HAND_OVER
                            break
                        f = g2 + np.int64(hv)
                if f < cur or f >= fcap:
                    status = HAND_OVER
                    break
                new = n_entries
                n_entries += 1
                eg[_u(new)] = g2
                en[_u(new)] = v
                remaining += 1
                if f > fmax:
                    fmax = f
                if f != cur:
                    nxt[_u(new)] = head[_u(f)]
                    head[_u(f)] = new
                    continue
                prev = np.int32(-1)
                e2 = head[_u(f)]
                while e2 >= 0 and eg[_u(e2)] > g2:
                    prev = e2
                    e2 = nxt[_u(e2)]
                nxt[_u(new)] = e2
                if prev < 0:
                    head[_u(f)] = new
                else:
                    nxt[_u(prev)] = new
            if status >= OUT_OF_ROOM:
                break
        status, n_out, m, length, tcost, buf, gvals = _wrap_up(
            status, full, n_reached, n_events, root, target, closed_at_target, node_of_cell, reach, parent, last_close, close, gi, BIG
        )
        for f in range(f0, fmax + 1):
            head[f] = -1
        return (status, expanded, n_entries - 1, 0, closed_at_target, n_out, m, length, tcost, buf, gvals)

    @numba.njit(cache=True, nogil=True)
    def _fsort_long(ring, slot, ef, egf, nxt, order, scratch, m):
        """Order bucket ``slot``'s list, its ``m`` entries gathered in ``order``, by the heap's key (f
        ascending, then g descending, then the later push; entry ids are push ids) with a bottom-up
        merge sort, and link it in that order. The key is a strict total order, so the sort need not be
        stable. ``_fbucket`` sorts a list of up to 32 entries itself (insertion sort, in its own
        body): a call increfs every array it takes, two atomic operations each, which cost the
        8-connected loop about a tenth of its time when every sort was one."""
        src = order
        dst = scratch
        width = 1
        while width < m:
            lo = 0
            while lo < m:
                mid = min(lo + width, m)
                hi = min(lo + 2 * width, m)
                a, b, k = lo, mid, lo
                while a < mid and b < hi:
                    x, y = src[_u(a)], src[_u(b)]
                    if _before(ef[_u(y)], egf[_u(y)], y, ef[_u(x)], egf[_u(x)], x):
                        dst[_u(k)] = y
                        b += 1
                    else:
                        dst[_u(k)] = x
                        a += 1
                    k += 1
                while a < mid:
                    dst[_u(k)] = src[_u(a)]
                    a += 1
                    k += 1
                while b < hi:
                    dst[_u(k)] = src[_u(b)]
                    b += 1
                    k += 1
                lo += 2 * width
            src, dst = dst, src
            width *= 2
        for i in range(m - 1):
            nxt[src[_u(i)]] = src[_u(i + 1)]
        nxt[src[_u(m - 1)]] = -1
        ring[_u(slot)] = src[_u(0)]

    @numba.njit(cache=True, nogil=True)
    def _fbucket(lat, ws, par, table, ring):
        """``_heap``'s search, to the bit, with a bucket queue on float f: for a closed-form
        heuristic (zero, Manhattan, octile) at weight 1, whatever the move costs (8-connected:
        1 and sqrt(2)).

        An entry goes to bucket ``floor(f * FSCALE)``, a monotone map of f, and a bucket is sorted by
        the heap's own key (f, then larger g, then the later push, compared as the same floats the
        heap compares) when it becomes current; a push into the current bucket, or below it (an f
        one rounding error under the popped one's), is inserted at its place in that order. So
        entries come off in exactly the heap's order. With a consistent heuristic every open entry
        lies within ``2 * max cost`` of the smallest f, so the buckets form a ring of
        ``len(ring)`` (:func:`_ring_size`); a push beyond it, or a closed node that gets cheaper
        (an inconsistent heuristic), returns HAND_OVER and the caller runs ``_heap``, which
        re-opens. Entries are stored by push id (f and g in the heap's rows, the node in ``en``);
        the workspace goes out reset."""
        masks, dr, dc, costs, _icosts, _guard, node_of_cell = lat
        g, _gi, parent, last_close, reach, close, _head, scratch, en, nxt, _keys, hp, order, _count, _pos = ws
        width, hkind, root, target, _reopen, tx, ty, hk, weight, prolong, limit, rel, full = par
        cap = len(close)
        nw = len(ring)
        mask = nw - 1
        nm = len(dr)
        ef = hp[0]
        egf = hp[1]
        moves = np.empty((3, nm), np.int64)  # as in the heap loop
        for m in range(nm):
            moves[0, m] = dr[m] * width + dc[m]
            moves[1, m] = dr[m]
            moves[2, m] = dc[m]
        f0 = weight * _hclosed(hkind, hk, tx, ty, root // width - 1, root % width - 1)
        ef[0] = f0
        egf[0] = 0.0
        en[0] = root
        nxt[0] = -1
        cur = np.int64(f0 * FSCALE)
        ring[cur & mask] = 0
        n_entries = 1
        remaining = 1
        g[root] = 0.0
        reach[0] = root
        n_reached = 1
        expanded = 0
        n_events = 0
        closed_at_target = -1
        stop_at = np.inf
        status = UNREACHABLE
        sorted_cur = np.int64(-1)
        while remaining > 0:
            while ring[_u(cur & mask)] < 0:
                cur += 1
            slot = cur & mask
            top = ring[_u(slot)]
            if sorted_cur != cur:
                if nxt[_u(top)] >= 0:  # two or more entries: sort them by the heap's key
                    ms = 0
                    se = top
                    while se >= 0:
                        order[_u(ms)] = se
                        ms += 1
                        se = nxt[_u(se)]
                    if ms <= 32:  # insertion sort, here: a call would incref every array it takes
                        for si in range(1, ms):
                            sx = order[_u(si)]
                            sj = si - 1
                            while sj >= 0:
                                sy = order[_u(sj)]
                                if not _before(ef[_u(sx)], egf[_u(sx)], sx, ef[_u(sy)], egf[_u(sy)], sy):
                                    break
                                order[_u(sj + 1)] = sy
                                sj -= 1
                            order[_u(sj + 1)] = sx
                        for si in range(ms - 1):
                            nxt[_u(order[_u(si)])] = order[_u(si + 1)]
                        nxt[_u(order[_u(ms - 1)])] = -1
                        ring[_u(slot)] = order[0]
                    else:
                        _fsort_long(ring, slot, ef, egf, nxt, order, scratch, ms)
                    top = ring[_u(slot)]
                sorted_cur = cur
            ring[_u(slot)] = nxt[_u(top)]
            remaining -= 1
            k = np.int64(en[_u(top)])
            if last_close[_u(k)] >= 0:
                continue
            gk = g[_u(k)]
            if egf[_u(top)] > gk:
                continue
            if expanded >= limit:
                status = NODE_LIMIT
                break
            if n_events == cap:
                status = OUT_OF_ROOM
                break
            close[_u(n_events)] = k
            last_close[_u(k)] = n_events
            n_events += 1
            expanded += 1
            if k == target and closed_at_target < 0:
                closed_at_target = expanded
                stop_at = prolong * closed_at_target
            if expanded >= stop_at:
                break
            r = k // width - 1
            cc = k % width - 1
            bits = np.int64(masks[_u(k)])
            while bits != 0:
                m = _ctz(bits)
                bits &= bits - 1
                v = k + moves[0, _u(m)]
                g2 = gk + costs[_u(m)]
                old = g[_u(v)]
                if old != np.inf:
                    if g2 >= old - rel * (1.0 + old):
                        continue
                    if last_close[_u(v)] >= 0:
                        status = HAND_OVER  # a closed node got cheaper: the heap loop re-opens
                        break
                else:
                    reach[_u(n_reached)] = v
                    n_reached += 1
                g[_u(v)] = g2
                parent[_u(v)] = k
                if n_entries == cap:
                    status = OUT_OF_ROOM
                    break
                f = g2 + weight * _hclosed(hkind, hk, tx, ty, r + moves[1, _u(m)], cc + moves[2, _u(m)])
                b = np.int64(f * FSCALE)
                if b >= cur + nw:
                    status = HAND_OVER  # beyond the ring: not a consistent search
                    break
                new = n_entries
                n_entries += 1
                ef[_u(new)] = f
                egf[_u(new)] = g2
                en[_u(new)] = v
                remaining += 1
                if b > cur:  # a later bucket: sorted when it becomes current
                    s2 = b & mask
                    nxt[_u(new)] = ring[_u(s2)]
                    ring[_u(s2)] = new
                    continue
                # the current bucket (or below it, which still comes before everything left): at its
                # place in the sorted list
                prev = np.int32(-1)
                e2 = ring[_u(slot)]
                while e2 >= 0 and _before(ef[_u(e2)], egf[_u(e2)], e2, f, g2, new):
                    prev = e2
                    e2 = nxt[_u(e2)]
                nxt[_u(new)] = e2
                if prev < 0:
                    ring[_u(slot)] = new
                else:
                    nxt[_u(prev)] = new
            if status >= OUT_OF_ROOM:
                break
        status, n_out, m, length, tcost, buf, gvals = _wrap_up(
            status, full, n_reached, n_events, root, target, closed_at_target, node_of_cell, reach, parent, last_close, close, g, np.inf
        )
        for i in range(nw):
            ring[i] = -1
        return (status, expanded, n_entries - 1, 0, closed_at_target, n_out, m, length, tcost, buf, gvals)

    @numba.njit(cache=True, nogil=True, inline="always")
    def _bucket_serves(bucket_ok, hkind, hk, weight, tx, ty):
        """Whether the bucket loop runs a search: whole-number move
        costs (``bucket_ok``), weight 1, and zero or Manhattan h towards a whole-number target."""
        if not bucket_ok or weight != 1.0:
            return False
        if hkind == ZERO:
            return True
        whole = tx == np.floor(tx) and ty == np.floor(ty) and max(abs(tx), abs(ty)) < 2**28
        return (hkind == OCTILE or hkind == LANDMARK) and hk == 0.0 and whole  # noqa: SIM109 (numba)

    @numba.njit(cache=True, nogil=True, inline="always")
    def _fbucket_serves(hkind, weight):
        """Whether the float bucket loop runs a search the integer one does not: a closed-form
        heuristic (zero or a lattice metric) at weight 1."""
        return weight == 1.0 and (hkind == ZERO or hkind == OCTILE)  # noqa: SIM109 (numba)

    @_intrinsic
    def _pointer(typingctx, address, dtype):
        """``address`` (an int64) as a typed pointer: ``numba.carray`` views it as an array."""
        ptr = _nt.CPointer(dtype.dtype)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(ptr))

        return ptr(address, dtype), codegen

    @numba.njit(cache=True, nogil=True, inline="always")
    def _view(t, i, dtype):
        return numba.carray(_pointer(t[2 * i], dtype), t[2 * i + 1])

    @numba.njit(cache=True, nogil=True, inline="always")
    def _view2(t, i, dtype, rows):
        return numba.carray(_pointer(t[2 * i], dtype), (rows, t[2 * i + 1]))

    @numba.njit(cache=True, nogil=True, inline="always")
    def _views(t):
        """The arrays of a workspace's address table (``Workspace.table``), in ``_TABLE_DTYPES``'s
        order: ``(lat_args, args, cell_of_node, ring)``."""
        u8, i32, i64, f64 = numba.uint8, numba.int32, numba.int64, numba.float64
        lat = (
            _view(t, 0, u8),
            _view(t, 1, i64),
            _view(t, 2, i64),
            _view(t, 3, f64),
            _view(t, 4, i32),
            _view(t, 5, u8),
            _view(t, 6, i32),
        )
        ws = (
            _view(t, 7, f64),
            _view(t, 8, i32),
            _view(t, 9, i32),
            _view(t, 10, i32),
            _view(t, 11, i32),
            _view(t, 12, i32),
            _view(t, 13, i32),
            _view(t, 14, i32),
            _view(t, 15, i32),
            _view(t, 16, i32),
            _view(t, 17, i64),
            _view2(t, 18, f64, 4),
            _view(t, 19, i32),
            _view(t, 20, i32),
            _view(t, 21, i32),
        )
        return lat, ws, _view(t, 22, i64), _view(t, 23, i32)

    @numba.njit(cache=True, nogil=True)
    def _one(t, par, table, bucket_ok):
        """One search, its arrays read from the address table ``t`` (``Workspace.table``): the
        single-query entry point, whose dispatch costs one array instead of 22. ``par`` as for
        ``_heap`` with ``full = 0``, except that root and target are node ids (mapped to cells here).
        Runs the bucket loop where it serves (``bucket_ok``: whole-number move costs; weight 1; zero
        or Manhattan h towards a whole-number target), else the heap loop. Returns ``(status,
        expanded, generated, reopened, closed_at_target, path_length, g_target, path)``, the path
        in node ids, root to target."""
        lat, ws, cell_of_node, ring = _views(t)
        width, hkind, root, target, reopen, tx, ty, hk, weight, prolong, limit, rel, _full = par
        par = (
            width,
            hkind,
            cell_of_node[root],
            cell_of_node[target],
            reopen,
            tx,
            ty,
            hk,
            weight,
            prolong,
            limit,
            rel,
            0,
        )
        st = HAND_OVER
        if _bucket_serves(bucket_ok, hkind, hk, weight, tx, ty):
            st, ex, ge, ro, at, _nr, _m, length, tc, buf, _gv = _bucket(lat, ws, par, table)
        elif _fbucket_serves(hkind, weight):
            st, ex, ge, ro, at, _nr, _m, length, tc, buf, _gv = _fbucket(lat, ws, par, table, ring)
        if st >= OUT_OF_ROOM:
            st, ex, ge, ro, at, _nr, _m, length, tc, buf, _gv = _heap(lat, ws, par, table)
        return st, ex, ge, ro, at, length, tc, buf[len(buf) - length :]

    @numba.njit(cache=True, nogil=True)
    def _batch_t(t, par, roots, goals, targets, bucket_ok, table):
        """``_batch`` with its arrays read from a workspace's address table (see ``_one``): a dispatch
        of one array instead of 23, about 10 us a call."""
        lat, ws, _cell_of_node, ring = _views(t)
        return _batch_body(lat, ws, par, roots, goals, targets, bucket_ok, ring, table)

    @numba.njit(cache=True, nogil=True)
    def _batch(lat, ws, par, roots, goals, targets, bucket_ok, ring, table):
        """``_batch_body`` for workspaces without an address table (masks wider than a byte)."""
        return _batch_body(lat, ws, par, roots, goals, targets, bucket_ok, ring, table)

    @numba.njit(cache=True, nogil=True, inline="always")
    def _batch_body(lat, ws, par, roots, goals, targets, bucket_ok, ring, table):
        """Many queries, one call: query ``q`` searches ``roots[q] -> goals[q]`` (cells) with the
        closed-form h towards ``targets[q]`` (``LANDMARK``: raised to the landmark bound of ``table``
        towards the goal); ``par`` as for one search (its root, target and h target are replaced per
        query). Returns per-query status, counters and cost, and the paths (node ids,
        root to target) as one CSR array. A query the bucket loop hands over is run by the heap loop."""
        width, hkind, _root, _target, reopen, _tx, _ty, hk, weight, prolong, limit, rel, _full = par
        nq = len(roots)
        status = np.empty(nq, np.int8)
        counts = np.empty((nq, 3), np.int64)
        cost = np.full(nq, np.inf)
        path_ptr = np.zeros(nq + 1, np.int64)
        chunks = []
        for q in range(nq):
            p = (
                width,
                hkind,
                roots[q],
                goals[q],
                reopen,
                targets[q, 0],
                targets[q, 1],
                hk,
                weight,
                prolong,
                limit,
                rel,
                0,
            )
            st = HAND_OVER
            if _bucket_serves(bucket_ok, hkind, hk, weight, targets[q, 0], targets[q, 1]):
                st, ex, ge, ro, at, nr, m, length, tc, buf, gv = _bucket(lat, ws, p, table)
            elif _fbucket_serves(hkind, weight):
                st, ex, ge, ro, at, nr, m, length, tc, buf, gv = _fbucket(lat, ws, p, table, ring)
            if st >= OUT_OF_ROOM:
                st, ex, ge, ro, at, nr, m, length, tc, buf, gv = _heap(lat, ws, p, table)
            status[q] = st
            counts[q, 0] = ex
            counts[q, 1] = ge
            counts[q, 2] = ro
            if st == FOUND:
                cost[q] = tc
            chunks.append(buf[len(buf) - length :])
            path_ptr[q + 1] = path_ptr[q] + length
        nodes = np.empty(path_ptr[nq], np.int32)
        for q in range(nq):
            nodes[path_ptr[q] : path_ptr[q + 1]] = chunks[q]
        return status, counts, cost, path_ptr, nodes


def run(graph, heuristic, root: int, target: int, *, weight, prolong, limit, reopen, rel_tol, full=True):
    """One search on ``graph.lattice`` (root and target are node ids). Returns ``(status, expanded,
    generated, reopened, closed_at_target, n_reached, n_closed_order, path_length, g_target, buf, g)``:
    ``buf`` packs ``reached | closed flags | final closing order | path`` (node ids), ``g`` is aligned
    with ``reached``; ``full=False``: the path alone (``n_reached = n_closed_order = 0``)."""
    lat = graph.lattice
    if heuristic.kind == INDEXED:  # the loops read one value per node (callers may cache as_table)
        heuristic = heuristic.as_table()
    kind = heuristic.kind
    tx, ty = (0.0, 0.0) if kind == ZERO else (float(heuristic.target[0]), float(heuristic.target[1]))
    k, weight = float(heuristic.k), float(weight)
    table = np.asarray(heuristic.table, dtype=np.float64) if kind in (TABLE, LANDMARK) else _NO_TABLE
    ws = workspace(graph)
    try:
        # the path alone: the single-query entry point, one address table for all the arrays; it
        # maps node ids to cells itself, the other loops take cells
        one = not full and ws.one_ok
        if not one:
            root, target = int(lat.cell_of_node[root]), int(lat.cell_of_node[target])
        par = (
            lat.width,
            kind,
            root,
            target,
            1 if reopen else 0,
            tx,
            ty,
            k,
            weight,
            float(prolong),
            float(limit),
            float(rel_tol),
            1 if full else 0,
        )
        if one:
            while True:
                st, ex, ge, ro, at, length, tc, path = _one(ws.table, par, table, ws.icosts is not None)
                if st != OUT_OF_ROOM:
                    return st, ex, ge, ro, at, 0, 0, length, tc, path, _NO_G
                ws.grow()
        if _bucket_serves(ws.icosts is not None, kind, k, weight, tx, ty):
            out = _bucket(ws.lat_args, ws.args, par, table)
            if out[0] < OUT_OF_ROOM:
                return out
        elif _fbucket_serves(kind, weight):
            out = _fbucket(ws.lat_args, ws.args, par, table, ws.ring)
            if out[0] < OUT_OF_ROOM:
                return out
        while True:
            out = _heap(ws.lat_args, ws.args, par, table)
            if out[0] != OUT_OF_ROOM:
                return out
            ws.grow()
    finally:
        ws.lock.release()


_NO_TABLE = np.zeros(1)
_NO_G = np.zeros(0)


def batch(
    graph, kind: int, k: float, targets, roots, goals, *, weight, limit, reopen, rel_tol, threads=1, table=None
):
    """Many queries of one lattice in compiled calls (see ``_batch``): ``roots``/``goals`` node ids,
    ``targets`` an ``(m, 2)`` array of the closed-form heuristic's target per query. ``threads > 1``
    deals the queries round-robin to that many threads (at most one a core, and each with at least
    :data:`MIN_QUERIES_PER_THREAD` queries), each with its own workspace (the loops release the
    GIL); each query's answer is the same. Returns ``(status int8[m], counts int64[m, 3]
    (expanded, generated, reopened), cost float64[m], path_ptr, path_nodes)``. ``table``: a
    ``LANDMARK`` kind's landmark table (:func:`~learnheur.search.compiled.landmark_table`), whose
    bound each query takes towards its goal."""
    lat = graph.lattice
    table = _NO_TABLE if table is None else np.asarray(table, dtype=np.float64)
    targets = np.ascontiguousarray(np.asarray(targets, dtype=np.float64).reshape(-1, 2))
    roots = lat.cell_of_node[np.asarray(roots, dtype=np.int64)]
    goals = lat.cell_of_node[np.asarray(goals, dtype=np.int64)]
    par = (
        int(lat.width),
        int(kind),
        0,
        0,
        int(bool(reopen)),
        0.0,
        0.0,
        float(k),
        float(weight),
        1.0,
        float(limit),
        float(rel_tol),
        0,
    )
    m = len(roots)
    parts = 1 if threads <= 1 else max(1, min(int(threads), CORES, m // MIN_QUERIES_PER_THREAD))
    if parts == 1:
        return _batch_in_workspace(graph, par, roots, goals, targets, table)
    # round-robin, not in blocks: a .scen file lists its queries by length
    deals = [np.arange(i, m, parts) for i in range(parts)]
    jobs = [
        _pool().submit(_batch_in_workspace, graph, par, roots[d], goals[d], targets[d], table) for d in deals[1:]
    ]
    outs = [_batch_in_workspace(graph, par, roots[deals[0]], goals[deals[0]], targets[deals[0]], table)]
    outs += [job.result() for job in jobs]
    status = np.empty(m, np.int8)
    counts = np.empty((m, 3), np.int64)
    cost = np.empty(m)
    lengths = np.empty(m, np.int64)
    for d, (st, cnt, cst, ptr, _nodes) in zip(deals, outs):
        status[d], counts[d], cost[d], lengths[d] = st, cnt, cst, np.diff(ptr)
    path_ptr = np.zeros(m + 1, np.int64)
    np.cumsum(lengths, out=path_ptr[1:])
    nodes = np.empty(path_ptr[-1], np.int32)
    for d, (_st, _cnt, _cst, ptr, part_nodes) in zip(deals, outs):
        # each node of this part's CSR goes to its query's place in the merged one
        shift = np.repeat(path_ptr[d] - ptr[:-1], np.diff(ptr))
        nodes[np.arange(len(part_nodes)) + shift] = part_nodes
    return status, counts, cost, path_ptr, nodes


#: ``batch`` gives each thread at least this many queries (fewer: fewer threads); a thread's start
#: costs about as much as a few short searches.
MIN_QUERIES_PER_THREAD = 4

_POOL: list = []


def _pool() -> ThreadPoolExecutor:
    """The threads ``batch`` hands its extra parts to, made on first use."""
    if not _POOL:
        with _KEEP_LOCK:
            if not _POOL:
                _POOL.append(ThreadPoolExecutor(max_workers=CORES, thread_name_prefix="learnheur"))
    return _POOL[0]


def _batch_in_workspace(graph, par, roots, goals, targets, table):
    """``_batch`` on cells, in a workspace of the graph (grown and run again if it runs out of room)."""
    ws = workspace(graph)
    try:
        while True:
            if ws.one_ok:
                out = _batch_t(ws.table, par, roots, goals, targets, ws.icosts is not None, table)
            else:
                out = _batch(ws.lat_args, ws.args, par, roots, goals, targets, ws.icosts is not None, ws.ring, table)
            if not (out[0] == OUT_OF_ROOM).any():
                return out
            ws.grow()
    finally:
        ws.lock.release()

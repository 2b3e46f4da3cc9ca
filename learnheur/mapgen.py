"""Procedural occupancy maps: the families learned heuristics train on.

Each generator takes a ``numpy.random.Generator`` and a ``(height, width)`` shape and returns a bool
array (``True`` = blocked), deterministic for a seeded generator. Domains draw training maps from
these families (``family=`` of the map-shaped domains); benchmark maps (MovingAI, the MP dataset)
are kept for testing only.

======================  ==========================================================================
family                  what it draws
======================  ==========================================================================
``"random"``            every cell blocked with probability ``density`` (the paper's maps)
``"rooms"``             a grid of rooms, 6-16 cells a side, walls with 1-3 cell doors, light clutter
``"corridors"``         a maze of corridors 1-3 cells wide with turns (a perfect maze, widened)
``"bugtraps"``          U-shaped traps of random size and orientation over sparse clutter
``"mixed"``             one of the above, chosen uniformly per map
======================  ==========================================================================

>>> import numpy as np
>>> from learnheur import mapgen
>>> occ = mapgen.generate("rooms", np.random.default_rng(0), (32, 32))
>>> occ.shape, occ.dtype, bool(0.05 < occ.mean() < 0.5)
((32, 32), dtype('bool'), True)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["FAMILIES", "bugtraps", "corridors", "generate", "random_clutter", "rooms"]


def random_clutter(rng: np.random.Generator, shape: tuple[int, int], density: float = 0.2) -> np.ndarray:
    """Every cell blocked independently with probability ``density``."""
    return rng.random(shape) < density


def rooms(rng: np.random.Generator, shape: tuple[int, int], density: float = 0.2) -> np.ndarray:
    """Walls on a jittered grid of rooms (6-16 cells a side), each wall segment with a door 1-3 cells
    wide, and clutter of a quarter of ``density`` inside the rooms."""
    h, w = shape
    occ = random_clutter(rng, shape, density / 4)

    def cuts(n: int) -> list[int]:
        out, x = [], int(rng.integers(6, 17))
        while x < n - 4:
            out.append(x)
            x += int(rng.integers(6, 17))
        return out

    rows, cols = cuts(h), cuts(w)
    rb, cb = [0, *rows, h], [0, *cols, w]
    for r in rows:
        occ[r, :] = True
    for c in cols:
        occ[:, c] = True
    for r in rows:  # a door in each horizontal wall segment between two vertical walls
        for a, b in zip(cb[:-1], cb[1:]):
            _door(rng, occ, r, a + 1 if a else 0, b, axis=1)
    for c in cols:
        for a, b in zip(rb[:-1], rb[1:]):
            _door(rng, occ, c, a + 1 if a else 0, b, axis=0)
    return occ


def _door(rng, occ, line: int, lo: int, hi: int, axis: int) -> None:
    if hi - lo < 1:
        return
    width = int(min(rng.integers(1, 4), hi - lo))
    start = int(rng.integers(lo, hi - width + 1))
    if axis == 1:
        occ[line, start : start + width] = False
    else:
        occ[start : start + width, line] = False


def corridors(rng: np.random.Generator, shape: tuple[int, int], density: float = 0.0) -> np.ndarray:
    """A perfect maze (depth-first, so long corridors with turns) whose corridors are 1-3 cells wide
    (one width per map) with one-cell walls; a few extra openings (5 % of the walls) add loops."""
    h, w = shape
    width = int(rng.integers(1, 4))
    pitch = width + 1
    nr, nc = max(1, (h - 1) // pitch), max(1, (w - 1) // pitch)
    occ = np.ones(shape, dtype=bool)

    def carve(r: int, c: int) -> None:
        occ[1 + r * pitch : 1 + r * pitch + width, 1 + c * pitch : 1 + c * pitch + width] = False

    seen = np.zeros((nr, nc), dtype=bool)
    r0, c0 = int(rng.integers(nr)), int(rng.integers(nc))
    stack = [(r0, c0)]
    seen[r0, c0] = True
    carve(r0, c0)
    while stack:
        r, c = stack[-1]
        options = [
            (r + dr, c + dc)
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= r + dr < nr and 0 <= c + dc < nc and not seen[r + dr, c + dc]
        ]
        if not options:
            stack.pop()
            continue
        r2, c2 = options[int(rng.integers(len(options)))]
        _open_between(occ, r, c, r2, c2, pitch, width)
        seen[r2, c2] = True
        carve(r2, c2)
        stack.append((r2, c2))
    for _ in range(int(0.05 * nr * nc)):
        r, c = int(rng.integers(nr)), int(rng.integers(nc))
        dr, dc = ((1, 0), (0, 1))[int(rng.integers(2))]
        if r + dr < nr and c + dc < nc:
            _open_between(occ, r, c, r + dr, c + dc, pitch, width)
    if density > 0:
        occ |= random_clutter(rng, shape, density / 4)
    return occ


def _open_between(occ, r, c, r2, c2, pitch, width) -> None:
    top, left = 1 + min(r, r2) * pitch, 1 + min(c, c2) * pitch
    if r != r2:
        occ[top : top + pitch + width, left : left + width] = False
    else:
        occ[top : top + width, left : left + pitch + width] = False


def bugtraps(rng: np.random.Generator, shape: tuple[int, int], density: float = 0.1) -> np.ndarray:
    """U-shaped traps (arms 4-16 cells, one per 400 cells, open on a random side) over clutter of
    half of ``density``: the maps where a straight-line bound misleads search most."""
    h, w = shape
    occ = random_clutter(rng, shape, density / 2)
    for _ in range(max(1, (h * w) // 400)):
        a, b = int(rng.integers(4, 17)), int(rng.integers(4, 17))
        r, c = int(rng.integers(0, max(1, h - a))), int(rng.integers(0, max(1, w - b)))
        trap = np.zeros((a, b), dtype=bool)
        trap[0, :] = trap[-1, :] = trap[:, 0] = True
        trap[1:-1, -1] = False  # open on the right, then turned
        k = int(rng.integers(4))
        trap = np.rot90(trap, k)
        th, tw = trap.shape
        occ[r : r + th, c : c + tw] |= trap[: h - r, : w - c]
    return occ


#: name -> generator(rng, shape, density). ``"mixed"`` is handled by :func:`generate`.
FAMILIES: dict[str, Callable[..., np.ndarray]] = {
    "random": random_clutter,
    "rooms": rooms,
    "corridors": corridors,
    "bugtraps": bugtraps,
}


def generate(
    family: str, rng: np.random.Generator, shape: tuple[int, int], density: float = 0.2
) -> np.ndarray:
    """A map of ``family`` (a key of :data:`FAMILIES` or ``"mixed"``); ``density`` as each generator
    reads it. Raises :class:`ValueError` naming the families for an unknown one."""
    if family == "mixed":
        family = sorted(FAMILIES)[int(rng.integers(len(FAMILIES)))]
    try:
        gen = FAMILIES[family]
    except KeyError:
        raise ValueError(
            f"unknown map family {family!r}; choose one of {', '.join([*FAMILIES, 'mixed'])}"
        ) from None
    return np.asarray(gen(rng, tuple(shape), density), dtype=bool)

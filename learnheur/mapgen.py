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
``"caves"``             cellular-automaton caves: smooth walls, chambers joined by narrow passages
``"city"``              city blocks (6-24 cells) between streets 1-6 cells wide, some blocks open
``"open"``              open terrain: a few scattered rectangles and blobs, 3-12 % blocked
``"mixed"``             one of the above, chosen uniformly per map
``"multiscale"``        ``"mixed"`` drawn at 1/s of the size and scaled up by s, s in {1, 2, 4}
                        (s halved while the drawn map would be under 16 cells a side): the same
                        shapes with corridors, doors and blocks 2x and 4x as wide
======================  ==========================================================================

``generate(..., scale=s)`` scales any family that way: features grow with the map instead of staying
a few cells wide, which is what large game and city maps look like to a 64x64 training window.

>>> import numpy as np
>>> from learnheur import mapgen
>>> occ = mapgen.generate("rooms", np.random.default_rng(0), (32, 32))
>>> occ.shape, occ.dtype, bool(0.05 < occ.mean() < 0.5)
((32, 32), dtype('bool'), True)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = [
    "FAMILIES",
    "NAMES",
    "SCALES",
    "bugtraps",
    "caves",
    "check_family",
    "city",
    "corridors",
    "generate",
    "open_terrain",
    "random_clutter",
    "rooms",
]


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


def caves(rng: np.random.Generator, shape: tuple[int, int], density: float = 0.0) -> np.ndarray:
    """Caves by cellular automaton: 45 % random fill, five rounds of "blocked iff at least 5 of the 9
    cells around are", a solid border of width 1; ``density`` adds clutter at a quarter of it."""
    h, w = shape
    occ = rng.random(shape) < 0.45
    for _ in range(5):
        p = np.pad(occ, 1, constant_values=True).astype(np.int8)
        count = sum(p[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] for dr in (-1, 0, 1) for dc in (-1, 0, 1))
        occ = count >= 5
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    if density > 0:
        occ |= random_clutter(rng, shape, density / 4)
    return occ


def city(rng: np.random.Generator, shape: tuple[int, int], density: float = 0.0) -> np.ndarray:
    """City blocks: rows and columns of blocks 6-24 cells long (at most a third of the map) between
    streets 1-6 cells wide (one street width drawn per street); 15 % of the blocks are left open
    (squares, parks)."""
    h, w = shape

    def spans(n: int) -> list[tuple[int, int]]:
        out, x = [], int(rng.integers(0, 4))
        hi = max(3, min(25, n // 3 + 1))
        while x < n:
            size = int(rng.integers(min(6, hi - 1), hi))
            out.append((x, min(n, x + size)))
            x += size + int(rng.integers(1, 7))
        return out

    occ = np.zeros(shape, dtype=bool)
    for r0, r1 in spans(h):
        for c0, c1 in spans(w):
            if rng.random() >= 0.15:
                occ[r0:r1, c0:c1] = True
    if density > 0:
        occ |= random_clutter(rng, shape, density / 4) & ~occ
    return occ


def open_terrain(rng: np.random.Generator, shape: tuple[int, int], density: float = 0.0) -> np.ndarray:
    """Mostly open ground: scattered rectangles (2-10 cells a side) and single cells until 3-12 % of
    the map is blocked (``density`` is not read: the family is defined by being sparse)."""
    h, w = shape
    occ = rng.random(shape) < 0.01
    target = float(rng.uniform(0.03, 0.12))
    while occ.mean() < target:
        a, b = int(rng.integers(2, 11)), int(rng.integers(2, 11))
        r, c = int(rng.integers(0, max(1, h - a + 1))), int(rng.integers(0, max(1, w - b + 1)))
        occ[r : r + a, c : c + b] = True
    return occ


#: name -> generator(rng, shape, density). ``"mixed"`` and ``"multiscale"`` are handled by
#: :func:`generate`.
FAMILIES: dict[str, Callable[..., np.ndarray]] = {
    "random": random_clutter,
    "rooms": rooms,
    "corridors": corridors,
    "bugtraps": bugtraps,
    "caves": caves,
    "city": city,
    "open": open_terrain,
}

#: The scale factors ``"multiscale"`` draws from.
SCALES = (1, 2, 4)

#: Every name :func:`generate` accepts.
NAMES = (*FAMILIES, "mixed", "multiscale")


def check_family(family: str) -> str:
    """``family`` if :func:`generate` knows it; else :class:`ValueError` naming the choices."""
    if family not in NAMES:
        raise ValueError(f"unknown map family {family!r}; choose one of {', '.join(NAMES)}")
    return str(family)


def generate(
    family: str,
    rng: np.random.Generator,
    shape: tuple[int, int],
    density: float = 0.2,
    *,
    scale: int = 1,
) -> np.ndarray:
    """A map of ``family`` (a name of :data:`NAMES`); ``density`` as each generator reads it.

    ``scale = s`` draws the map at ``ceil(shape / s)`` and repeats every cell ``s x s`` times (then
    crops to ``shape``). Raises :class:`ValueError` naming the families for an unknown one.
    """
    check_family(family)
    if not (isinstance(scale, (int, np.integer)) and scale >= 1):
        raise ValueError(f"scale must be a whole number >= 1, got {scale!r}")
    h, w = (int(x) for x in shape)
    if family == "multiscale":  # never below 16 cells a side at the drawn resolution
        s = SCALES[int(rng.integers(len(SCALES)))]
        while s > 1 and min(h, w) // (scale * s) < 16:
            s //= 2
        family, scale = "mixed", int(scale) * s
    if family == "mixed":
        family = sorted(FAMILIES)[int(rng.integers(len(FAMILIES)))]
    if scale > 1:
        small = FAMILIES[family](rng, (-(-h // scale), -(-w // scale)), density)
        big = np.repeat(np.repeat(np.asarray(small, dtype=bool), scale, axis=0), scale, axis=1)
        return np.ascontiguousarray(big[:h, :w])
    return np.asarray(FAMILIES[family](rng, (h, w), density), dtype=bool)

"""Readers for real grid maps: MovingAI ``.map``/``.scen`` files and the MP dataset's ``.npz``.

All readers return occupancy arrays with ``True`` = blocked and states as ``(row, col)``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

__all__ = [
    "MapFormatError",
    "MovingAIQuery",
    "load_movingai_map",
    "load_movingai_scen",
    "load_mpd",
    "load_map",
]

#: Characters MovingAI marks passable; everything else (``@ O T W`` ...) is blocked.
PASSABLE = frozenset(".GS")
MPD_SPLITS = {"train": 0, "val": 4, "test": 8}


class MapFormatError(ValueError):
    """A map or scenario file that does not follow its format; the message names file and line."""


@dataclasses.dataclass(frozen=True)
class MovingAIQuery:
    """One row of a MovingAI ``.scen`` file, converted to ``(row, col)`` states.

    ``optimal_length`` is the file's 8-connected octile length; it is a reference only for that cost
    model (compute 4-connected references by search).
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def load_movingai_map(path: str | os.PathLike) -> np.ndarray:
    """Read a MovingAI ``.map`` file into a ``(height, width)`` bool array, ``True`` = blocked."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFormatError(f"{path}: cannot read map file: {exc}") from exc
    header: dict[str, str] = {}
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        if line.lower() == "map":
            break
        parts = line.split()
        if len(parts) != 2:
            raise MapFormatError(f"{path}:{i}: expected a header line 'key value' or 'map', got {line!r}")
        header[parts[0].lower()] = parts[1]
    else:
        raise MapFormatError(f"{path}: no 'map' line: not a MovingAI .map file")
    try:
        height, width = int(header["height"]), int(header["width"])
    except KeyError as exc:
        raise MapFormatError(f"{path}: header lacks {exc.args[0]!r}") from None
    except ValueError:
        raise MapFormatError(f"{path}: height and width must be integers, got {header}") from None
    if height <= 0 or width <= 0:
        raise MapFormatError(f"{path}: height and width must be positive, got {height}x{width}")
    rows = [ln.rstrip("\r\n") for ln in lines[i : i + height]]
    if len(rows) != height:
        raise MapFormatError(f"{path}: header says height {height} but the map has {len(rows)} rows")
    for r, row in enumerate(rows):
        if len(row) != width:
            raise MapFormatError(
                f"{path}:{i + r + 1}: row {r} has {len(row)} cells, header says width {width}"
            )
    chars = np.frombuffer("".join(rows).encode("latin-1"), dtype=np.uint8).reshape(height, width)
    passable = np.isin(chars, np.frombuffer("".join(sorted(PASSABLE)).encode(), dtype=np.uint8))
    return ~passable


def load_movingai_scen(path: str | os.PathLike) -> list[MovingAIQuery]:
    """Read a MovingAI ``.scen`` file (``version 1``) into :class:`MovingAIQuery` rows."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFormatError(f"{path}: cannot read scenario file: {exc}") from exc
    queries = []
    for n, line in enumerate(lines, start=1):
        if not line.strip() or line.lower().startswith("version"):
            continue
        parts = line.split()
        if len(parts) != 9:
            raise MapFormatError(f"{path}:{n}: expected 9 fields, got {len(parts)}: {line!r}")
        try:
            b, w, h, sx, sy, gx, gy = (int(parts[k]) for k in (0, 2, 3, 4, 5, 6, 7))
            length = float(parts[8])
        except ValueError:
            raise MapFormatError(f"{path}:{n}: non-numeric field in {line!r}") from None
        queries.append(MovingAIQuery(b, parts[1], w, h, (sy, sx), (gy, gx), length))
    return queries


def load_mpd(path: str | os.PathLike, split: str = "train") -> tuple[np.ndarray, np.ndarray]:
    """Read one split of an MP-dataset ``.npz`` (Neural A*'s format).

    Returns
    -------
    occupancy : (N, H, W) bool array, ``True`` = blocked (the file stores 1 = free).
    goals : (N, 2) int array of ``(row, col)`` goal cells.
    """
    if split not in MPD_SPLITS:
        raise ValueError(f"MP dataset split must be one of {', '.join(MPD_SPLITS)}, not {split!r}")
    path = Path(path)
    base = MPD_SPLITS[split]
    try:
        with np.load(path) as data:
            maps = data[f"arr_{base}"]
            goal_maps = data[f"arr_{base + 1}"]
    except (OSError, ValueError, KeyError) as exc:
        raise MapFormatError(f"{path}: not an MP-dataset .npz with arrays arr_0..arr_11: {exc}") from exc
    if maps.ndim != 3 or goal_maps.reshape(len(goal_maps), -1).shape[1] != maps.shape[1] * maps.shape[2]:
        raise MapFormatError(f"{path}: unexpected shapes {maps.shape} and {goal_maps.shape}")
    flat = goal_maps.reshape(len(goal_maps), -1).argmax(axis=1)
    goals = np.stack(np.unravel_index(flat, maps.shape[1:]), axis=1).astype(np.int64)
    return maps < 0.5, goals


def load_map(path: str | os.PathLike, split: str = "train") -> np.ndarray:
    """Occupancy maps from any supported file, always as an ``(N, H, W)`` bool array."""
    suffix = Path(path).suffix.lower()
    if suffix == ".map":
        return load_movingai_map(path)[None]
    if suffix == ".npz":
        return load_mpd(path, split)[0]
    raise MapFormatError(
        f"{path}: unknown map format {suffix!r}; expected a MovingAI .map or an MP-dataset .npz"
    )

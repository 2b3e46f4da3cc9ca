"""Independent oracles and shared-data helpers for the tests."""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
# Real benchmark data lives beside the checkout (../shared/data); tests that need it skip without it.
SHARED_DATA = Path(os.environ.get("LEARNHEUR_SHARED_DATA", REPO.parent / "shared" / "data"))


def shared_file(rel: str) -> Path:
    """A file of the shared benchmark data; a skip without it, but a failure under CI (which always
    has it, so a silent skip there would hide a broken path)."""
    path = SHARED_DATA / rel
    if not path.exists():
        message = f"shared data {rel} not found under {SHARED_DATA}"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"{message}; CI always has it")
        pytest.skip(message)
    return path


def grid_graph(
    occupancy: np.ndarray, connectivity: int = 4, diagonal: float = 2**0.5, corner_cutting=False
) -> nx.Graph:
    """An independent networkx model of a grid (the oracle), built without learnheur code."""
    h, w = occupancy.shape
    graph = nx.Graph()
    for r in range(h):
        for c in range(w):
            if occupancy[r, c]:
                continue
            graph.add_node((r, c))
            moves = [(0, 1, 1.0), (1, 0, 1.0)]
            if connectivity == 8:
                moves += [(1, 1, diagonal), (1, -1, diagonal)]
            for dr, dc, cost in moves:
                r2, c2 = r + dr, c + dc
                if not (0 <= r2 < h and 0 <= c2 < w) or occupancy[r2, c2]:
                    continue
                if dr and dc and not corner_cutting and (occupancy[r2, c] or occupancy[r, c2]):
                    continue
                graph.add_edge((r, c), (r2, c2), weight=cost)
    return graph


def bfs_distances(occupancy: np.ndarray, source: tuple[int, int]) -> dict[tuple[int, int], int]:
    """4-connected unit-cost distances by breadth-first search (a second, simpler oracle)."""
    h, w = occupancy.shape
    dist = {source: 0}
    q = deque([source])
    while q:
        r, c = q.popleft()
        for r2, c2 in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= r2 < h and 0 <= c2 < w and not occupancy[r2, c2] and (r2, c2) not in dist:
                dist[(r2, c2)] = dist[(r, c)] + 1
                q.append((r2, c2))
    return dist

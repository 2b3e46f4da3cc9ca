"""Bounded per-goal caches kept in a problem's cache.

Problems made with :meth:`learnheur.domain.Problem.with_endpoints` share one cache (every ``.scen``
query of a map does). A learned field and the tables made from it are per goal and as large as the
map (2 MB each on 512x512), so caching them for every goal ever queried grows without bound in a
long-running planner. :func:`per_goal` keeps the data of the most recently used goals only.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable
from typing import Any

#: Goals whose fields and tables a heuristic keeps per shared problem cache, by default.
CACHED_GOALS = 16


class LRU(OrderedDict):
    """A dict holding at most ``maxsize`` entries; adding one more drops the least recently used."""

    def __init__(self, maxsize: int):
        super().__init__()
        if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 1:
            raise ValueError(f"a cache must hold at least one entry, got maxsize={maxsize!r}")
        self.maxsize = maxsize

    def entry(self, key: Hashable) -> dict[Any, Any]:
        """The dict stored under ``key`` (a new one if absent), marked as the most recently used."""
        if key in self:
            self.move_to_end(key)
            return self[key]
        value: dict[Any, Any] = {}
        self[key] = value
        while len(self) > self.maxsize:
            self.popitem(last=False)
        return value


def per_goal(cache: dict, owner: Hashable, goal: Hashable, maxsize: int = CACHED_GOALS) -> dict[Any, Any]:
    """``owner``'s dict for ``goal`` inside the problem cache ``cache``; the ``maxsize`` most recently
    used goals are kept, older ones dropped with everything cached for them."""
    lru = cache.get((owner, "per-goal"))
    if lru is None:
        lru = cache[(owner, "per-goal")] = LRU(maxsize)
    return lru.entry(goal)

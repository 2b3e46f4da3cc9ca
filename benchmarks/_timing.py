"""Wall-clock helpers shared by the benchmark scripts (this machine is shared and noisy: medians)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_time(repeat: int, fn: Callable[..., Any], *args: Any, warmup: bool = False, **kwargs: Any):
    """``(median seconds, last result)`` of ``repeat`` calls ``fn(*args, **kwargs)``, after one untimed
    call with ``warmup``."""
    if warmup:
        fn(*args, **kwargs)
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result

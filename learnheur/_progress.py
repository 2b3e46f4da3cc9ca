"""A dependency-free progress bar on stderr (a carriage-return bar on a terminal, sparse lines elsewhere)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``with Progress(total, "generate") as bar: bar.update(n)``; ``enabled=False`` makes it silent."""

    def __init__(
        self,
        total: int,
        desc: str = "",
        *,
        enabled: bool = True,
        stream: TextIO | None = None,
        unit: str = "",
    ):
        self.total = max(int(total), 0)
        self.desc = desc
        self.unit = unit
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.count = 0
        self._resumed = 0  # items done before this run: shown, but not part of the rate
        self.postfix = ""
        self._t0 = time.perf_counter()
        self._last = -1.0
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        self.count += n
        if postfix is not None:
            self.postfix = postfix
        now = time.perf_counter()
        # A terminal gets ~10 redraws a second; a log gets a line every 10 % or 30 s.
        step = 0.1 if self._tty else 30.0
        pct_line = self.total and (10 * self.count // self.total) != (10 * (self.count - n) // self.total)
        if self.count >= self.total or now - self._last >= step or (not self._tty and pct_line):
            self._draw(now)

    def resume(self, n: int, postfix: str | None = None) -> None:
        """Count ``n`` items done before this run (a resumed job): the bar shows them, and the
        estimate of the time left uses only the rate of the items done since."""
        self._resumed += n
        self.update(n, postfix)

    def _draw(self, now: float) -> None:
        if not self.enabled:
            return
        self._last = now
        elapsed = now - self._t0
        frac = self.count / self.total if self.total else 1.0
        fresh = self.count - self._resumed
        if self.count >= self.total:
            eta = f"{0:5.0f}s"
        else:
            eta = f"{elapsed * (self.total - self.count) / fresh:5.0f}s" if fresh > 0 else "    ?"
        bar = "#" * int(20 * frac) + "-" * (20 - int(20 * frac))
        msg = f"{self.desc} [{bar}] {self.count}/{self.total}{self.unit} {elapsed:6.1f}s eta {eta} {self.postfix}"
        if self._tty:
            self.stream.write("\r" + msg.ljust(100))
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()

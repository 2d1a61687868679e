"""A one-line progress bar on stderr (only drawn when stderr is a terminal)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _clock(s: float) -> str:
    s = max(0, int(s))
    return f"{s // 60:d}:{s % 60:02d}"


class Progress:
    """``update(done)`` redraws at most 10 times a second; ``close()`` ends the line."""

    def __init__(self, total: int, label: str = "", stream: TextIO | None = None, enabled: bool | None = None) -> None:
        self.total, self.label = max(1, int(total)), label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._drawn = False

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < 0.1 and done < self.total:
            return
        self._last = now
        f = min(1.0, done / self.total)
        width = 30
        bar = "#" * int(f * width) + "-" * (width - int(f * width))
        el = now - self.t0
        eta = el * (1 - f) / f if f > 0 else 0.0
        self.stream.write(f"\r{self.label} [{bar}] {100 * f:5.1f}%  step {done}/{self.total}  "
                          f"{_clock(el)} elapsed, {_clock(eta)} left ")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

"""A dependency-free progress line: simulated time, phase and an ETA, redrawn in place on a terminal."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """Reports ``done`` of ``total`` (simulated seconds, an upper bound) with a phase label.

    On a terminal the line is redrawn every ``interval`` s of wall time; elsewhere a line is printed
    every ``10 * interval`` s. ``enabled=False`` prints nothing.
    """

    def __init__(self, total: float, enabled: bool = True, stream=None, interval: float = 0.5, width: int = 24):
        self.total, self.enabled, self.width = float(total), bool(enabled), width
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval if self.tty else 10.0 * interval
        self.start = time.perf_counter()
        self.last = -1e9

    def update(self, done: float, phase: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        frac = min(1.0, done / self.total) if self.total > 0 else 1.0
        wall = now - self.start
        eta = wall / frac * (1.0 - frac) if frac > 0 else float("nan")
        bar = "#" * int(frac * self.width) + "-" * (self.width - int(frac * self.width))
        line = f"[{bar}] t = {done:7.3f} s  {phase:<28}  wall {wall:6.0f} s  ETA <= {eta:6.0f} s"
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()

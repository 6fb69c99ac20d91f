"""A minimal progress bar on stderr, shown only on a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Progress of a task with a known number of steps.

    Draws ``label [#####.....] 12/40 3.1s`` on ``stream`` when it is a terminal
    and ``enabled``; otherwise does nothing. Use as a context manager.

    Parameters
    ----------
    total : int
    label : str
    enabled : bool
    stream : text stream, default stderr
    """

    def __init__(self, total: int, label: str = "", *, enabled: bool = True, stream: TextIO | None = None):
        self.total = max(1, int(total))
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.done = 0
        self._t0 = time.monotonic()
        self._last = 0.0

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` steps and redraw (at most 20 times a second)."""
        self.done = min(self.total, self.done + n)
        now = time.monotonic()
        if self.enabled and (now - self._last > 0.05 or self.done == self.total):
            self._last = now
            width = 30
            filled = int(width * self.done / self.total)
            self.stream.write(
                f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
                f"{self.done}/{self.total} {now - self._t0:.1f}s"
            )
            self.stream.flush()

    def set(self, done: int, total: int) -> None:
        """Show ``done`` of ``total`` steps (a callback for work that reports its own progress)."""
        self.total = max(1, int(total))
        self.update(int(done) - self.done)

    def close(self) -> None:
        """End the bar's line."""
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
            self.enabled = False

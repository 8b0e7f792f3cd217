"""One progress helper for long work: a callback ``progress(fraction, label)`` (fraction 0..1, what
runs), called by the robot stages, the simulator, gap filling and the bench; the CLI's terminal bar
(:func:`terminal_progress`) and the browser's progress bars are its two listeners."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator
from typing import TextIO

#: progress(fraction in 0..1, label): how far the work is and what it does.
Progress = Callable[[float, str], None]


def no_progress(fraction: float, label: str) -> None:
    """The listener of work nobody watches."""


class TerminalProgress:
    """A one-line bar on ``stream`` (default stderr), redrawn at most every ``interval_s``; writes
    nothing unless the stream is a terminal, so pipes and logs stay clean."""

    def __init__(self, stream: TextIO | None = None, interval_s: float = 0.2, width: int = 24) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.active = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = interval_s
        self.width = width
        self._last = -1.0
        self._shown = False

    def __call__(self, fraction: float, label: str) -> None:
        if not self.active:
            return
        now = time.monotonic()
        if now - self._last < self.interval_s and fraction < 1.0:
            return
        self._last = now
        f = min(max(float(fraction), 0.0), 1.0)
        filled = int(round(f * self.width))
        self.stream.write(f"\r{label[:60]:<60} [{'#' * filled}{'.' * (self.width - filled)}] {100 * f:3.0f}%")
        self.stream.flush()
        self._shown = True

    def close(self) -> None:
        """End the bar's line (if one was drawn)."""
        if self._shown:
            self.stream.write("\r" + " " * (self.width + 68) + "\r")
            self.stream.flush()
            self._shown = False


@contextlib.contextmanager
def terminal_progress(stream: TextIO | None = None) -> Iterator[Progress]:
    """``with terminal_progress() as progress:`` a TerminalProgress, its line cleared at the end."""
    bar = TerminalProgress(stream)
    try:
        yield bar
    finally:
        bar.close()

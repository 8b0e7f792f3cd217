"""One progress helper for long work: a callback ``progress(fraction, label)`` (fraction 0..1, what
runs), called by the robot stages, the simulator, gap filling and the bench; the CLI's terminal bar
(:func:`terminal_progress`) and the browser's progress bars are its two listeners.

The planners take no callback argument (their stages are called through the method table and
their caches); they report through **checkpoints** instead: ``checkpoint(fraction, label)`` calls
the listener the calling thread installed with ``with listening(progress):`` (none: nothing
happens); ``with span(lo, hi):`` maps the checkpoints of a nested piece of work into ``lo..hi`` of
the whole, ``step(label)`` is one more of a span's counted steps and ``partway(fraction, label)``
a share of the way to the next (long work between two steps). A listener stops the work by
raising :class:`Cancelled` from a checkpoint (cooperative cancellation: the planner's caches keep
only finished stages)."""

from __future__ import annotations

import contextlib
import contextvars
import sys
import time
from collections.abc import Callable, Iterator
from typing import TextIO

#: progress(fraction in 0..1, label): how far the work is and what it does.
Progress = Callable[[float, str], None]


def no_progress(fraction: float, label: str) -> None:
    """The listener of work nobody watches."""


class Cancelled(Exception):
    """Raised by a checkpoint's listener to stop the work (a newer request supersedes it, or the
    user cancelled it); not an error of the input."""


_listener: contextvars.ContextVar[Progress | None] = contextvars.ContextVar("workbench_progress", default=None)
_counter: contextvars.ContextVar[Callable[[str, float | None], None] | None] = contextvars.ContextVar("workbench_steps", default=None)


@contextlib.contextmanager
def listening(progress: Progress) -> Iterator[None]:
    """``with listening(progress):`` the checkpoints of this thread's work call ``progress``."""
    token = _listener.set(progress)
    try:
        yield
    finally:
        _listener.reset(token)


def checkpoint(fraction: float, label: str) -> None:
    """Report ``fraction`` (0..1) of the work and what runs to the listener installed with
    :func:`listening` (if any); the listener may raise :class:`Cancelled` here."""
    listener = _listener.get()
    if listener is not None:
        listener(fraction, label)


@contextlib.contextmanager
def span(lo: float, hi: float, steps: int = 0) -> Iterator[None]:
    """``with span(lo, hi):`` the checkpoints inside report ``lo + (hi - lo) * fraction`` (fraction
    clamped to 0..1). With ``steps`` n > 0 the work inside also counts its :func:`step` calls: the
    k-th reports k / n (at most (n - 1) / n: the count is an upper bound). Also a decorator:
    ``span(lo, hi)(work)(*args)`` runs ``work`` inside it."""
    outer = _listener.get()
    if outer is None:
        yield
        return
    done, shown = [0], [0.0]  # steps counted; the most of the span the counted checkpoints reported

    def inner(fraction: float, label: str) -> None:
        outer(lo + (hi - lo) * min(max(float(fraction), 0.0), 1.0), label)

    def count(label: str, part: float | None) -> None:
        if part is None:
            done[0] += 1
        position = done[0] + (0.0 if part is None else min(max(float(part), 0.0), 1.0))
        shown[0] = max(shown[0], min(position, steps - 1) / steps)  # (never back: partway may run twice a step)
        inner(shown[0], label)

    token = _counter.set(count) if steps > 0 else None
    try:
        with listening(inner):
            yield
    finally:
        if token is not None:
            _counter.reset(token)


def step(label: str) -> None:
    """A checkpoint one step further into the work of the innermost ``span(..., steps=n)``; outside
    one, a checkpoint at 0 (still where a listener may stop the work)."""
    count = _counter.get()
    if count is not None:
        count(label, None)
    else:
        checkpoint(0.0, label)


def partway(fraction: float, label: str) -> None:
    """A checkpoint ``fraction`` (0..1) of the way from the innermost ``span(..., steps=n)``'s last
    :func:`step` to its next, never below what the span reported already (long work between two steps:
    the bar moves, and a listener may stop the work there); outside one, a checkpoint at 0."""
    count = _counter.get()
    if count is not None:
        count(label, fraction)
    else:
        checkpoint(0.0, label)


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
def terminal_progress(stream: TextIO | None = None) -> Iterator[TerminalProgress]:
    """``with terminal_progress() as progress:`` a TerminalProgress, its line cleared at the end."""
    bar = TerminalProgress(stream)
    try:
        yield bar
    finally:
        bar.close()

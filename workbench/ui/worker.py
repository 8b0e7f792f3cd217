"""A single background worker where the latest request wins (no viser here).

GUI callbacks run concurrently in viser's thread pool and may finish out of order; they only
``submit`` a request. One thread takes the newest request, runs the job, and meanwhile newer
submissions overwrite the one waiting slot, so a burst of slider moves coalesces into at most one
running and one waiting job. Every request carries a generation number; a job asks
``is_stale(gen)`` to abandon work or skip publishing when something newer is waiting (the plan
job does so at the planner's progress checkpoints, :mod:`workbench.progress`).

The app uses one worker for the geometry wave (regions to path) and is built to add a second one
for the robot wave (IK, collision, timing), whose jobs check the geometry generation they belong
to before they publish.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

log = logging.getLogger("workbench.ui")

Job = Callable[[int, Any], None]


class LatestWorker:
    """Runs ``job(generation, request)`` on one thread for the newest submitted request only."""

    def __init__(self, name: str, job: Job) -> None:
        self._name = name
        self._job = job
        self._cond = threading.Condition()
        self._pending: tuple[int, Any] | None = None
        self._running: int | None = None
        self._generation = 0
        self._completed = 0
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name=f"workbench-{name}", daemon=True)
        self._thread.start()

    # ---------------------------------------------------------------------------------- public

    def submit(self, request: Any) -> int:
        """Queue ``request`` (replacing any waiting one); returns its generation."""
        with self._cond:
            self._generation += 1
            self._pending = (self._generation, request)
            self._cond.notify_all()
            return self._generation

    @property
    def generation(self) -> int:
        """The newest generation submitted."""
        with self._cond:
            return self._generation

    def is_stale(self, generation: int) -> bool:
        """True when a newer request than ``generation`` has been submitted."""
        with self._cond:
            return generation < self._generation

    def busy(self) -> bool:
        """True while a job runs or a request waits."""
        with self._cond:
            return self._running is not None or self._pending is not None

    def waiting(self) -> bool:
        """True while a request waits for the thread."""
        with self._cond:
            return self._pending is not None

    def waiting_request(self) -> tuple[int, Any] | None:
        """(generation, request) of the request waiting for the thread, if any."""
        with self._cond:
            return self._pending

    def drop_waiting(self) -> bool:
        """Forget the waiting request (it never runs); True if there was one."""
        with self._cond:
            dropped, self._pending = self._pending is not None, None
            self._cond.notify_all()
            return dropped

    def running(self) -> int | None:
        """Generation of the job running now, if any."""
        with self._cond:
            return self._running

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until nothing runs or waits; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._running is None and self._pending is None, timeout)

    def stop(self, timeout: float = 5.0) -> None:
        """Drop the waiting job and end the thread (waits up to ``timeout`` s)."""
        with self._cond:
            self._stopping = True
            self._pending = None
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    # ---------------------------------------------------------------------------------- thread

    def _loop(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._stopping)
                if self._stopping:
                    return
                assert self._pending is not None
                generation, request = self._pending
                self._pending = None
                self._running = generation
            start = time.perf_counter()
            try:
                self._job(generation, request)
            except Exception:  # the job handles its own errors; this is a last resort
                log.exception("%s worker: job %d failed", self._name, generation)
            finally:
                with self._cond:
                    self._running = None
                    self._completed = generation
                    self._cond.notify_all()
            log.debug("%s job %d took %.1f ms", self._name, generation, (time.perf_counter() - start) * 1000)

"""One timer thread for the simulated NAO: what happens later (speech ending, a motion reaching its
last keyframe) is scheduled here instead of holding a qi worker thread for the duration.

    scheduler = Scheduler()
    timer = scheduler.after(0.5, lambda: print("half a second later"))
    timer.cancel()                      # it will not run
    scheduler.close()
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from shared import logs

log = logs.get_logger("nao_sim.scheduler")


@dataclass(order=True, slots=True)
class Timer:
    """A callback due at ``due`` (monotonic seconds); ``cancel()`` keeps it from running."""

    due: float
    order: int
    callback: Callable[[], object] = field(compare=False)
    cancelled: bool = field(default=False, compare=False)

    def cancel(self) -> None:
        self.cancelled = True


class Scheduler:
    """Runs callbacks at their time, in order, on one daemon thread, until :meth:`close`."""

    def __init__(self) -> None:
        self._heap: list[Timer] = []
        self._order = itertools.count()
        self._wake = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="nao-sim scheduler", daemon=True)
        self._thread.start()

    def after(self, seconds: float, callback: Callable[[], object]) -> Timer:
        timer = Timer(time.monotonic() + max(0.0, seconds), next(self._order), callback)
        with self._wake:
            heapq.heappush(self._heap, timer)
            self._wake.notify()
        return timer

    def close(self) -> None:
        with self._wake:
            self._closed = True
            self._wake.notify()
        if threading.current_thread() is not self._thread:
            self._thread.join(2.0)

    def _run(self) -> None:
        while True:
            timer = self._next()
            if timer is None:
                return
            try:
                timer.callback()
            except Exception:  # one broken callback must not stop the simulated robot's clock
                log.exception("scheduled callback failed")

    def _next(self) -> Timer | None:
        with self._wake:
            while not self._closed:
                if self._heap and self._heap[0].cancelled:
                    heapq.heappop(self._heap)
                    continue
                wait = self._heap[0].due - time.monotonic() if self._heap else None
                if wait is not None and wait <= 0:
                    return heapq.heappop(self._heap)
                self._wake.wait(wait)
            return None

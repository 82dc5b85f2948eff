"""What every fuzz test shares: reproducible hypothesis settings, and a bound on each example's time and
memory.

The short runs (:data:`SHORT_EXAMPLES`: twice the hypothesis profile's examples, so 200 in ``make test``
and 50 in ``make test-fast``, tests/conftest.py) are derandomized (a fixed seed) with no example
database, so a run in CI tries the same inputs as a run here. The long runs (marked ``fuzz`` and
``slow``) try :data:`LONG_EXAMPLES`: 1,000 in ``make test``, 5,000 in ``make fuzz``
(``SAR_FUZZ_EXAMPLES``). Each example runs under :func:`bounded` (warm any lazy start-up, such as the
parser's tables, before: tracemalloc slows it): over :data:`EXAMPLE_SECONDS` of CPU time it fails as a
hang (SIGPROF, so it stops even an input that never returns; a wall-clock backstop catches one that
blocks), and the memory it allocates (tracemalloc's peak) must stay under :data:`EXAMPLE_BYTES`.
"""

from __future__ import annotations

import os
import signal
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Final

from hypothesis import HealthCheck, Phase, settings

SHORT_EXAMPLES: Final = 2 * settings.default.max_examples  # the profile is loaded before tests import this
LONG_EXAMPLES: Final = int(os.environ.get("SAR_FUZZ_EXAMPLES", "1000"))
EXAMPLE_SECONDS: Final = (
    5.0  # of CPU time: far above any example's (milliseconds; a whole model under tracemalloc, ~1 s)
)
EXAMPLE_BYTES: Final = 32 * 1024 * 1024  # inputs are at most a few hundred KiB; a copy or two of them

_COMMON: Final = dict(
    derandomize=True,
    database=None,
    deadline=None,  # time is held by bounded() instead: hypothesis's deadline is flaky on a busy machine
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
# No shrinking in the short runs: a failing example is reported as found (derandomized, so the same one
# comes back on every run) instead of minutes spent making it smaller; the long runs shrink.
SHORT: Final = settings(max_examples=SHORT_EXAMPLES, phases=[Phase.explicit, Phase.generate], **_COMMON)
LONG: Final = settings(max_examples=LONG_EXAMPLES, **_COMMON)


class Hang(Exception):
    """An example ran longer than EXAMPLE_SECONDS."""


# A hang is a loop: it is timed in this process's CPU time (every thread's), which a busy machine does not
# stretch the way it stretches wall time (a 1 s parse under tracemalloc took 5 s of wall time at load 20).
# The wall clock is a backstop, far above, for an example that blocks without computing.
WALL_BACKSTOP: Final = 12


@contextmanager
def bounded(seconds: float = EXAMPLE_SECONDS, memory: int = EXAMPLE_BYTES) -> Iterator[None]:
    """Fail the block as a hang past ``seconds`` of CPU time (or ``WALL_BACKSTOP`` times that of wall
    time), or when its allocations peak over ``memory`` bytes."""

    def expire(signum: int, _: object) -> None:
        clock = "CPU" if signum == signal.SIGPROF else "wall-clock"
        raise Hang(
            f"an example ran over {seconds * (1 if signum == signal.SIGPROF else WALL_BACKSTOP)} s of {clock} time"
        )

    previous = {sig: signal.signal(sig, expire) for sig in (signal.SIGPROF, signal.SIGALRM)}
    signal.setitimer(signal.ITIMER_PROF, seconds)
    signal.setitimer(signal.ITIMER_REAL, seconds * WALL_BACKSTOP)
    tracemalloc.start()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.setitimer(signal.ITIMER_REAL, 0)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < memory, f"an example allocated {peak:,} bytes at its peak (bound {memory:,})"

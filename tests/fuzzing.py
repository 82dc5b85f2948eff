"""What every fuzz test shares: reproducible hypothesis settings, and a bound on each example's time and
memory.

The short runs (:data:`SHORT_EXAMPLES`: twice the hypothesis profile's examples, so 200 in ``make test``
and 50 in ``make test-fast``, tests/conftest.py) are derandomized (a fixed seed) with no example
database, so a run in CI tries the same inputs as a run here; the long runs are marked ``fuzz`` and left to ``make fuzz``. Each
example runs under :func:`bounded` (warm any lazy start-up, such as the parser's tables, before:
tracemalloc slows it): over :data:`EXAMPLE_SECONDS` of wall time it fails as a hang (SIGALRM, so it
stops even an input that never returns), and the memory it allocates (tracemalloc's peak) must stay
under :data:`EXAMPLE_BYTES`.
"""

from __future__ import annotations

import signal
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Final

from hypothesis import HealthCheck, Phase, settings

SHORT_EXAMPLES: Final = 2 * settings.default.max_examples  # the profile is loaded before tests import this
LONG_EXAMPLES: Final = 5000
EXAMPLE_SECONDS: Final = 5.0  # far above any example's time on the busy 2-core machine (milliseconds)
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


@contextmanager
def bounded(seconds: float = EXAMPLE_SECONDS, memory: int = EXAMPLE_BYTES) -> Iterator[None]:
    """Fail the block as a hang past ``seconds``, or when its allocations peak over ``memory`` bytes."""

    def expire(*_: object) -> None:
        raise Hang(f"an example ran over {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    tracemalloc.start()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < memory, f"an example allocated {peak:,} bytes at its peak (bound {memory:,})"

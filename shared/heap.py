"""Giving the system back the heap memory a long-running service has freed (glibc's ``malloc_trim``).

glibc keeps what a process frees for its next allocations, in every arena a thread used: a service that
for a moment held more (a burst of messages queued, a journal compacted, an MCAP chunk compressed) keeps
that peak in its RSS for good, scattered among the pages still in use, so it never goes back by itself.
Measured in a soak's profile (``benchmarks/soak.py --profile-light``): over the recorder's first two
minutes of load its Python blocks and glibc's memory in use stayed flat (11.2 to 11.8 MiB) while what
glibc held free grew from 6.5 to 13.7 MiB, and its RSS with it. :func:`trim` hands every whole free page back (``madvise``); ``Bus.serve`` calls it every
:data:`TRIM_SECONDS` on the main thread, which is otherwise only waiting for a stop signal.

Elsewhere than glibc (musl, macOS) there is no ``malloc_trim``, and :func:`trim` does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
from collections.abc import Callable
from typing import Final

TRIM_SECONDS: Final = 30.0
"""Seconds between two trims of a serving service. In a planner serving intents the first trim after
its start took 6.6 ms (what loading the models left free), the next ones 0.1 ms; 15 ms with 70 MiB
free. A trim does not hold the interpreter (ctypes lets it go); a thread allocating meanwhile may wait."""


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):
        return None


def trim() -> bool:
    """Give back to the system the free pages of the heap; False where the C library cannot."""
    malloc_trim = _malloc_trim()
    if malloc_trim is None:
        return False
    malloc_trim(0)
    return True

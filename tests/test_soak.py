"""The soak's 3-minute version (``benchmarks/soak.py`` is the long one): the whole stack at 50 intents a
second for both robots; nothing lost, and every service's memory flat within 5 MiB after the warm-up.

``SAR_SOAK_SECONDS`` sets how long the load lasts after its 30 s warm-up (default 180)."""

from __future__ import annotations

import os

import pytest

from benchmarks.faults import stack
from benchmarks.soak import FLAT_MIB, Soak, soak

SECONDS = float(os.environ.get("SAR_SOAK_SECONDS", "180"))
RATE = 50.0


@pytest.fixture(scope="module")
def soaked() -> Soak:
    with stack("t-soak", lease_ms=None) as (s, bus):
        result = soak(s, bus, SECONDS, rate=RATE, warm_up=30.0)
    print(result)
    return result


@pytest.mark.slow
@pytest.mark.soak
def test_minutes_at_fifty_intents_a_second_lose_nothing(soaked: Soak) -> None:
    assert soaked.sent >= 0.9 * RATE * SECONDS  # the sender kept up (the machine may be busy)
    assert (soaked.silent, soaked.doubled) == (0, 0), soaked
    assert (soaked.unfinished, soaked.never_reached) == (0, 0), soaked
    assert soaked.statuses.get("planned", 0) > 0.9 * soaked.sent, soaked.statuses


@pytest.mark.slow
@pytest.mark.soak
def test_minutes_at_fifty_intents_a_second_keep_every_services_memory_flat(soaked: Soak) -> None:
    # Longer runs are not flat yet (benchmarks/results/soak.md: the bridges grow from about the fifth
    # minute on). Four minutes held it twice (load average near 15); one 3-minute run beside other test
    # runs (load average near 20) saw the recorder grow 24 MiB.
    growth = soaked.growth()
    assert all(g <= FLAT_MIB for g in growth.values()), f"RSS growth, MiB: {growth}"

"""The soak's 3-minute version (``benchmarks/soak.py`` runs it for 30): the whole stack at 50 intents a
second for both robots; nothing lost, and no service's memory grows by more than 5 MiB after the warm-up."""

from __future__ import annotations

import os

import pytest

from benchmarks.faults import stack
from benchmarks.soak import FLAT_MIB, soak

SECONDS = float(os.environ.get("SAR_SOAK_SECONDS", "180"))


@pytest.mark.slow
@pytest.mark.soak
def test_three_minutes_at_fifty_intents_a_second_lose_nothing_and_keep_memory_flat() -> None:
    with stack("t-soak", lease_ms=None) as (s, bus):
        result = soak(s, bus, SECONDS, rate=50.0, warm_up=30.0)
    print(result)
    assert result.sent >= 50 * SECONDS
    assert (result.silent, result.doubled) == (0, 0), result
    assert (result.unfinished, result.never_reached) == (0, 0), result
    assert result.statuses.get("planned", 0) > 0.9 * result.sent, result.statuses
    growth = result.growth()
    assert all(g <= FLAT_MIB for g in growth.values()), f"RSS growth, MiB: {growth}"

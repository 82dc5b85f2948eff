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
    # What grew before: a subscriber that fell behind (the bridges and the recorder on a busy machine)
    # kept Zenoh's ~64 KiB receive batch alive per queued message, so a full 1,024-message queue held
    # about 50 MiB; and a journal's compaction every few minutes made a 13.7 MiB heap peak that RSS kept.
    # Both are fixed at their root, each with a unit test that fails on the old code (tests/test_bus.py,
    # tests/test_delivery.py). Then, found by profiling the long soak (benchmarks/soak.py --profile):
    # a NAO waiter kept per sentence (tests/test_nao.py), the simulators' call records that never filled
    # (tests/test_misty.py, tests/test_nao.py), and glibc keeping what a burst freed (tests/test_heap.py).
    # Three minutes cannot always tell the old code from the new: on a calm machine nothing falls
    # behind, and the first compaction comes after 5.5 minutes at this rate. What holds for the new code
    # in these minutes, on a busy machine too, is the flatness below: the duplicate-id memories still
    # filling add about 2 MB (benchmarks/results/soak.md runs 30 minutes past a warm-up that brings
    # every bound to its steady size).
    growth = soaked.growth()
    assert all(g <= FLAT_MIB for g in growth.values()), f"RSS growth, MiB: {growth}"

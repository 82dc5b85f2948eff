"""Faults with real processes (``docs/architecture.md``, "Restarts"): each service of a running stack, the
router too, killed (``kill -9``, started again as ``sar up`` would) or stopped (SIGSTOP, then SIGCONT)
while intents flow for both robots; every intent still gets exactly one outcome, every script a bridge
accepted exactly one final event, and every script a ``planned`` outcome named reaches its bridge.

The stop lasts 3 s against clients whose Zenoh lease is 2 s: what makes a stop a fault is that it outlasts
the lease (the router gives the session up, and the service must join again and recover what it missed);
how much longer it lasts only changes how much is recovered. ``benchmarks/faults.py`` runs the same with a
10 s stop under Zenoh's default 10 s lease.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from benchmarks.faults import TARGETS, Stack, inject, stack
from shared.bus import Bus
from shared.delivery import IdJournal

LEASE_MS = 2000
STOP_S = 3.0


@pytest.fixture(scope="module")
def running() -> Iterator[tuple[Stack, Bus]]:
    with stack("t-faults", lease_ms=LEASE_MS) as both:
        yield both


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["kill", "stop"])
@pytest.mark.parametrize("target", TARGETS)
def test_nothing_is_lost_when_a_service_is_killed_or_stopped(
    running: tuple[Stack, Bus], target: str, fault: str
) -> None:
    s, bus = running
    result = inject(s, bus, target, fault, STOP_S)
    print(f"{target} {fault}: recovered in {result.recover_s} s; {result}")
    assert result.sent > 10
    assert result.silent == 0, f"{result.silent} of {result.sent} intents got no outcome: {result}"
    assert result.doubled == 0, result
    assert result.unfinished == 0, f"accepted scripts without a final event: {result}"
    assert result.final_twice == 0, result
    assert result.never_reached == 0, f"planned scripts no bridge answered: {result}"
    if target in ("misty", "nao") and fault == "kill":
        # What the killed bridge had accepted was answered by the one started again, not run twice.
        assert set(result.errors) <= {"bridge restarted", "overloaded"}, result.errors


# ---- the journal that carries what was taken across a restart --------------------------------------
def test_a_journal_tells_the_next_process_what_was_taken_and_what_was_left_unfinished(
    tmp_path: Path,
) -> None:
    path = tmp_path / "bridge.journal"
    first = IdJournal(path)
    assert first.take("s1", "i1") and first.take("s2", "i2")
    assert not first.take("s1")  # a duplicate in one process
    first.mark("final", "s1")
    first.close()
    second = IdJournal(path)
    assert second.earlier == {"s1", "s2"}
    assert list(second.unfinished(since=0.0)) == [("s2", "i2")]
    assert second.take("s1")  # new to this process: it is the caller that checks ``earlier``
    second.close()


def test_a_journal_stays_bounded_and_ignores_a_half_written_line(tmp_path: Path) -> None:
    path = tmp_path / "planner.journal"
    journal = IdJournal(path, capacity=10)
    for k in range(100):
        journal.take(f"id{k}")
    journal.close()
    with open(path, "a") as f:
        f.write("taken 12")  # a line cut short by a kill
    assert len(path.read_text().splitlines()) <= 21
    again = IdJournal(path, capacity=10)
    assert "id99" in again.earlier and "id0" not in again.earlier
    assert len(again.earlier) == 10
    again.close()

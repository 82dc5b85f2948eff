"""The bounded memories of ``shared/delivery.py``: the recent ids that find a message sent twice, and the
journal a service keeps of what it took. Each stays at its bound however many ids pass through it, and
still finds a duplicate within its window."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

from shared.delivery import IDS_REMEMBERED, IDS_SETTLED, IdJournal, RecentIds


def test_recent_ids_stay_at_their_bound_and_find_a_duplicate_within_it() -> None:
    recent = RecentIds(capacity=1000)
    assert all(recent.add(f"id-{n}") for n in range(10_000))
    assert len(recent) == 1000
    assert not recent.add("id-9000")  # within the window: a duplicate
    assert recent.add("id-8999")  # forgotten: 1,000 newer ones came since
    assert len(recent) == 1000


def test_a_journal_stays_at_its_bound_and_the_next_process_reads_back_the_newest(tmp_path: Path) -> None:
    path = tmp_path / "bridge.journal"
    journal = IdJournal(path, capacity=100)
    for n in range(1000):
        assert journal.take(f"s{n}", f"i{n}")
        if n < 995:  # the last five are still running when the process goes
            journal.mark("final", f"s{n}")
        assert len(path.read_text().splitlines()) < 2 * 100 + 2
    assert not journal.take("s999")  # a duplicate in this process
    journal.close()

    again = IdJournal(path, capacity=100)
    assert {f"s{n}" for n in range(950, 1000)} <= again.earlier  # the newest 50 ids: 100 lines
    assert "s100" not in again.earlier
    assert sorted(again.unfinished(since=0.0)) == [(f"s{n}", f"i{n}") for n in range(995, 1000)]
    again.close()


def test_compacting_a_full_journal_makes_no_heap_peak(tmp_path: Path) -> None:
    # Compaction read the whole file and parsed its 2 x 16,384 lines: a 6 MB peak every few minutes at
    # 50 scripts a second, which the process's RSS kept (benchmarks/results/soak.md). It copies bytes now.
    journal = IdJournal(tmp_path / "planner.journal")
    for n in range(IDS_REMEMBERED - 1):
        journal.take(f"{n:032x}", "detail")
        journal.mark("final", f"{n:032x}")
    tracemalloc.start()
    try:
        journal.take("the-one-that-compacts", "detail")
        journal.mark("final", "the-one-that-compacts")  # line 2 x IDS_REMEMBERED: compacted
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    journal.close()
    lines = (tmp_path / "planner.journal").read_text().splitlines()
    assert len(lines) == IDS_REMEMBERED and lines[-1].startswith("final ")
    assert lines[-1].split()[2] == "the-one-that-compacts"
    assert peak < 512 * 1024, f"compacting took {peak / 2**20:.1f} MiB of heap"


def test_the_id_memory_holds_all_it_ever_will_once_it_has_seen_ids_settled() -> None:
    # Full at IDS_REMEMBERED, its set still grows once (the slots of forgotten ids are rebuilt into a
    # table twice as big): the soak reads its start once IDS_SETTLED intents were sent, so that what it
    # measures after is growth without bound, not a bound still being reached.
    ids = [f"{n:032x}" for n in range(3 * IDS_REMEMBERED)]  # made before: only the memory's own is traced
    recent = RecentIds()
    tracemalloc.start()
    try:
        held = {}
        for n, id_ in enumerate(ids, 1):
            recent.add(id_)
            if n in (IDS_REMEMBERED, IDS_SETTLED, len(ids)):
                held[n] = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert held[IDS_SETTLED] > 1.5 * held[IDS_REMEMBERED]  # it did grow past its bound of ids
    assert held[len(ids)] <= held[IDS_SETTLED] * 1.01, held  # and not after IDS_SETTLED
    assert len(recent) == IDS_REMEMBERED

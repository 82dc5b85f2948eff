"""Soak: the whole stack under a steady 50 intents a second for a long time, every service's memory watched.

The stack of ``benchmarks/faults.py`` (a router, the planner, the Misty and NAO bridges with their
simulators, the decider, the recorder, all real processes); a client sends intents for both robots at
``--rate`` for ``--seconds``. The resident memory (RSS) of each process is read from ``/proc`` once the
warm-up is over and again at the end: the claim is that it stays flat (within ``FLAT_MIB``) and that
nothing is lost: every intent one outcome, every accepted script one final event, every planned script
answered by its bridge.

The warm-up (:func:`warm_up_for`) is what it takes the bounded memories to reach their steady size: the
replay caches (``REPLAY_SAMPLES`` a key, seconds at this rate), the simulated robots' call records
(``MAX_CALLS``, minutes), and the duplicate-id memories of the planner and the bridges, which are full at
``IDS_REMEMBERED`` ids and at their steady size at ``IDS_SETTLED`` (8.2 minutes at 50 intents a second);
past it, a service's memory holds what its bounds allow and no more. The RSS 30 s into the load is shown
as well, so the growth while the bounds fill is in the table too. The private part of RSS (``RssAnon``, the heap) is shown beside
it: the rest is the libraries' code paged in as it first runs, shared by every process.

    .venv/bin/python benchmarks/soak.py [--seconds 1800] [--rate 50] [--warm-up S] [--write]

``--write`` writes ``benchmarks/results/soak.md`` with the duration actually run.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import machine  # noqa: E402 - after the path fix, to run from a checkout
from benchmarks.faults import ROBOTS, Ledger, Sender, Stack, stack  # noqa: E402
from shared.bus import Bus  # noqa: E402
from shared.delivery import IDS_SETTLED  # noqa: E402
from shared.messages import Cancel  # noqa: E402
from shared.testing import wait_subscribed, wait_until  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "soak.md"
FLAT_MIB = 5.0
WARM_UP = 30.0  # seconds of load before the first reading, at least: replay caches (1,024 samples a key) fill
SETTLE = 120.0


def warm_up_for(rate: float) -> float:
    """Seconds of load at ``rate`` intents a second until every bounded memory is at its steady size: the
    duplicate-id memories (``IDS_SETTLED`` intents at the planner, as many scripts at each bridge) take
    longest."""
    return max(WARM_UP, IDS_SETTLED / rate + WARM_UP)


def rss_mib(pid: int, field: str = "VmRSS") -> float:
    """The resident memory of process ``pid`` in MiB (Linux ``/proc``): all of it, or ``field`` of it
    (``RssAnon``: the private part, heap and stacks)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no {field} for pid {pid}")


def heap_readings(folder: Path, pids_: dict[str, int], timeout: float = 10.0) -> dict[str, dict[str, float]]:
    """Each profiled service's heap now (``--profile-light``): glibc's memory in use and free but kept
    (MiB) and Python's allocated blocks, as each writes it when sent SIGUSR1 (``memprofile``)."""
    table = folder / "memory-light.tsv"

    def asked() -> tuple[dict[int, list[str]], dict[int, int]]:
        """The last row each pid wrote when asked, and how many it wrote so."""
        rows = [line.split("\t") for line in table.read_text().splitlines()] if table.exists() else []
        last: dict[int, list[str]] = {}
        count: dict[int, int] = {}
        for row in rows:
            if len(row) == 11 and row[10] == "asked":
                last[int(row[1])] = row
                count[int(row[1])] = count.get(int(row[1]), 0) + 1
        return last, count

    services = {n: p for n, p in pids_.items() if n != "router"}  # the router is not profiled
    _, before = asked()
    for pid in services.values():
        os.kill(pid, signal.SIGUSR1)
    fresh = lambda: all(asked()[1].get(p, 0) > before.get(p, 0) for p in services.values())  # noqa: E731
    wait_until(fresh, timeout=timeout)
    now, _ = asked()
    return {
        n: {"used": int(now[p][6]) / 1024, "free": int(now[p][7]) / 1024, "blocks": int(now[p][8])}
        for n, p in services.items()
        if p in now
    }


def pids(s: Stack) -> dict[str, int]:
    """Every process of the stack by name (the router too)."""
    return {"router": s.router.process.pid, **{name: p.process.pid for name, p in s.running.items()}}


@dataclass(frozen=True)
class Soak:
    """What a soak measured."""

    seconds: float  # of load after the warm-up
    rate: float
    sent: int
    silent: int
    doubled: int
    unfinished: int
    never_reached: int
    start_mib: dict[str, float]
    quarters_mib: list[dict[str, float]]  # under load, at each quarter of ``seconds``
    end_mib: dict[str, float]  # once everything settled
    statuses: dict[str, int]
    errors: dict[str, int]
    warm_up: float = WARM_UP
    early_mib: dict[str, float] = field(default_factory=dict)  # WARM_UP s into the load: bounds filling
    settled: bool = True  # everything owed was answered within SETTLE once the load stopped
    start_anon_mib: dict[str, float] = field(default_factory=dict)  # RssAnon, when start_mib was read
    end_anon_mib: dict[str, float] = field(default_factory=dict)
    start_heap: dict[str, dict[str, float]] = field(default_factory=dict)  # with --profile-light
    end_heap: dict[str, dict[str, float]] = field(default_factory=dict)

    def growth(self) -> dict[str, float]:
        return {n: round(self.end_mib[n] - self.start_mib[n], 1) for n in self.start_mib}

    def anon_growth(self) -> dict[str, float]:
        return {n: round(self.end_anon_mib[n] - self.start_anon_mib[n], 1) for n in self.start_anon_mib}

    @property
    def lost(self) -> int:
        return self.silent + self.doubled + self.unfinished + self.never_reached

    @property
    def flat(self) -> bool:
        return all(g <= FLAT_MIB for g in self.growth().values())


def soak(
    s: Stack, bus: Bus, seconds: float, rate: float, warm_up: float = WARM_UP, heap: Path | None = None
) -> Soak:
    """Send ``rate`` intents a second for ``warm_up + seconds``; memory read after the warm-up and at the
    end (with ``heap``, the folder of a light profile, each service's heap as well)."""
    ledger = Ledger()
    ledger.watch(bus)
    wait_subscribed(bus)
    with Sender(bus, ledger, rate):
        time.sleep(min(warm_up, WARM_UP))  # the load is the clock here: the readings are taken while it runs
        early = {n: round(rss_mib(p), 1) for n, p in pids(s).items()}
        time.sleep(max(0.0, warm_up - WARM_UP))
        start = {n: rss_mib(p) for n, p in pids(s).items()}
        start_anon = {n: rss_mib(p, "RssAnon") for n, p in pids(s).items()}
        start_heap = heap_readings(heap, pids(s)) if heap is not None else {}
        began = time.monotonic()
        quarters: list[dict[str, float]] = []
        for quarter in range(1, 5):  # a reading each quarter: growth that levels off is a queue filling
            time.sleep(max(0.0, began + seconds * quarter / 4 - time.monotonic()))
            quarters.append({n: round(rss_mib(p), 1) for n, p in pids(s).items()})
        ran = time.monotonic() - began
    for robot in ROBOTS:
        bus.publish(bus.keys.cancel(robot), Cancel(origin=bus.origin, robot=robot, reason="soak over"))
    settled = wait_until(ledger.settled, timeout=SETTLE)
    end = {n: rss_mib(p) for n, p in pids(s).items()}
    end_anon = {n: rss_mib(p, "RssAnon") for n, p in pids(s).items()}
    end_heap = heap_readings(heap, pids(s)) if heap is not None else {}
    ledger.close()
    return Soak(
        seconds=round(ran, 1),
        rate=rate,
        sent=len(ledger.sent_ns),
        silent=len(ledger.silent()),
        doubled=len(ledger.doubled()),
        unfinished=len(ledger.unfinished()),
        never_reached=len(ledger.never_reached()),
        start_mib={n: round(v, 1) for n, v in start.items()},
        quarters_mib=quarters,
        end_mib={n: round(v, 1) for n, v in end.items()},
        statuses=dict(ledger.statuses()),
        errors=dict(ledger.error_counts()),
        warm_up=warm_up,
        early_mib=early,
        settled=settled,
        start_anon_mib={n: round(v, 1) for n, v in start_anon.items()},
        end_anon_mib={n: round(v, 1) for n, v in end_anon.items()},
        start_heap=start_heap,
        end_heap=end_heap,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1800.0, help="of load after the warm-up")
    parser.add_argument("--rate", type=float, default=50.0, help="intents a second (%(default)s)")
    parser.add_argument(
        "--warm-up",
        type=float,
        default=None,
        help="seconds of load before the first reading (default: until the bounded memories are full)",
    )
    parser.add_argument("--write", action="store_true", help="write benchmarks/results/soak.md")
    parser.add_argument(
        "--profile",
        type=Path,
        default=None,
        metavar="DIR",
        help="trace every service's Python heap, snapshots into DIR (benchmarks/memprofile; slows them)",
    )
    parser.add_argument("--profile-every", type=float, default=60.0, help="seconds between snapshots")
    parser.add_argument(
        "--profile-only",
        default="",
        metavar="NAMES",
        help="with --profile: trace only these (comma-separated)",
    )
    parser.add_argument(
        "--profile-light",
        action="store_true",
        help="with --profile: no tracemalloc, only RSS, glibc's heap and the bus queues every so often",
    )
    args = parser.parse_args(argv)
    described = machine.describe()
    started = datetime.now(UTC)
    env = {}
    if args.profile is not None:
        root = Path(__file__).resolve().parents[1]
        env = {
            "PYTHONPATH": os.pathsep.join([str(root), str(Path(__file__).parent / "memprofile")]),
            "SAR_MEMPROFILE_DIR": str(args.profile.resolve()),
            "SAR_MEMPROFILE_EVERY": str(args.profile_every),
            "SAR_MEMPROFILE_ONLY": args.profile_only,
            **({"SAR_MEMPROFILE_LIGHT": "1"} if args.profile_light else {}),
        }
    with stack("soak-bench", lease_ms=None, env=env) as (s, bus):
        result = soak(
            s,
            bus,
            args.seconds,
            args.rate,
            warm_up=args.warm_up or warm_up_for(args.rate),
            heap=args.profile.resolve() if args.profile is not None and args.profile_light else None,
        )
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    text = _report(result, described, started, load)
    print(text)
    if args.write:
        RESULTS.write_text(text)
    return 0 if result.flat and not result.lost else 1


def _report(r: Soak, described: str, started: datetime, load: str) -> str:
    rows = "\n".join(
        f"| {n} | {r.early_mib.get(n, float('nan')):.1f} | {r.start_mib[n]:.1f} | "
        + " | ".join(f"{q[n]:.1f}" for q in r.quarters_mib)
        + f" | {r.end_mib[n]:.1f} | {r.growth()[n]:+.1f} | {r.anon_growth()[n]:+.1f} |"
        for n in r.start_mib
    )
    heap = ""
    if r.start_heap and r.end_heap:
        heap_rows = "\n".join(
            f"| {n} | {a['used']:.1f} | {b['used']:.1f} | {b['used'] - a['used']:+.1f} | {a['free']:.1f} | "
            f"{b['free']:.1f} | {b['free'] - a['free']:+.1f} | {a['blocks']:,} | {b['blocks']:,} | "
            f"{b['blocks'] - a['blocks']:+,} |"
            for n, a in r.start_heap.items()
            if (b := r.end_heap.get(n))
        )
        heap = f"""
The heap beside it (`--profile-light`: each service writes these when the RSS is read, without
tracemalloc): glibc's memory in use and free but kept (MiB: the Zenoh library's Rust heap and Python's
larger objects; Python's small objects live in its own arenas, counted as allocated blocks):

| process | in use, start | end | growth | free but kept, start | end | growth | Python blocks, start | end | growth |
|---|---|---|---|---|---|---|---|---|---|
{heap_rows}
"""
    counts = ", ".join(f"{k} {v}" for k, v in sorted(r.statuses.items()))
    errors = ", ".join(f"{k} {v}" for k, v in sorted(r.errors.items())) or "none"
    return f"""# Soak

`benchmarks/soak.py`, run {started:%Y-%m-%d %H:%M} UTC: the stack of `benchmarks/faults.py` (a router,
the planner, the Misty and NAO bridges with their simulators at 0.05 of their durations, the decider, the
recorder; real processes), {r.rate:g} intents a second for both robots, **{r.seconds / 60:.1f} minutes**
of load after a {r.warm_up:.0f} s warm-up (the issue asks for 30 minutes; this is what was run). Machine:
{described}; at the end {load}.

- Intents sent {r.sent}: without an outcome {r.silent}, with two {r.doubled}. Outcomes: {counts}.
- Scripts accepted without a final event: {r.unfinished}; planned scripts no bridge answered:
  {r.never_reached}{"" if r.settled else f" (counted {SETTLE:g} s after the load: not everything was settled by then)"}. Final errors: {errors} (a script reaching a robot still busy with 8 waiting is
  shed, answered `failed` with `overloaded: …`; every behaviour runs for about 3.4 s of pauses).
- Memory (RSS, MiB): {WARM_UP:g} s into the load; at the start, which is the end of the warm-up, once
  every bounded memory is at its steady size (the duplicate-id memories past `IDS_SETTLED` ids, the
  simulators' call records full); at each quarter of the load; and at the end once everything had
  settled. Flat means the end within {FLAT_MIB:g} MiB of the start: {"flat" if r.flat else "NOT flat"}.
  "private" is the growth of the private part (`RssAnon`: heap and stacks, no shared library pages).

| process | at {WARM_UP:g} s | start | 1/4 | 1/2 | 3/4 | 4/4 | end | growth | private |
|---|---|---|---|---|---|---|---|---|---|
{rows}
{heap}"""


if __name__ == "__main__":
    sys.exit(main())

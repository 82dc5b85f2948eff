"""End to end through the real planner service: intent published → action script received, and a
sustained rate with every intent's outcome counted.

Starts a Zenoh router and ``python -m services.planner`` as subprocesses (``shared.testing``); this
process publishes intents (the five paper intents at levels 1-4, each for misty, its level in the
intent's ``conditions``) and subscribes to ``robot/misty/script`` and ``outcome``. Two phases:

1. latency: ``--count`` intents, one every ``--interval-ms``; per intent, publish → the script's arrival
   (``received``: when this process's bus took it from Zenoh; ``handled``: when the subscriber's callback
   ran, after its queue), and the planner's own share (``plan_us`` and ``queued_us`` from its log);
2. sustained: ``--rate`` intents per second for ``--seconds`` s on a fixed schedule; every intent must
   get exactly one outcome (and a script when planned); lost, duplicated and late ones are counted.

Targets on the 2-core test machine: p50 < 2 ms, p99 < 10 ms, zero lost at 200/s for 30 s.

    .venv/bin/python benchmarks/e2e.py [--count 2000] [--rate 200] [--seconds 30] [--write]

``--write`` writes benchmarks/results/e2e.md (with the machine it ran on).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import statistics
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.overload import stand_in_robot, wait_addressed  # noqa: E402
from shared.bus import Bus, Received  # noqa: E402 - after the path fix, to run from a checkout
from shared.messages import ActionScript, Intent, Outcome  # noqa: E402
from shared.testing import ServiceProcess, run_service, start_router, wait_subscribed  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "e2e.md"
INTENTS = ("instruct", "inform", "confirm", "inquire", "persist")
ROBOT = "misty"
WARMUP = 200
DRAIN = 10.0  # seconds to wait for the last outcomes after the last intent


@dataclass
class Tally:
    """What came back, by intent id; filled on the bus's worker threads."""

    sent: dict[str, int] = field(default_factory=dict)  # intent id → publish time (ns)
    received: dict[str, int] = field(default_factory=dict)  # → the script's arrival (ns)
    handled: dict[str, int] = field(default_factory=dict)  # → the script's callback (ns)
    outcomes: Counter[str] = field(default_factory=Counter)
    statuses: Counter[str] = field(default_factory=Counter)
    scripts: Counter[str] = field(default_factory=Counter)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_script(self, script: ActionScript, received: Received) -> None:
        now = time.time_ns()
        with self.lock:
            self.scripts[script.intent_id] += 1
            self.received.setdefault(script.intent_id, received.received_ns)
            self.handled.setdefault(script.intent_id, now)

    def on_outcome(self, outcome: Outcome, _: Received) -> None:
        with self.lock:
            self.outcomes[outcome.intent_id] += 1
            self.statuses[outcome.status] += 1

    def answered(self) -> int:
        with self.lock:
            return sum(1 for i in self.sent if i in self.outcomes)

    def latencies(self, ids: list[str], arrival: dict[str, int]) -> list[float]:
        return [(arrival[i] - self.sent[i]) / 1e6 for i in ids if i in arrival]


def intents() -> itertools.cycle[tuple[str, int]]:
    """The intents sent, in turn: each paper intent at each level of help."""
    return itertools.cycle([(name, level) for name in INTENTS for level in (1, 2, 3, 4)])


def publish(bus: Bus, tally: Tally, name: str, level: int) -> str:
    intent = Intent(origin=bus.origin, intent=name, robots=(ROBOT,), conditions={"level": level})
    tally.sent[intent.id] = time.time_ns()
    bus.publish(bus.keys.intent(), intent)
    return intent.id


def wait_for(tally: Tally, ids: list[str], timeout: float) -> None:
    """Until each intent has its outcome and its script: they come on two subscriptions, in either order."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with tally.lock:
            if all(i in tally.outcomes and i in tally.handled for i in ids):
                return
        time.sleep(0.01)


def spaced(bus: Bus, tally: Tally, count: int, interval: float) -> list[str]:
    """Publish ``count`` intents ``interval`` s apart (each alone in flight: latency, not queueing)."""
    mix = intents()
    ids = []
    for _ in range(count):
        ids.append(publish(bus, tally, *next(mix)))
        time.sleep(interval)
    wait_for(tally, ids, DRAIN)
    return ids


def latency_phase(bus: Bus, tally: Tally, count: int, interval: float) -> dict[str, object]:
    spaced(bus, tally, WARMUP, interval)  # imports, caches and connections settle
    ids = spaced(bus, tally, count, interval)
    return {
        "count": count,
        "interval_ms": interval * 1000,
        "received": stats(tally.latencies(ids, tally.received)),
        "handled": stats(tally.latencies(ids, tally.handled)),
        "ids": ids,
    }


def sustained_phase(bus: Bus, tally: Tally, rate: float, seconds: float) -> dict[str, object]:
    """``rate`` intents a second on a fixed schedule (no drift: each send has its own due time)."""
    mix = intents()
    total = round(rate * seconds)
    ids: list[str] = []
    late = 0
    start = time.monotonic()
    for n in range(total):
        due = start + n / rate
        pause = due - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        elif pause < -0.005:
            late += 1  # this process could not keep the schedule: counted, not hidden
        ids.append(publish(bus, tally, *next(mix)))
    sent_for = time.monotonic() - start
    wait_for(tally, ids, DRAIN)
    with tally.lock:
        missing = [i for i in ids if i not in tally.outcomes]
        doubled = [i for i in ids if tally.outcomes[i] > 1]
        no_script = [i for i in ids if i not in tally.scripts]
    return {
        "sent": total,
        "seconds": round(sent_for, 3),
        "rate": round(total / sent_for, 1),
        "late_sends": late,
        "outcomes": total - len(missing),
        "lost": len(missing),
        "duplicated": len(doubled),
        "without_script": len(no_script),
        "received": stats(tally.latencies(ids, tally.received)),
        "handled": stats(tally.latencies(ids, tally.handled)),
        "ids": ids,
    }


def planner_share(planner: ServiceProcess, ids: set[str]) -> dict[str, dict[str, float]]:
    """The planner's own account of these intents: time queued in its bus worker, time to plan and publish,
    and from the intent's arrival in the planner's Zenoh callback until its script was put."""
    queued, plan, script = [], [], []
    for line in planner.output().splitlines():
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            continue
        if entry.get("intent_id") in ids and "plan_us" in entry:
            queued.append(entry["queued_us"] / 1000)
            plan.append(entry["plan_us"] / 1000)
            if "script_us" in entry:
                script.append(entry["script_us"] / 1000)
    return {"queued": stats(queued), "plan+publish": stats(plan), "arrival→script put": stats(script)}


def stats(ms: list[float]) -> dict[str, float]:
    if len(ms) < 2:
        return {"n": len(ms)}
    cuts = statistics.quantiles(ms, n=100, method="inclusive")
    return {
        "n": len(ms),
        "p50": round(cuts[49], 3),
        "p90": round(cuts[89], 3),
        "p99": round(cuts[98], 3),
        "max": round(max(ms), 3),
    }


def run(count: int, interval: float, rate: float, seconds: float) -> dict[str, object]:
    tally = Tally()
    with start_router() as router:
        config = router.client_config("bench-e2e")
        with (
            run_service("services.planner", config=config, ready="planner") as planner,
            Bus("bench", config) as bus,
        ):
            bus.subscribe(bus.keys.script(ROBOT), ActionScript, tally.on_script)
            bus.subscribe(bus.keys.outcome(), Outcome, tally.on_outcome)
            stand_in_robot(bus, ROBOT)  # the planner sends scripts only to a robot whose bridge is alive
            wait_addressed(bus, ROBOT)
            wait_subscribed(bus)
            latency = latency_phase(bus, tally, count, interval)
            sustained = sustained_phase(bus, tally, rate, seconds)
            latency["planner"] = planner_share(planner, set(latency.pop("ids")))
            sustained["planner"] = planner_share(planner, set(sustained.pop("ids")))
            drops = sum("bus queue full" in line for line in planner.output().splitlines())
    return {
        "latency": latency,
        "sustained": sustained,
        "statuses": dict(tally.statuses),
        "planner_queue_drop_reports": drops,
    }


# ---- the report ------------------------------------------------------------------------------------
def machine() -> str:
    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ),
        platform.processor() or "unknown CPU",
    )
    zenoh_version = subprocess.run(
        [sys.executable, "-c", "import importlib.metadata as m; print(m.version('eclipse-zenoh'))"],
        capture_output=True,
        text=True,
    ).stdout.strip()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return (
        f"{os.cpu_count()} cores ({cpu}), {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}, eclipse-zenoh {zenoh_version}; load average {load} "
        "(1, 5, 15 min) when it finished: other work shares the cores"
    )


def markdown(result: dict[str, object], args: argparse.Namespace) -> str:
    lat, sus = result["latency"], result["sustained"]

    def row(name: str, s: dict[str, float]) -> str:
        return f"| {name} | {s.get('n', 0)} | {s.get('p50', '-')} | {s.get('p90', '-')} | {s.get('p99', '-')} | {s.get('max', '-')} |"

    head = "| measure (ms) | n | p50 | p90 | p99 | max |\n|---|---|---|---|---|---|"
    verdict = (
        f"p50 {lat['handled']['p50']} ms (target < 2), p99 {lat['handled']['p99']} ms (target < 10); "
        f"sustained {sus['rate']}/s for {sus['seconds']} s: {sus['lost']} lost of {sus['sent']} (target 0)"
    )
    return f"""# End to end: intent → planner service → action script

`benchmarks/e2e.py`, run {datetime.now(UTC):%Y-%m-%d %H:%M} UTC on {machine()}.
A Zenoh router and `python -m services.planner` as subprocesses on loopback TCP; the benchmark process
publishes intents (5 paper intents × levels 1-4 in `conditions`, robot misty) and subscribes to the
scripts and outcomes. Times are publish → arrival on one clock. `received`: the bus took the script from
Zenoh; `handled`: the subscriber's callback ran (what a service sees). `planner queued`: the intent's wait
in the planner's bus worker; `planner plan+publish`: deciding and publishing the script and outcome
(both from the planner's own log).

**{verdict}.**

## Latency: {lat["count"]} intents, one every {lat["interval_ms"]:g} ms (after {WARMUP} warm-up)

{head}
{row("intent → script received", lat["received"])}
{row("intent → script handled", lat["handled"])}
{row("planner queued", lat["planner"]["queued"])}
{row("planner plan+publish", lat["planner"]["plan+publish"])}

## Sustained: {args.rate:g} intents/s for {args.seconds:g} s

- sent {sus["sent"]} in {sus["seconds"]} s ({sus["rate"]}/s; {sus["late_sends"]} sends more than 5 ms behind schedule)
- outcomes {sus["outcomes"]}: **lost {sus["lost"]}**, duplicated {sus["duplicated"]}, without a script {sus["without_script"]}
- planner bus-queue drop reports: {result["planner_queue_drop_reports"]}
- outcome statuses over both phases: {json.dumps(result["statuses"])}

{head}
{row("intent → script received", sus["received"])}
{row("intent → script handled", sus["handled"])}
{row("planner queued", sus["planner"]["queued"])}
{row("planner plan+publish", sus["planner"]["plan+publish"])}

Reproduce: `.venv/bin/python benchmarks/e2e.py --count {args.count} --interval-ms {args.interval_ms:g} --rate {args.rate:g} --seconds {args.seconds:g} --write`
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=2000, help="intents in the latency phase")
    parser.add_argument("--interval-ms", type=float, default=5.0, help="between intents in the latency phase")
    parser.add_argument("--rate", type=float, default=200.0, help="intents per second, sustained")
    parser.add_argument("--seconds", type=float, default=30.0, help="how long to sustain it")
    parser.add_argument("--write", action="store_true", help="write benchmarks/results/e2e.md")
    args = parser.parse_args()
    result = run(args.count, args.interval_ms / 1000, args.rate, args.seconds)
    print(json.dumps(result, indent=2))
    if args.write:
        RESULTS.write_text(markdown(result, args))
        print(f"wrote {RESULTS}", file=sys.stderr)
    sus = result["sustained"]
    return 0 if sus["lost"] == 0 and sus["duplicated"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())

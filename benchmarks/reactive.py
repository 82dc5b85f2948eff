"""Benchmark of the reactive layer: how fast a percept becomes a reaction, what the state machine costs, and
whether reactions ever delay a planned script's actions.

1. **Percept → reactive action sent**, over a real Zenoh router (a subprocess) with the reactive service
   as a process of its own: the time from just before a percept is published to the moment the service
   publishes the reaction (the reaction's own send stamp, its attachment's ``sent``), and to the moment it
   reaches a subscriber. A rules file with one gaze-following rule and no refractory time is used, so that
   every percept (a new look direction every ``--gap-ms``) gives one reaction.
2. **State machine load**: percepts (and ticks) per second :class:`services.reactive.core.Reactions` takes
   with the default rules, in this process.
3. **Scripts delayed by reactions**, on every registered robot's simulated driver as ``sar compare`` runs
   it: a session of planned behaviours (a seeded sample of the tangram census, one after another with a
   gap) is run twice side by side, alone and with the reactive layer's default rules fed by the simulated
   user's percepts at 10 Hz (plus an idle-motion and a gaze-following burst before each script, so that a
   script starts while a reaction runs). For every script action, the lateness of its command (robot took
   it − its due time on the script's clock) is compared between the two runs: the difference is what the
   reactions added. Counted: actions delayed beyond 1 ms, beyond ``BOUND_MS``; the largest added delay;
   the script's commands sent while a reaction's command was on its way. Once per policy of the arbiter
   (``--policies``: ``its-parts``, ``every-part``), each its own session in this one run, on the same
   scripts and seed, beside one control session without reactions; the robots' simulators each a process
   of its own (``--simulators``).

Durations (Pause, speech, motion) run at ``--scale`` of real time; latencies are wall time. Writes
``benchmarks/results/reactive.md`` (``--only-scripts``: part 3 only, printed, nothing written).

    .venv/bin/python benchmarks/reactive.py [--percepts 400] [--scripts 24] [--scale 0.25] [--robots misty]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import random
import statistics
import sys
import tempfile
import threading
import time
from contextlib import AsyncExitStack
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from machine import describe as machine  # noqa: E402

from sar import robots as registry  # noqa: E402
from sar.commands.compare import census_scripts  # noqa: E402
from services.perception.signals import Signals  # noqa: E402
from services.reactive.core import Reactions  # noqa: E402
from services.reactive.rules import load_rules  # noqa: E402
from shared.bus import Bus, Received  # noqa: E402
from shared.compare.harness import simulator_processes  # noqa: E402
from shared.messages import (  # noqa: E402
    Action,
    ActionEvent,
    ActionScript,
    Origin,
    Percept,
    ReactiveAction,
    ReactiveEvent,
    ScriptEvent,
)
from shared.reactive_arbiter import Arbiter, ScriptHolds  # noqa: E402
from shared.robots import RobotEntry  # noqa: E402
from shared.script_runner import ScriptRunner, driven  # noqa: E402
from shared.testing import RouterProcess, run_service, start_router, wait_subscribed, wait_until  # noqa: E402

RESULTS = Path(__file__).with_name("results") / "reactive.md"
LATENCY_P50_MS = 5.0  # the target: percept → reactive action sent
BOUND_MS = 5.0  # the stated bound on what a reaction may add to a script action's start
ORIGIN = Origin(service="bench", instance="reactive")
LOOKS = ("lowerLeft", "down", "lowerRight", "left", "right")
BENCH_RULES = """
[[rule]]
name = "follow-gaze"
behaviour = "gaze-following"
on = "gaze"
do = [[["LookInDirection", "{looking}"]]]
max-per-minute = 6000
refractory-s = 0
"""


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


# ---- 1. percept → reaction over a real router --------------------------------------------------------
def latency(count: int, gap_ms: float) -> dict[str, list[float]]:
    sent_ms: list[float] = []
    received_ms: list[float] = []
    lock = threading.Lock()
    stamps: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp, start_router() as router:
        assert isinstance(router, RouterProcess)
        rules = Path(tmp) / "rules.toml"
        rules.write_text(BENCH_RULES)
        config = router.client_config("bench-reactive", instance="bench")
        with (
            run_service(
                "services.reactive",
                "--robot",
                "misty",
                "--rules",
                str(rules),
                config=replace(config, instance="x1"),
                ready="reactive",
            ),
            Bus("bench", config) as bus,
        ):

            def on_reaction(action: ReactiveAction, received: Received) -> None:
                with lock:
                    before = stamps.get(action.trigger)
                if before is not None:
                    sent_ms.append((received.sent_ns - before) / 1e6)
                    received_ms.append((received.received_ns - before) / 1e6)

            bus.subscribe(bus.keys.reactive("misty"), ReactiveAction, on_reaction)
            wait_subscribed(bus)
            key = bus.keys.percept("tangram")
            for warm in range(20):  # the service's first percepts pay for imports and first calls
                bus.publish(key, Percept(origin=bus.origin, source="tangram", looking=LOOKS[warm % 2]))
                time.sleep(gap_ms / 1000)
            wait_until(lambda: len(sent_ms) >= 19, 10)
            sent_ms.clear()
            received_ms.clear()
            for i in range(count):
                percept = Percept(origin=bus.origin, source="tangram", looking=LOOKS[i % len(LOOKS)])
                with lock:
                    stamps[percept.id] = time.time_ns()
                bus.publish(key, percept)
                time.sleep(gap_ms / 1000)
            wait_until(lambda: len(sent_ms) >= count, 10)
    return {"sent": sent_ms, "received": received_ms}


# ---- 2. the state machine alone -------------------------------------------------------------------------
def state_machine(seconds: float = 2.0) -> tuple[float, float]:
    """(percepts per second, reactions per percept) with the default rules, on the simulated user's percepts."""
    reactions = Reactions(load_rules(), seed=1)
    signals = Signals(1, period_s=0.05)
    gazes = ("task", "task", "robot", "away")
    feed = []
    for i in range(20_000):
        signal = signals.step(gazes[(i // 60) % 4])
        if signal is not None:
            feed.append(signal)
    done = made = 0
    clock = 0.0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for s in feed:
            clock += 0.05
            made += len(reactions.observe(now=clock, speaking=s.speaking, looking=s.looking, face=s.face))
            made += len(reactions.tick(clock))
        done += len(feed)
    elapsed = time.perf_counter() - start
    return done / elapsed, made / done


async def _arbiter_cost(count: int) -> tuple[float, float]:
    """(µs per ``submit``, µs per script start and end) of the arbiter's own work on the bridge's loop."""
    from services.simrobot.driver import StandInDriver

    arbiter = Arbiter(StandInDriver(), robot="bench", origin=ORIGIN, emit=lambda _: None)
    looks = [
        ReactiveAction(
            origin=ORIGIN,
            robot="bench",
            rule="follow-gaze",
            behaviour="gaze-following",
            actionList=(Action("LookInDirection", (LOOKS[i % len(LOOKS)],)),),
        )
        for i in range(count)
    ]
    start = time.perf_counter()
    for action in looks:  # each preempts the one before on the head
        arbiter.submit(action)
    submit = (time.perf_counter() - start) / count
    script = ActionScript(
        origin=ORIGIN,
        intent_id="i",
        robot="bench",
        intent="instruct",
        description="d",
        actionList=(
            Action("LookInDirection", ("left",)),
            Action("Pause", (100,)),
            Action("SetEyes", ("happy",)),
        ),
    )
    start = time.perf_counter()
    for _ in range(count):
        arbiter.script_starts(script)
        arbiter.script_ends(script)
    turn = (time.perf_counter() - start) / count
    await arbiter.close()
    return submit * 1e6, turn * 1e6


# ---- 3. scripts with and without reactions, on every robot ---------------------------------------------
def session_scripts(count: int, seed: int) -> list[ActionScript]:
    census = [script for _, _, script in census_scripts()]
    return random.Random(seed).sample(census, count)


async def run_session(
    entry: RobotEntry,
    scripts: list[ActionScript],
    scale: float,
    holds: ScriptHolds | None,
    seed: int,
    simulators: str = "processes",
) -> dict[str, Any]:
    """Two robots of one kind side by side on one loop, given each script at the same moment, one after
    another (each once both have ended, and a gap); the second has the reactive layer beside its runner,
    its arbiter with the policy ``holds``, unless that is None (then the pair shows what two runs alone
    differ by)."""
    loop = asyncio.get_running_loop()
    logs: tuple[list[tuple[float, Any]], list[tuple[float, Any]]] = ([], [])
    flight = InFlight()
    async with AsyncExitStack() as stack:
        runners, arbiter = [], None
        for k, log in enumerate(logs):
            robot = registry.simulated(entry)
            url = None
            if simulators == "processes":  # each robot's simulator a process of its own, as a robot is
                url = stack.enter_context(simulator_processes([robot], scale))[entry.name]
            driver = await robot.open(stack, scale, url, lambda _: None)
            emit = (lambda into: lambda e: into.append((loop.time(), e)))(log)
            if k == 1 and holds is not None:
                arbiter = Arbiter(
                    Tracked(driver, flight, reactive=True),
                    robot=entry.name,
                    origin=ORIGIN,
                    emit=emit,
                    script_holds=holds,
                )
            if k == 1:
                driver = Tracked(driver, flight, reactive=False)  # type: ignore[assignment]
            runners.append(ScriptRunner(driver, robot=entry.name, origin=ORIGIN, emit=emit, parts=arbiter))
        workers = [asyncio.create_task(r.run()) for r in runners]
        feeder = asyncio.create_task(feed_reactions(arbiter, entry.name, seed)) if arbiter else None
        for script in scripts:
            if arbiter is not None:  # a script that starts while reactions run on its parts
                for action in burst(entry.name):
                    arbiter.submit(action)
            await asyncio.sleep(0.02)
            for runner in runners:
                runner.submit(script)
            while not all(_ended(log, script.id) for log in logs):
                await asyncio.sleep(0.005)
            await asyncio.sleep(0.3 * scale + 0.05)
        if feeder is not None:
            feeder.cancel()
            await asyncio.gather(feeder, return_exceptions=True)
        for runner in runners:
            await runner.close()
        await asyncio.gather(*workers)
    return {
        "alone": logs[0],
        "beside": logs[1],
        "counts": arbiter.counts if arbiter else None,
        "flight": flight,
    }


@dataclass
class InFlight:
    """On the robot with reactions: how many reactive commands are on their way (sent, not yet taken),
    and how many of the script's commands went out while one was."""

    reactive: int = 0
    script_sent: int = 0
    script_behind_reaction: int = 0


class Tracked:
    """A driver as the arbiter (``reactive``) or the runner sees it, counting commands in flight."""

    def __init__(self, inner: Any, flight: InFlight, *, reactive: bool) -> None:
        self._inner, self._flight, self._reactive = inner, flight, reactive
        self._methods = {spec.method for spec in driven().values()}

    def __getattr__(self, name: str) -> Any:
        found = getattr(self._inner, name)
        if name not in self._methods:
            return found

        async def call(*args: Any) -> Any:
            flight = self._flight
            if self._reactive:
                flight.reactive += 1
                try:
                    return await found(*args)
                finally:
                    flight.reactive -= 1
            flight.script_sent += 1
            flight.script_behind_reaction += flight.reactive > 0
            return await found(*args)

        return call


def _ended(log: list[tuple[float, Any]], script_id: str) -> bool:
    return any(
        isinstance(e, ScriptEvent) and e.script_id == script_id and e.status not in ("accepted", "started")
        for _, e in log[-300:]
    )


def burst(robot: str) -> list[ReactiveAction]:
    def one(rule: str, behaviour: str, *actions: Action, when_busy: str = "drop") -> ReactiveAction:
        return ReactiveAction(
            origin=ORIGIN,
            robot=robot,
            rule=rule,
            behaviour=behaviour,
            actionList=actions,
            when_busy=when_busy,  # type: ignore[arg-type]
            hold_ms=1500,
        )

    return [
        one(
            "idle-motion",
            "idle-motion",
            Action("TiltHead", ("left", "small")),
            Action("Pause", (900,)),
            Action("LookInDirection", ("center",)),
        ),
        one("follow-gaze", "gaze-following", Action("LookInDirection", ("lowerLeft",)), when_busy="hold"),
        one("acknowledge-pause", "backchannel", Action("SayText", ("Mm-hm.",))),
        one("idle-blink", "idle-motion", Action("Blink", ())),
    ]


async def feed_reactions(arbiter: Arbiter, robot: str, seed: int) -> None:
    """The default rules on the simulated user's percepts at 10 Hz, their reactions handed to the arbiter."""
    reactions, signals = Reactions(load_rules(), seed), Signals(seed, period_s=0.1)
    gazes = ("task", "task", "robot", "away")
    loop, tick = asyncio.get_running_loop(), 0
    start = loop.time()
    while True:
        tick += 1
        now = loop.time() - start
        signal = signals.step(gazes[(tick // 30) % 4])
        made = reactions.tick(now)
        if signal is not None:
            made += reactions.observe(
                now=now, speaking=signal.speaking, looking=signal.looking, face=signal.face
            )
        for reaction in made:
            rule = reaction.rule
            arbiter.submit(
                ReactiveAction(
                    origin=ORIGIN,
                    robot=robot,
                    rule=rule.name,
                    behaviour=rule.behaviour,
                    actionList=reaction.actions,
                    when_busy=rule.when_busy,
                    hold_ms=round(rule.hold_s * 1000),
                    priority=rule.priority,
                )
            )
        await asyncio.sleep(0.1)


def lateness(events: list[tuple[float, Any]], scripts: list[ActionScript]) -> dict[tuple[str, int], float]:
    """(script id, action index) → the command's lateness in s: robot took it − its due time."""
    started = {e.script_id: t for t, e in events if isinstance(e, ScriptEvent) and e.status == "started"}
    took: dict[tuple[str, int], float] = {}
    for t, e in events:
        if isinstance(e, ActionEvent) and e.status == "started" and e.action != "Pause":
            took.setdefault((e.script_id, e.index), t)
    out: dict[tuple[str, int], float] = {}
    for script in scripts:
        if script.id not in started:
            continue
        due = started[script.id]
        for index, action in enumerate(script.actionList):
            if action.name == "Pause":
                due += int(action.args[0]) / 1000
                continue
            if action.name == "SayText":
                continue  # speech waits for speech by design (the runner's queue): not a due time
            if (script.id, index) in took:
                out[(script.id, index)] = took[(script.id, index)] - due
    return out


def at_start(scripts: list[ActionScript]) -> set[tuple[str, int]]:
    """The actions due as their script starts (before its first Pause): those a reaction in flight meets."""
    first: set[tuple[str, int]] = set()
    for script in scripts:
        for index, action in enumerate(script.actionList):
            if action.name == "Pause":
                break
            first.add((script.id, index))
    return first


def compare(
    entry: RobotEntry,
    scripts: list[ActionScript],
    scale: float,
    seed: int,
    policies: list[ScriptHolds],
    simulators: str = "processes",
) -> list[dict[str, Any]]:
    """What reactions add (a robot with them beside one without) under each policy, and what a pair
    without any differs by; the sessions one after another in this process, on the same scripts and seed."""
    control = asyncio.run(run_session(entry, scripts, scale, None, seed, simulators))
    c1, c2 = lateness(control["alone"], scripts), lateness(control["beside"], scripts)
    noise = [1000 * (c2[k] - c1[k]) for k in c1.keys() & c2.keys()]
    rows = []
    for holds in policies:
        test = asyncio.run(run_session(entry, scripts, scale, holds, seed, simulators))
        rows.append({"policy": holds, **_effect(entry, scripts, test, noise)})
    return rows


def _effect(
    entry: RobotEntry, scripts: list[ActionScript], test: dict[str, Any], noise: list[float]
) -> dict[str, Any]:
    a, b = lateness(test["alone"], scripts), lateness(test["beside"], scripts)
    added = {k: 1000 * (b[k] - a[k]) for k in a.keys() & b.keys()}
    first = at_start(scripts)
    reactive = [e for _, e in test["beside"] if isinstance(e, ReactiveEvent)]
    flight: InFlight = test["flight"]
    return {
        "script_sent": flight.script_sent,
        "behind_reaction": flight.script_behind_reaction,
        "robot": entry.name,
        "actions": len(added),
        "alone_p50": 1000 * statistics.median(a.values()),
        "beside_p50": 1000 * statistics.median(b.values()),
        "beside_max": 1000 * max(b.values()),
        "added_p50": statistics.median(added.values()),
        "added_p99": pct(list(added.values()), 0.99),
        "added_max": max(added.values()),
        "added_max_first": max((d for k, d in added.items() if k in first), default=0.0),
        "added_max_later": max((d for k, d in added.items() if k not in first), default=0.0),
        "noise_max": max(abs(d) for d in noise),
        "noise_p50": statistics.median(noise),
        "over_1ms": sum(d > 1.0 for d in added.values()),
        "over_bound": sum(d > BOUND_MS for d in added.values()),
        "noise_over_bound": sum(abs(d) > BOUND_MS for d in noise),
        "counts": test["counts"],
        "preempted_by_script": sum(
            e.status == "preempted" and e.by in {s.id for s in scripts} for e in reactive
        ),
    }


# ---- the report ---------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--percepts", type=int, default=400)
    parser.add_argument("--gap-ms", type=float, default=20.0)
    parser.add_argument("--scripts", type=int, default=24)
    parser.add_argument("--scale", type=float, default=0.25)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--policies",
        default="its-parts,every-part",
        help="the arbiter's script_holds policies to run, side by side in this one session",
    )
    parser.add_argument(
        "--robots", default="", help="comma-separated robot names (default: every simulated one)"
    )
    parser.add_argument("--only-scripts", action="store_true", help="skip the latency and load parts")
    parser.add_argument(
        "--simulators",
        choices=("processes", "in-process"),
        default="processes",
        help="each robot's simulator a process of its own, or on the benchmark's loop (%(default)s)",
    )
    args = parser.parse_args(argv)
    header = machine()
    scripts = session_scripts(args.scripts, args.seed)
    policies: list[ScriptHolds] = [p for p in args.policies.split(",") if p]  # type: ignore[misc]
    wanted = {r for r in args.robots.split(",") if r}
    entries = [e for e in registry.robots() if e.simulated and (not wanted or e.name in wanted)]
    if args.only_scripts:  # a quick look, nothing written
        for entry in entries:
            for row in compare(entry, scripts, args.scale, args.seed, policies, args.simulators):
                print({k: v for k, v in row.items() if k != "counts"}, row["counts"])
        return 0
    lat = latency(args.percepts, args.gap_ms)
    rate, per = state_machine()
    submit_us, turn_us = asyncio.run(_arbiter_cost(5000))
    rows = [
        row
        for entry in entries
        for row in compare(entry, scripts, args.scale, args.seed, policies, args.simulators)
    ]
    sent, received = lat["sent"], lat["received"]
    lines = [
        "# The reactive layer: percept to reaction, the state machine, scripts beside reactions",
        "",
        f"Machine: {header}. The machine was shared with other work while this ran (2 cores, load above).",
        "",
        "## Percept → reactive action sent (real router, the reactive service a process of its own)",
        "",
        f"{len(sent)} percepts, one every {args.gap_ms:g} ms, each a new look direction; one gaze-following rule "
        "without refractory time (so each gives one reaction). From just before the percept is published to "
        "the reaction's send stamp (sent), and to its arrival at a subscriber (received).",
        "",
        "| | p50 ms | p90 ms | p99 ms | max ms | target |",
        "|---|---|---|---|---|---|",
        f"| percept → reaction sent | {pct(sent, 0.5):.2f} | {pct(sent, 0.9):.2f} | {pct(sent, 0.99):.2f} | "
        f"{max(sent):.2f} | p50 < {LATENCY_P50_MS:g} ms: {'met' if pct(sent, 0.5) < LATENCY_P50_MS else 'NOT met'} |",
        f"| percept → reaction received | {pct(received, 0.5):.2f} | {pct(received, 0.9):.2f} | "
        f"{pct(received, 0.99):.2f} | {max(received):.2f} | |",
        "",
        "## State machine load",
        "",
        f"`Reactions` with the default rules on the simulated user's percepts: {rate:,.0f} percepts (each with "
        f"a tick) per second on one core, {per:.2f} reactions per percept.",
        "",
        f"The arbiter's own work on a bridge's loop (the only reactive work there): {submit_us:.1f} µs per "
        f"reaction taken (each preempting the one before on the head), {turn_us:.1f} µs per script start and "
        "end (reserving and freeing its parts).",
        "",
        "## Script actions delayed by reactions",
        "",
        f"{len(scripts)} planned behaviours (a seeded sample of the tangram census, seed {args.seed}), each after "
        f"the last ended, durations at scale {args.scale:g}; on a robot alone and on one with the default rules "
        "fed by the simulated user at 10 Hz and a burst of four reactions (idle motion, a gaze look, a spoken "
        "backchannel, a blink) just before each script. Lateness: the robot took the command − its due time "
        "on the script's clock (speech excluded: it waits for speech by design). Added: with reactions − "
        "alone, per action. The two robots run side by side on one event loop (their simulators "
        f"{'each a process of its own' if args.simulators == 'processes' else 'on the same loop'}), given each "
        "script at the same moment, so that the machine's noise falls on both; a pair neither with reactions "
        "shows what that noise is (alone vs alone: the largest difference either way, and how many differ "
        "beyond the bound). Each policy of the arbiter (`script_holds`) is its own session, one after another "
        "in this run, on the same scripts and seed: `its-parts`, a script holds the parts its actions use "
        "(reactions on the others go on); `every-part`, a script holds every part while it runs. 'Due at "
        "start': the actions due as the script starts, which meet the reactions' commands still in flight. "
        "'Behind a reaction': the script's commands sent while a reaction's command was on its way to the "
        f"robot (sent, not yet taken). Bound: {BOUND_MS:g} ms.",
        "",
        "| robot | policy | actions | lateness alone p50 ms | with reactions p50 ms | with reactions max ms | "
        "added p50 / p99 ms | added max ms (due at start / later) | added > 1 ms | added > bound | "
        "alone vs alone: p50, max ms, > bound | commands behind a reaction | reactions taken | run | dropped | "
        "held | preempted by a script | speech stopped |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        c = r["counts"]
        lines.append(
            f"| {r['robot']} | {r['policy']} | {r['actions']} | {r['alone_p50']:.2f} | {r['beside_p50']:.2f} | "
            f"{r['beside_max']:.2f} | {r['added_p50']:.2f} / {r['added_p99']:.2f} | {r['added_max']:.2f} "
            f"({r['added_max_first']:.2f} / {r['added_max_later']:.2f}) | {r['over_1ms']} | "
            f"{r['over_bound']} | {r['noise_p50']:.2f}, {r['noise_max']:.2f}, {r['noise_over_bound']} | "
            f"{r['behind_reaction']} of {r['script_sent']} | {c.received} | {c.started} | {c.dropped} | "
            f"{c.held} | {r['preempted_by_script']} | {c.speech_stops} |"
        )
    load_end = " ".join(f"{x:.2f}" for x in os.getloadavg())
    lines += ["", f"Load average at the end: {load_end}."]
    lines += [
        "",
        "Both runs share the machine's noise, so an added delay of a few tenths of a millisecond either way is "
        "noise; negative values mean the run with reactions was the faster one for that action.",
        "",
    ]
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

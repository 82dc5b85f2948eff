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

import contextlib
import os
import threading
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import msgspec
import pytest

from benchmarks.faults import FLOW, TARGETS, Stack, inject, stack
from benchmarks.overload import wait_addressed
from sar import robots as registry
from services.planner.behaviour import MODELS, BehaviourPlanner
from services.planner.service import PlannerService, load_planner
from shared import security
from shared.bus import Bus, Presence, Received, open_router
from shared.delivery import IdJournal
from shared.keys import ANY, Keys
from shared.messages import (
    Action,
    ActionScript,
    Cancel,
    Event,
    Intent,
    Origin,
    Outcome,
    ScriptEvent,
    new_id,
    now,
)
from shared.testing import ServiceProcess, run_service, start_router, wait_subscribed, wait_until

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
    # the flow before and after the fault went out (FLOW s each at 5 a second, and what the fault's own
    # time adds: little when a service is back at once)
    assert result.sent >= 2 * FLOW * 5, result
    assert result.silent == 0, f"{result.silent} of {result.sent} intents got no outcome: {result}"
    assert result.doubled == 0, result
    assert result.unfinished == 0, f"accepted scripts without a final event: {result}"
    assert result.final_twice == 0, result
    assert result.never_reached == 0, f"planned scripts no bridge answered: {result}"
    if target in ("misty", "nao") and fault == "kill":
        # What the killed bridge had accepted (it is always busy at this rate) was answered by the one
        # started again, not run twice.
        assert "bridge restarted" in result.errors, result.errors
        assert set(result.errors) <= {"bridge restarted", "overloaded"}, result.errors


# ---- a cancel that comes before its script --------------------------------------------------------
def test_a_script_whose_cancel_came_first_is_answered_cancelled_and_never_run(tmp_path: Path) -> None:
    with start_router() as router:
        config = router.client_config("t-faults-cancel-first")
        env = {"SAR_STATE_DIR": str(tmp_path)}
        with (
            run_service(
                "services.simrobot",
                "--robot",
                "misty",
                config=replace(config, instance="r1"),
                ready="simrobot",
                env=env,
            ),
            Bus("test", config) as bus,
        ):
            events: dict[str, list[ScriptEvent]] = defaultdict(list)
            bus.subscribe(
                bus.keys.event("misty"),
                Event,
                lambda e, _: isinstance(e, ScriptEvent) and events[e.script_id].append(e),
            )
            wait_subscribed(bus)
            pause = (Action("Pause", (50,)),)
            older = ActionScript(
                origin=bus.origin,
                intent_id=new_id(),
                robot="misty",
                intent="instruct",
                description="t",
                actionList=pause,
            )
            named = msgspec.structs.replace(older, id=new_id(), time=now())
            cancel = Cancel(origin=bus.origin, robot="misty", script_id=named.id)
            everything = Cancel(origin=bus.origin, robot="misty")  # after ``older`` was made
            bus.publish(bus.keys.cancel("misty"), cancel)
            bus.publish(bus.keys.cancel("misty"), everything)
            # The cancels first, as a replay may bring them: proof that the bridge has handled them is a
            # probe script cancelled the same way (cancels are handled in order, on a worker of their own).
            for _ in range(50):
                probe = msgspec.structs.replace(older, id=new_id(), time=now())
                bus.publish(
                    bus.keys.cancel("misty"), Cancel(origin=bus.origin, robot="misty", script_id=probe.id)
                )
                bus.publish(bus.keys.script("misty"), probe)
                assert wait_until(lambda p=probe: events.get(p.id))
                if events[probe.id][0].status == "cancelled":
                    break
            later = msgspec.structs.replace(older, id=new_id(), time=now())
            for script in (named, older, later):
                bus.publish(bus.keys.script("misty"), script)
            assert wait_until(lambda: all(events.get(s.id) for s in (named, older)))
            assert wait_until(lambda: "finished" in [e.status for e in events.get(later.id, [])])
            assert [(e.status, e.by) for e in events[named.id]] == [("cancelled", cancel.id)]
            assert [(e.status, e.by) for e in events[older.id]] == [("cancelled", everything.id)]


# ---- replay through the secured router: the role policy lets it through, and only from publishers ----
@pytest.mark.slow
def test_through_the_secured_router_a_restarted_planner_gets_what_was_sent_while_it_was_down(
    tmp_path: Path,
) -> None:
    deployment = security.create(tmp_path / "deployment", robots=tuple(registry.names()))
    ns = f"t-faults-sec-{os.getpid()}"
    env = {"SAR_STATE_DIR": str(tmp_path / "state")}
    with open_router(["tls/127.0.0.1:0"], secure=deployment) as router:
        role = lambda user: router.client_config(ns, instance=f"{user}-1", user=user)  # noqa: E731
        outcomes: dict[str, list[Outcome]] = defaultdict(list)
        events: dict[str, list[str]] = defaultdict(list)
        alive: set[str] = set()
        lock = threading.Lock()

        def on_outcome(o: Outcome, _: Received) -> None:
            with lock:
                outcomes[o.intent_id].append(o)

        def on_event(e: Event, _: Received) -> None:
            if not isinstance(e, ScriptEvent):  # the key carries action events too
                return
            with lock:
                events[e.script_id].append(e.status)

        def on_presence(p: Presence) -> None:
            with lock:
                (alive.add if p.alive else alive.discard)(p.instance)

        def planner() -> ServiceProcess:
            process = ServiceProcess("services.planner", config=role("planner"), env=env)
            assert wait_until(lambda: "planner-1" in alive, timeout=30), process.output()
            return process

        with (
            Bus("console", role("console")) as console,
            Bus("perception", role("perception-tangram")) as perception,
            ServiceProcess("services.simrobot", ("--robot", "misty"), config=role("bridge-misty"), env=env),
        ):
            console.watch(on_presence)
            console.subscribe(console.keys.outcome(), Outcome, on_outcome, replay=True)
            console.subscribe(console.keys.event(ANY), Event, on_event, replay=True)
            first = planner()  # (no wait_subscribed: its probe key is outside what the policy allows)
            wait_addressed(console)
            first.process.kill()
            first.process.wait()
            first.__exit__()
            assert wait_until(lambda: "planner-1" not in alive)
            sent = [
                Intent(origin=console.origin, intent="instruct", robots=("misty",), conditions={"level": 3})
                for _ in range(5)
            ]
            for intent in sent:  # nobody plans these now: the console's advanced publisher keeps them
                console.publish(console.keys.intent(), intent)
            # A perception source may not publish a script, nor serve a cache of scripts to replay.
            forged = ActionScript(
                origin=perception.origin,
                intent_id="forged-intent",
                robot="misty",
                intent="instruct",
                description="not from the planner",
                actionList=(Action("SayText", ("open the door",)),),
            )
            perception.publish(perception.keys.script("misty"), forged)
            with planner() as second:
                replayed = wait_until(lambda: all(outcomes.get(i.id) for i in sent), timeout=30)
                assert replayed, second.output()
                with lock:
                    assert [len(outcomes[i.id]) for i in sent] == [1] * len(sent)
                    assert {outcomes[i.id][0].status for i in sent} == {"planned"}
                scripts = [outcomes[i.id][0].scripts["misty"] for i in sent]
                assert wait_until(lambda: all(events.get(s) for s in scripts))
                assert forged.id not in events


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


# ---- where a planner's restart can answer an intent twice ------------------------------------------
class _Killed(BaseException):
    """The planner process dying at this point: nothing after it runs (not an Exception: not caught)."""


class _Wire:
    """What a PlannerService needs of a bus to serve one intent; ``kill_at`` kills it there."""

    def __init__(self, namespace: str, kill_at: str | None) -> None:
        self.keys, self.origin = Keys(namespace), Origin(service="planner", instance="main")
        self.kill_at = kill_at
        self.sent: list[msgspec.Struct] = []

    def publish(self, key: str, msg: msgspec.Struct) -> None:
        kind = "script" if key.endswith("/script") else "outcome"
        if self.kill_at == f"before {kind}":
            raise _Killed
        self.sent.append(msg)
        if self.kill_at == f"after {kind}":
            raise _Killed


@pytest.fixture(scope="module")
def behaviour_planner() -> BehaviourPlanner:
    return load_planner(MODELS)


@pytest.mark.parametrize(
    ("kill_at", "answers"),
    [
        ("before script", ["rejected"]),  # taken, nothing sent: the next planner says it was cut off
        ("after script", ["rejected"]),  # the script went, no outcome: cut off (it may have gone)
        ("before outcome", ["rejected"]),
        ("after outcome", ["planned", "rejected"]),  # the one window: the outcome went, "answered" not
        (None, ["planned"]),  # answered and written down: a replay is not answered again
    ],
)
def test_a_planner_killed_and_started_again_answers_twice_only_between_its_outcome_and_its_journal_line(
    behaviour_planner: BehaviourPlanner,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    kill_at: str | None,
    answers: list[str],
) -> None:
    # docs/architecture.md, "Restarts": each point a kill -9 can fall on while the planner serves one
    # intent, and what the intent gets from it and from the planner started again, to which it is
    # replayed. Exactly one answer everywhere but one window, two calls apart on one thread.
    monkeypatch.setenv("SAR_STATE_DIR", str(tmp_path))
    client = Origin(service="console", instance="t")
    intent = Intent(origin=client, intent="instruct", robots=("misty",), conditions={"level": 3})
    raw = msgspec.Raw(msgspec.json.encode(intent))
    outcomes: list[str] = []
    for life in ("first", "restarted"):  # the same instance's journal, the intent replayed to the second
        wire = _Wire("t-windows", kill_at if life == "first" else None)
        service = PlannerService(wire, behaviour_planner, MODELS)  # type: ignore[arg-type]
        service.live = SimpleNamespace(names=("misty",))  # type: ignore[assignment]
        with contextlib.suppress(_Killed):
            service._on_intent(raw, Received(wire.keys.intent()))
        service._answered.close()
        outcomes += [m.status for m in wire.sent if isinstance(m, Outcome)]
    assert outcomes == answers


@pytest.mark.parametrize(
    ("kill_at", "answers"),
    [
        ("before outcome", ["planned"]),  # shed, not answered yet: planned when replayed (was: no answer)
        ("after outcome", ["overloaded", "planned"]),  # the window: its "overloaded" went, the line not
        (None, ["overloaded"]),
    ],
)
def test_an_intent_shed_by_a_planner_killed_meanwhile_is_answered_all_the_same(
    behaviour_planner: BehaviourPlanner,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    kill_at: str | None,
    answers: list[str],
) -> None:
    monkeypatch.setenv("SAR_STATE_DIR", str(tmp_path))
    client = Origin(service="console", instance="t")
    intent = Intent(origin=client, intent="instruct", robots=("misty",), conditions={"level": 3})
    raw = msgspec.Raw(msgspec.json.encode(intent))
    outcomes: list[str] = []
    for life in ("first", "restarted"):  # shed by the first (its queue full), replayed to the second
        wire = _Wire("t-shed-windows", kill_at if life == "first" else None)
        service = PlannerService(wire, behaviour_planner, MODELS)  # type: ignore[arg-type]
        service.live = SimpleNamespace(names=("misty",))  # type: ignore[assignment]
        handle = service._on_shed_intent if life == "first" else service._on_intent
        with contextlib.suppress(_Killed):
            handle(raw, Received(wire.keys.intent()))
        service._answered.close()
        outcomes += [m.status for m in wire.sent if isinstance(m, Outcome)]
    assert outcomes == answers

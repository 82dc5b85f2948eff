"""The accounting contract (``docs/architecture.md``, "Delivery"), held with real processes over a real
router: every intent gets exactly one outcome however fast intents come, a cancel is never shed, an id
sent twice is answered once as such, and an intent for a robot nobody serves is not planned."""

from __future__ import annotations

import threading
import time
from collections import Counter, defaultdict
from collections.abc import Iterator
from dataclasses import replace

import msgspec
import pytest

from benchmarks.overload import Tally, flood, stand_in_robot, wait_addressed
from sar.commands.trace import describe
from services.planner.service import split_by_liveness
from shared.bus import IDLE_GAP_NS, Bus, Received
from shared.delivery import FINAL_SCRIPT_EVENTS, RecentIds
from shared.keys import ANY
from shared.messages import (
    Action,
    ActionEvent,
    ActionScript,
    Cancel,
    Intent,
    Origin,
    Outcome,
    ScriptEvent,
    new_id,
)
from shared.testing import RouterProcess, run_service, start_router, wait_subscribed, wait_until

ORIGIN = Origin(service="test", instance="pytest")


@pytest.fixture(scope="module")
def router() -> Iterator[RouterProcess]:
    with start_router() as r:
        yield r  # type: ignore[misc]


# The quick tier floods at the highest rate only; make test sweeps all three (a load sweep, like the IPC's).
@pytest.mark.parametrize(
    "rate", [pytest.param(500, marks=pytest.mark.slow), pytest.param(1000, marks=pytest.mark.slow), 2000]
)
def test_intents_far_faster_than_the_planner_plans_each_get_exactly_one_outcome(
    router: RouterProcess, rate: int
) -> None:
    config = router.client_config(f"t-overload-{rate}")
    tally = Tally()
    with (
        run_service("services.planner", config=replace(config, instance="planner"), ready="planner"),
        Bus("test", config, queue_size=1 << 16) as bus,
    ):
        stand_in_robot(bus)
        wait_addressed(bus)
        bus.subscribe(bus.keys.outcome(), Outcome, tally.on_outcome)
        wait_subscribed(bus)
        flood(bus, tally, rate, seconds=4)
        wait_until(lambda: not tally.silent(), timeout=30)
        assert len(tally.sent) == 4 * rate
        assert tally.silent() == [], f"{len(tally.silent())} of {len(tally.sent)} intents got no outcome"
        assert tally.doubled() == []
        assert sum(tally.statuses.values()) == len(tally.sent)
        assert tally.statuses["planned"] > 0
        assert set(tally.statuses) <= {"planned", "overloaded"}, tally.statuses


# ---- a bridge: cancels are never shed, a script's id is used once ----------------------------------
def _script(robot: str = "misty", **kw: object) -> ActionScript:
    pauses = tuple(Action("Pause", (10_000,)) for _ in range(3))  # 30 s: still running when cancelled
    return ActionScript(
        origin=ORIGIN,
        intent_id=new_id(),
        robot=robot,
        intent="instruct",
        description="t",
        actionList=pauses,
        **kw,
    )


class Events:
    """The script events a bus sees, by script id."""

    def __init__(self, bus: Bus) -> None:
        self.by_script: dict[str, list[ScriptEvent]] = defaultdict(list)
        self._lock = threading.Lock()
        bus.subscribe(bus.keys.event(ANY), ScriptEvent | ActionEvent, self._on_event)

    def _on_event(self, event: ScriptEvent | ActionEvent, _: Received) -> None:
        if isinstance(event, ScriptEvent):
            with self._lock:
                self.by_script[event.script_id].append(event)

    def statuses(self, script_id: str) -> list[str]:
        with self._lock:
            return [e.status for e in self.by_script[script_id]]

    def final(self, script_id: str) -> list[ScriptEvent]:
        with self._lock:
            return [e for e in self.by_script[script_id] if e.status in FINAL_SCRIPT_EVENTS]


@pytest.fixture(scope="module")
def bridge(router: RouterProcess) -> Iterator[tuple[Bus, Events]]:
    config = router.client_config("t-accounting-bridge")
    with (
        run_service(
            "services.simrobot", "--robot", "misty", config=replace(config, instance="r1"), ready="simrobot"
        ),
        Bus("test", config, queue_size=1 << 16) as bus,
    ):
        events = Events(bus)
        wait_subscribed(bus)
        yield bus, events


def test_ten_thousand_cancels_in_a_second_are_none_of_them_lost(bridge: tuple[Bus, Events]) -> None:
    bus, events = bridge
    scripts = [_script() for _ in range(9)]  # one runs, eight wait: the bridge's queue holds them all
    bus.publish(bus.keys.script("misty"), scripts[0])
    assert wait_until(lambda: "started" in events.statuses(scripts[0].id))
    for s in scripts[1:]:
        bus.publish(bus.keys.script("misty"), s)
    assert wait_until(lambda: all("accepted" in events.statuses(s.id) for s in scripts))
    cancels = [Cancel(origin=ORIGIN, robot="misty", script_id=new_id()) for _ in range(10_000)]
    for k, s in enumerate(scripts):  # the cancels that matter, spread through the flood
        cancels[(k + 1) * 1000] = Cancel(origin=ORIGIN, robot="misty", script_id=s.id)
    for cancel in cancels:  # as fast as this process publishes: about a second, here
        bus.publish(bus.keys.cancel("misty"), cancel)
    assert wait_until(lambda: all(events.final(s.id) for s in scripts), timeout=30)
    by = {cancel.script_id: cancel.id for cancel in cancels}
    for s in scripts:
        [final] = events.final(s.id)
        assert (final.status, final.by, final.error) == ("cancelled", by[s.id], "")


def test_a_script_sent_twice_runs_once_and_its_copy_is_refused(bridge: tuple[Bus, Events]) -> None:
    bus, events = bridge
    short = msgspec.structs.replace(_script(), actionList=(Action("Pause", (50,)),))
    bus.publish(bus.keys.script("misty"), short)
    bus.publish(bus.keys.script("misty"), short)
    assert wait_until(lambda: {"refused", "finished"} <= set(events.statuses(short.id)))
    statuses = events.statuses(short.id)
    assert sorted(statuses) == ["accepted", "finished", "refused", "started"], statuses
    [refused] = [e for e in events.final(short.id) if e.status == "refused"]
    assert refused.error.startswith("duplicate:")


# ---- the planner: an intent's id is used once ------------------------------------------------------
@pytest.fixture(scope="module")
def planner(router: RouterProcess) -> Iterator[tuple[Bus, Tally, list[ActionScript]]]:
    config = router.client_config("t-accounting-planner")
    tally, scripts = Tally(), []
    with (
        run_service("services.planner", config=replace(config, instance="planner"), ready="planner"),
        Bus("test", config) as bus,
    ):
        stand_in_robot(bus)
        wait_addressed(bus)
        bus.subscribe(bus.keys.outcome(), Outcome, tally.on_outcome)
        bus.subscribe(bus.keys.script(ANY), ActionScript, lambda s, _: scripts.append(s))
        wait_subscribed(bus)
        yield bus, tally, scripts


def test_an_intent_sent_twice_is_planned_once_and_its_copy_rejected_as_a_duplicate(
    planner: tuple[Bus, Tally, list[ActionScript]],
) -> None:
    bus, tally, scripts = planner
    intent = Intent(origin=ORIGIN, intent="instruct", robots=("misty",), conditions={"level": 3})
    bus.publish(bus.keys.intent(), intent)
    bus.publish(bus.keys.intent(), intent)
    assert wait_until(lambda: len(tally.answers_to(intent.id)) == 2)
    first, second = tally.answers_to(intent.id)
    assert first.status == "planned"
    assert (second.status, second.reason.split(":")[0]) == ("rejected", "duplicate")
    assert [s.id for s in scripts if s.intent_id == intent.id] == [first.scripts["misty"]]


# ---- the planner: only robots whose bridge is alive get a script ------------------------------------
def test_an_intent_for_a_robot_nobody_serves_is_undeliverable_and_nothing_is_published(
    planner: tuple[Bus, Tally, list[ActionScript]],
) -> None:
    bus, tally, scripts = planner
    intent = Intent(origin=ORIGIN, intent="instruct", robots=("r2d2",), conditions={"level": 3})
    bus.publish(bus.keys.intent(), intent)
    assert wait_until(lambda: tally.answers_to(intent.id))
    [outcome] = tally.answers_to(intent.id)
    assert (outcome.status, outcome.undeliverable, outcome.scripts) == ("undeliverable", ("r2d2",), {})
    assert "r2d2" in outcome.reason
    # Its script would have come before its outcome: a later intent's script shows none is on the way.
    later = Intent(origin=ORIGIN, intent="instruct", robots=("misty",), conditions={"level": 3})
    bus.publish(bus.keys.intent(), later)
    assert wait_until(lambda: any(s.intent_id == later.id for s in scripts))
    assert [s for s in scripts if s.intent_id == intent.id] == []


def test_an_intent_for_a_live_robot_and_a_gone_one_is_planned_for_the_live_one_only(
    planner: tuple[Bus, Tally, list[ActionScript]],
) -> None:
    bus, tally, scripts = planner
    intent = Intent(origin=ORIGIN, intent="instruct", robots=("misty", "r2d2"), conditions={"level": 3})
    bus.publish(bus.keys.intent(), intent)
    assert wait_until(lambda: tally.answers_to(intent.id))
    [outcome] = tally.answers_to(intent.id)
    assert (outcome.status, set(outcome.scripts), outcome.undeliverable) == ("planned", {"misty"}, ("r2d2",))
    assert wait_until(lambda: any(s.intent_id == intent.id for s in scripts))
    assert {s.robot for s in scripts if s.intent_id == intent.id} == {"misty"}


# ---- what a user reads -----------------------------------------------------------------------------
def test_sar_trace_names_each_final_outcome_and_what_was_left_out() -> None:
    def outcome(status: str, **kw: object) -> Outcome:
        return Outcome(origin=ORIGIN, intent_id="i1", intent="instruct", status=status, **kw)

    overloaded = outcome("overloaded", reason="overloaded: 256 intents are waiting")
    gone = outcome("undeliverable", reason="no bridge is alive for r2d2", undeliverable=("r2d2",))
    partial = outcome("planned", scripts={"misty": "s1234567890"}, undeliverable=("r2d2",))
    assert describe(overloaded) == "overloaded: overloaded: 256 intents are waiting"
    assert describe(gone) == "undeliverable: no bridge is alive for r2d2"
    assert describe(partial).endswith("(undeliverable: r2d2)")
    refused = ScriptEvent(
        origin=ORIGIN, intent_id="i1", script_id="s1", robot="misty", status="refused", error="duplicate: x"
    )
    assert describe(refused).endswith("script refused: duplicate: x")


def test_the_wire_holds_each_status_to_what_it_must_carry() -> None:
    base = {"origin": ORIGIN, "intent_id": "i1", "intent": "instruct"}
    with pytest.raises(ValueError, match="needs a `reason`"):
        Outcome(status="overloaded", **base)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="names its robots"):
        Outcome(status="undeliverable", reason="gone", **base)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="planned or undeliverable only"):
        Outcome(status="rejected", reason="bad", undeliverable=("r2d2",), **base)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="failed or refused"):
        ScriptEvent(origin=ORIGIN, intent_id="i1", script_id="s1", robot="misty", status="refused")


def test_scripts_far_faster_than_a_robot_runs_them_each_get_exactly_one_final_event(
    bridge: tuple[Bus, Events],
) -> None:
    bus, events = bridge
    scripts = [msgspec.structs.replace(_script(), actionList=(Action("Pause", (1,)),)) for _ in range(2000)]
    for s in scripts:  # as fast as this process publishes
        bus.publish(bus.keys.script("misty"), s)
    assert wait_until(lambda: all(events.final(s.id) for s in scripts), timeout=60)
    finals = [events.final(s.id) for s in scripts]
    assert all(len(f) == 1 for f in finals), [f for f in finals if len(f) != 1][:3]
    by_status = Counter(f[0].status for f in finals)
    assert set(by_status) <= {"finished", "failed"} and by_status["finished"] > 0, by_status
    failed = [f[0] for f in finals if f[0].status == "failed"]
    assert all(e.error.startswith("overloaded:") for e in failed), {e.error for e in failed}


# ---- the bus's policies, one by one ----------------------------------------------------------------
@pytest.mark.parametrize("policy", ["on_shed", "never_shed", "observer"])
def test_a_full_queue_answers_waits_or_drops_as_its_subscription_says(policy: str) -> None:
    with start_router(in_process=True) as router:
        config = router.client_config(f"t-policy-{policy.replace('_', '-')}")
        with Bus("test", config, queue_size=4) as bus, Bus("sender", config) as sender:
            handled: list[str] = []
            shed: list[str] = []
            gate = threading.Event()

            def slow(msg: Cancel, _: Received) -> None:
                gate.wait(5)  # the first message holds the worker until every other one has come
                handled.append(msg.id)

            options: dict[str, object] = {
                "on_shed": {"on_shed": lambda m, _: shed.append(m.id)},
                "never_shed": {"never_shed": True},
                "observer": {},
            }[policy]
            sub = bus.subscribe(bus.keys.cancel("misty"), Cancel, slow, **options)  # type: ignore[arg-type]
            wait_subscribed(bus)
            sent = [Cancel(origin=ORIGIN, robot="misty") for _ in range(50)]
            ids = [c.id for c in sent]
            for cancel in sent:
                sender.publish(bus.keys.cancel("misty"), cancel)
            # One message holds the worker and four wait in its queue: the other 45 or so overflow.
            if policy == "on_shed":
                assert wait_until(lambda: len(shed) >= 45)
                gate.set()
                assert wait_until(lambda: len(handled) + len(shed) == 50)
                assert sorted(handled + shed) == sorted(ids) and sub.drops == 0
            elif policy == "never_shed":  # Zenoh's callback waited for room, so nothing was lost
                gate.set()
                assert wait_until(lambda: len(handled) == 50)
                assert handled == ids and sub.drops == 0 and sub.shed == 0
            else:
                assert wait_until(lambda: sub.drops >= 45)
                gate.set()
                assert wait_until(lambda: len(handled) + sub.drops == 50)
                assert handled == [i for i in ids if i in handled]  # what was kept, in order


def test_inline_when_idle_handles_a_lone_message_on_zenohs_thread_and_a_burst_as_before() -> None:
    """The planner's intents: one after a quiet spell is handled on the subscription's Zenoh thread (no
    thread switch); a burst still queues and sheds, each message answered once, in order, never two at once."""
    with start_router(in_process=True) as router:
        config = router.client_config("t-inline")
        with Bus("test", config, queue_size=4) as bus, Bus("sender", config) as sender:
            handled: list[tuple[str, str]] = []
            shed: list[str] = []
            running = threading.Lock()  # a second handler at once would find it taken
            overlaps: list[str] = []
            gate = threading.Event()

            def handle(msg: Cancel, _: Received) -> None:
                if not running.acquire(blocking=False):
                    overlaps.append(msg.id)
                    return
                try:
                    thread = threading.current_thread().name
                    if thread.startswith("sar-bus"):
                        gate.wait(5)  # the worker holds on while the burst comes
                    handled.append((msg.id, thread))
                finally:
                    running.release()

            sub = bus.subscribe(
                bus.keys.cancel("misty"),
                Cancel,
                handle,
                on_shed=lambda m, _: shed.append(m.id),
                inline_when_idle=True,
            )
            wait_subscribed(bus)
            lone = [Cancel(origin=ORIGIN, robot="misty") for _ in range(5)]
            for cancel in lone:
                sender.publish(bus.keys.cancel("misty"), cancel)
                assert wait_until(lambda c=cancel: c.id in {i for i, _ in handled})
                time.sleep(2 * IDLE_GAP_NS / 1e9)  # pacing: a quiet spell before the next
            assert sub.inline == 5 and not any(t.startswith("sar-bus") for _, t in handled)
            burst = [Cancel(origin=ORIGIN, robot="misty") for _ in range(50)]
            for cancel in burst:
                sender.publish(bus.keys.cancel("misty"), cancel)
            assert wait_until(lambda: len(shed) >= 40)  # the worker holds one, four wait, the rest shed
            gate.set()
            ids = [c.id for c in burst]
            assert wait_until(lambda: len(handled) - 5 + len(shed) == 50)
            done = [i for i, _ in handled[5:]]
            assert sorted(done + shed) == sorted(ids) and done == [i for i in ids if i in done]
            # How many of the burst went inline depends on the sender's pacing (a descheduled sender
            # leaves a quiet spell); that at least 40 were shed shows the burst queued as before.
            assert sub.inline >= 5 and sub.drops == 0 and overlaps == []


def test_the_robots_an_intent_names_split_into_the_live_ones_and_the_rest_in_order() -> None:
    assert split_by_liveness(("nao", "r2d2", "misty"), {"misty", "nao"}) == (("nao", "misty"), ("r2d2",))
    assert split_by_liveness(("r2d2",), ()) == ((), ("r2d2",))
    assert split_by_liveness((), {"misty"}) == ((), ())


def test_recent_ids_find_a_copy_and_forget_the_oldest_past_their_capacity() -> None:
    recent = RecentIds(capacity=3)
    assert [recent.add(i) for i in ("a", "b", "a", "c", "d")] == [True, True, False, True, True]
    assert "a" not in recent and len(recent) == 3  # the fourth id pushed out the first
    assert recent.add("a") and not recent.add("d")

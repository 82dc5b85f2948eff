"""The script runner's timing semantics, priorities, cancel and reporting, on a fake driver and a manual clock."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from typing import Any

import msgspec
import pytest
import structlog

from shared import ontology as onto
from shared.messages import Action, ActionEvent, ActionScript, Cancel, Event, Origin, ScriptEvent
from shared.robot_limits import LimitError, Limits, Range
from shared.script_runner import (
    Done,
    Driver,
    DriverError,
    Interrupted,
    LoopClock,
    ManualClock,
    ScriptRunner,
    Substitution,
    driven,
    settle,
)

ORIGIN = Origin(service="test", instance="t")
WORD_S = 0.1  # the fake robot speaks a word in 100 ms
MOTION_S = 0.5


class FakeDriver:
    """A robot on the manual clock: records (time, call) and completes speech and motion after their time."""

    limits = Limits({"head.pitch": Range(-10, 10)})

    def __init__(self, clock: ManualClock, actions: frozenset[str] | None = None) -> None:
        self.clock = clock
        self.actions = actions or frozenset(
            {"SayText", "PointAt", "LookInDirection", "SetEyes", "TiltHead", "Blink"}
        )
        self.substitutions: dict[str, Substitution] = {}
        self.calls: list[tuple[float, str]] = []
        self.speaking = 0  # how many utterances play at once: must never exceed 1
        self.most_speaking = 0
        self.fail: dict[str, str] = {}  # method → error on sending
        self.hang: set[str] = set()  # methods whose completion never comes
        self.slow: dict[str, float] = {}  # method → seconds the robot takes to take the command
        self.cut: set[str] = set()  # methods the robot cuts short itself (someone else stopped them)

    async def _reply(self, method: str) -> None:
        if method in self.slow:
            await self.clock.sleep(self.slow[method])

    def _record(self, call: str) -> None:
        self.calls.append((round(self.clock.time(), 3), call))
        method = call.split("(")[0]
        if method in self.fail:
            raise DriverError(self.fail[method])

    async def _after(self, seconds: float, method: str) -> None:
        if method in self.hang:
            await asyncio.Event().wait()
        await self.clock.sleep(seconds)
        if method in self.cut:
            raise Interrupted(f"{method}: stopped on the robot by someone else")

    async def say_text(self, text: str) -> Done:
        self._record(f"say_text({text})")
        self.speaking += 1
        self.most_speaking = max(self.most_speaking, self.speaking)

        async def heard() -> None:
            try:
                await self._after(WORD_S * len(text.split()), "say_text")
            finally:
                self.speaking -= 1

        return heard()

    async def point_at(self, direction: str, arm: str) -> Done:
        self._record(f"point_at({direction},{arm})")
        await self._reply("point_at")
        return self._after(MOTION_S, "point_at")

    async def look_in_direction(self, direction: str) -> Done:
        self._record(f"look_in_direction({direction})")
        await self._reply("look_in_direction")
        return self._after(MOTION_S, "look_in_direction")

    async def set_eyes(self, emotion: str) -> Done:
        self._record(f"set_eyes({emotion})")
        return self._after(0, "set_eyes")

    async def tilt_head(self, side: str, amount: str) -> Done:
        self._record(f"tilt_head({side},{amount})")
        await self._reply("tilt_head")
        return self._after(MOTION_S, "tilt_head")

    async def blink(self) -> Done:
        self._record("blink()")
        return self._after(0, "blink")

    async def stop_speech(self) -> None:
        self._record("stop_speech")

    async def stop_motion(self) -> None:
        self._record("stop_motion")


def script(*actions: Action, priority: int = 0, id: str | None = None) -> ActionScript:
    extra = {"id": id} if id else {}
    return ActionScript(
        origin=ORIGIN,
        intent_id="i1",
        robot="fake",
        priority=priority,
        intent="instruct",
        description="test",
        actionList=actions,
        **extra,
    )


def say(text: str) -> Action:
    return Action("SayText", (text,))


def pause(ms: int) -> Action:
    return Action("Pause", (ms,))


LOOK = Action("LookInDirection", ("left",))
POINT = Action("PointAt", ("downwards", "right"))


class Bench:
    """A runner on a fake driver and a manual clock, recording (time, event)."""

    def __init__(self, **kw: Any) -> None:
        self.clock = ManualClock()
        self.driver = FakeDriver(self.clock, kw.pop("actions", None))
        self.events: list[tuple[float, Event]] = []
        self.runner = ScriptRunner(
            self.driver,
            robot="fake",
            origin=ORIGIN,
            emit=lambda e: self.events.append((round(self.clock.time(), 3), e)),
            clock=self.clock,
            **kw,
        )

    def actions(self, status: str | None = None) -> list[tuple[float, int, str]]:
        return [
            (t, e.index, e.status)
            for t, e in self.events
            if isinstance(e, ActionEvent) and status in (None, e.status)
        ]

    def scripts(self) -> list[tuple[float, str, str]]:
        return [(t, e.script_id, e.status) for t, e in self.events if isinstance(e, ScriptEvent)]

    def action_events(self) -> list[ActionEvent]:
        return [e for _, e in self.events if isinstance(e, ActionEvent)]


def run(test: Callable[[Bench], Coroutine[Any, Any, None]], **kw: Any) -> Bench:
    async def main() -> Bench:
        bench = Bench(**kw)
        worker = asyncio.create_task(bench.runner.run())
        try:
            await test(bench)
        finally:
            await bench.runner.close()
            await asyncio.wait_for(worker, 2)
        return bench

    return asyncio.run(main())


# ---- timing ------------------------------------------------------------------------------------------
def test_actions_start_in_order_without_waiting_and_pause_holds_back_what_follows() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("one two"), LOOK, pause(300), POINT, id="s1"))
        await b.clock.advance(5)

    b = run(body)
    assert b.driver.calls == [
        (0, "say_text(one two)"),
        (0, "look_in_direction(left)"),
        (0.3, "point_at(downwards,right)"),
    ]
    assert b.actions() == [
        (0, 0, "started"),
        (0, 1, "started"),
        (0, 2, "started"),
        (0.2, 0, "completed"),
        (0.3, 2, "completed"),
        (0.3, 3, "started"),
        (0.5, 1, "completed"),
        (0.8, 3, "completed"),
    ]
    assert b.scripts() == [(0, "s1", "accepted"), (0, "s1", "started"), (0.8, "s1", "finished")]


def test_a_slow_robot_delays_no_later_action_and_each_part_keeps_its_order() -> None:
    """Actions are due on the script's clock: a robot that takes 50 ms to take a head command delays
    only the next head command, never the speech beside it or the pointing due after the pause."""

    async def body(b: Bench) -> None:
        b.driver.slow["look_in_direction"] = 0.05
        right = Action("LookInDirection", ("right",))
        b.runner.submit(script(LOOK, say("a"), right, pause(100), POINT, id="s1"))
        await b.clock.advance(5)

    b = run(body)
    assert b.driver.calls == [
        (0, "look_in_direction(left)"),
        (0, "say_text(a)"),
        (0.05, "look_in_direction(right)"),
        (0.1, "point_at(downwards,right)"),
    ]
    started = {i: t for t, i, status in b.actions() if status == "started"}
    assert started == {0: 0.05, 1: 0, 2: 0.1, 3: 0, 4: 0.1}


def test_a_driver_that_keeps_a_parts_order_gets_its_next_command_without_waiting_for_the_robot() -> None:
    """A driver that composes a part's commands in the order it was called (its ``keeps_order``) is
    handed the next head command at once, not once the robot took the last one; each still reports
    ``started`` when the robot took it, and the voice still waits for speech to be heard."""

    async def main() -> Bench:
        b = Bench()
        b.driver.keeps_order = frozenset({"head", "voice"})  # type: ignore[attr-defined]
        b.runner = ScriptRunner(
            b.driver,
            robot="fake",
            origin=ORIGIN,
            emit=lambda e: b.events.append((b.clock.time(), e)),
            clock=b.clock,
        )
        worker = asyncio.create_task(b.runner.run())
        b.driver.slow["look_in_direction"] = 0.05
        right = Action("LookInDirection", ("right",))
        b.runner.submit(script(LOOK, say("a b"), right, say("c"), id="s1"))
        await b.clock.advance(5)
        await b.runner.close()
        await asyncio.wait_for(worker, 2)
        return b

    b = asyncio.run(main())
    head = [(t, call) for t, call in b.driver.calls if call.startswith("look")]
    assert head == [(0, "look_in_direction(left)"), (0, "look_in_direction(right)")]  # in order, at once
    assert [(t, call) for t, call in b.driver.calls if call.startswith("say")] == [
        (0, "say_text(a b)"),
        (0.2, "say_text(c)"),
    ]
    started = {i: round(t, 3) for t, i, status in b.actions() if status == "started"}
    assert started == {0: 0.05, 1: 0, 2: 0.05, 3: 0.2}


def test_speech_queues_behind_speech_and_the_rest_goes_on() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a b c"), say("d"), LOOK, id="s1"))
        await b.clock.advance(5)

    b = run(body)
    assert b.driver.calls == [(0, "say_text(a b c)"), (0, "look_in_direction(left)"), (0.3, "say_text(d)")]
    assert b.driver.most_speaking == 1
    assert (0.3, 1, "started") in b.actions() and (0.4, 1, "completed") in b.actions()
    assert b.scripts()[-1] == (0.5, "s1", "finished")  # the look ends last, at 0.5 s


def test_speech_queue_keeps_order_across_a_pause() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a b c d e"), pause(100), say("f"), pause(100), say("g")))
        await b.clock.advance(5)

    b = run(body)
    assert [c for c in b.driver.calls] == [
        (0, "say_text(a b c d e)"),
        (0.5, "say_text(f)"),
        (0.6, "say_text(g)"),
    ]
    assert b.driver.most_speaking == 1


# ---- priority, queue and cancel ----------------------------------------------------------------------
def test_higher_priority_preempts_after_stopping_speech_and_motion() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a long thing to say"), LOOK, id="low"))
        await b.clock.advance(0.1)
        b.runner.submit(script(say("urgent"), priority=50, id="high"))
        await b.clock.advance(5)

    b = run(body)
    calls = [c for _, c in b.driver.calls]
    assert calls == [
        "say_text(a long thing to say)",
        "look_in_direction(left)",
        "stop_speech",
        "stop_motion",
        "say_text(urgent)",
    ]
    assert b.scripts() == [
        (0, "low", "accepted"),
        (0, "low", "started"),
        (0.1, "high", "accepted"),
        (0.1, "low", "preempted"),
        (0.1, "high", "started"),
        (0.2, "high", "finished"),
    ]
    preempted = [e for _, e in b.events if isinstance(e, ScriptEvent) and e.status == "preempted"]
    assert preempted[0].by == "high"
    # nothing more is said about the preempted script's actions
    assert not [e for e in b.action_events() if e.script_id == "low" and e.status == "completed"]


def test_equal_priority_queues_and_runs_after() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a b"), id="first"))
        b.runner.submit(script(say("c"), id="second"))
        await b.clock.advance(5)

    b = run(body)
    assert b.driver.calls == [(0, "say_text(a b)"), (0.2, "say_text(c)")]
    assert [s for s in b.scripts() if s[2] in ("started", "finished")] == [
        (0, "first", "started"),
        (0.2, "first", "finished"),
        (0.2, "second", "started"),
        (0.3, "second", "finished"),
    ]


def test_queue_is_bounded_and_reports_what_it_drops() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a"), id="running"))
        await settle()
        for n in range(3):
            b.runner.submit(script(say("b"), id=f"q{n}"))
        await b.clock.advance(5)

    b = run(body, queue_size=2)
    failed = [e for _, e in b.events if isinstance(e, ScriptEvent) and e.status == "failed"]
    assert [(e.script_id, e.error) for e in failed] == [
        ("q2", "overloaded: dropped, the queue of 2 scripts is full")
    ]
    assert ("q1", "finished") in [(s, st) for _, s, st in b.scripts()]


def test_higher_priority_waiting_jumps_the_queue() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a"), priority=50, id="running"))
        await settle()
        b.runner.submit(script(say("b"), priority=10, id="low"))
        b.runner.submit(script(say("c"), priority=40, id="mid"))
        await b.clock.advance(5)

    b = run(body)
    assert [s for _, s, st in b.scripts() if st == "started"] == ["running", "mid", "low"]


def test_cancel_stops_the_running_script_now() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a b c d"), POINT, id="s1"))
        await b.clock.advance(0.1)
        b.runner.cancel(Cancel(origin=ORIGIN, robot="fake", script_id="s1", id="c1"))
        await b.clock.advance(5)

    b = run(body)
    assert [c for _, c in b.driver.calls][-2:] == ["stop_speech", "stop_motion"]
    assert b.scripts()[-1] == (0.1, "s1", "cancelled")
    assert [e for _, e in b.events if isinstance(e, ScriptEvent)][-1].by == "c1"


def test_cancel_of_a_queued_script_leaves_the_running_one() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a"), id="s1"))
        b.runner.submit(script(say("b"), id="s2"))
        await settle()
        b.runner.cancel(Cancel(origin=ORIGIN, robot="fake", script_id="s2", id="c1"))
        await b.clock.advance(5)

    b = run(body)
    assert (0, "s2", "cancelled") in b.scripts() and (0.1, "s1", "finished") in b.scripts()
    assert "stop_speech" not in [c for _, c in b.driver.calls]


def test_cancel_everything_when_idle_still_stops_the_robot() -> None:
    async def body(b: Bench) -> None:
        b.runner.cancel(Cancel(origin=ORIGIN, robot="fake", id="c1"))
        await settle()

    b = run(body)
    assert [c for _, c in b.driver.calls][:2] == ["stop_speech", "stop_motion"]


# ---- reporting ---------------------------------------------------------------------------------------
def test_unsupported_actions_are_skipped_and_substitutes_reported() -> None:
    async def body(b: Bench) -> None:
        b.driver.substitutions["TiltHead"] = Substitution(
            "looks up to the side instead",
            lambda a: (Action("LookInDirection", (f"upper{a.args[0].title()}",)),),
        )
        b.runner.submit(script(Action("SetEyes", ("happy",)), Action("TiltHead", ("left", "small")), id="s1"))
        await b.clock.advance(5)

    b = run(body, actions=frozenset({"SayText", "LookInDirection"}))
    events = b.action_events()
    assert (events[0].index, events[0].status, events[0].reason) == (
        0,
        "skipped",
        "unsupported: fake cannot SetEyes",
    )
    sub = [e for e in events if e.status == "substituted"][0]
    assert sub.index == 1 and sub.substitute == (Action("LookInDirection", ("upperLeft",)),)
    assert (0.5, 1, "completed") in b.actions()
    assert b.driver.calls == [(0, "look_in_direction(upperLeft)")]
    assert b.scripts()[-1][2] == "finished"
    assert b.runner.capabilities().substitutes == {"TiltHead": "looks up to the side instead"}
    assert b.runner.capabilities().actions == ("LookInDirection", "Pause", "SayText")


def test_bad_arguments_and_driver_errors_fail_the_action_and_the_script_goes_on() -> None:
    async def body(b: Bench) -> None:
        b.driver.fail["point_at"] = "POST arms/set: HTTP 500 (boom)"
        actions = (
            Action("LookInDirection", ("sideways",)),
            Action("Pause", (20_000,)),
            Action("Dance", ()),
            POINT,
            say("still here"),
        )
        b.runner.submit(script(*actions, id="s1"))
        await b.clock.advance(5)

    b = run(body)
    by_index = {(e.index, e.status): e for e in b.action_events()}
    assert "not one of" in by_index[0, "failed"].error
    assert "0..10000" in by_index[1, "failed"].error
    assert by_index[2, "skipped"].reason == "Dance is not an ontology action"
    assert by_index[3, "failed"].error == "POST arms/set: HTTP 500 (boom)"
    assert (4, "completed") in by_index
    last = [e for _, e in b.events if isinstance(e, ScriptEvent)][-1]
    assert last.status == "failed" and "action 3 (PointAt): POST arms/set: HTTP 500" in last.error


def test_a_completion_that_never_comes_fails_after_the_timeout() -> None:
    async def body(b: Bench) -> None:
        b.driver.hang.add("look_in_direction")
        b.runner.submit(script(LOOK, id="s1"))
        await b.clock.advance(11)

    b = run(body, action_timeout=10)
    failed = [e for e in b.action_events() if e.status == "failed"]
    assert failed and "no completion reported within 10 s" in failed[0].error
    assert (10, "s1", "failed") in b.scripts()


class TimedDriver(FakeDriver):
    """The fake robot that says how long each action may take (``time_limit``), can be not ready,
    and whose speech someone else can stop (``abort``)."""

    def __init__(self, clock: ManualClock, actions: frozenset[str] | None = None) -> None:
        super().__init__(clock, actions)
        self.not_ready = ""  # why ready() fails; "" ready
        self.ready_after = 0.0  # seconds ready() takes
        self.aborts: list[asyncio.Future[None]] = []

    async def ready(self) -> None:
        self.calls.append((round(self.clock.time(), 3), "ready"))
        await self.clock.sleep(self.ready_after)
        if self.not_ready:
            raise DriverError(self.not_ready)

    def time_limit(self, call: Action) -> float | None:
        if call.name == "SayText":
            return WORD_S * len(str(call.args[0]).split())
        return MOTION_S

    async def say_text(self, text: str) -> Done:
        heard = await super().say_text(text)
        aborted: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self.aborts.append(aborted)

        async def either() -> None:
            speech = asyncio.ensure_future(heard)
            await asyncio.wait({speech, aborted}, return_when=asyncio.FIRST_COMPLETED)
            if aborted.done():
                speech.cancel()
                aborted.result()
            else:
                await speech

        return either()

    def abort_speech(self) -> None:
        for aborted in self.aborts:
            if not aborted.done():
                aborted.set_exception(Interrupted("speech stopped on the robot"))


def timed_run(test: Callable[[Bench], Coroutine[Any, Any, None]], **kw: Any) -> Bench:
    async def main() -> Bench:
        bench = Bench(**kw)
        bench.driver = TimedDriver(bench.clock, kw.get("actions"))
        bench.runner.driver = bench.driver
        worker = asyncio.create_task(bench.runner.run())
        try:
            await test(bench)
        finally:
            await bench.runner.close()
            await asyncio.wait_for(worker, 2)
        return bench

    return asyncio.run(main())


def test_speech_stopped_by_someone_else_is_interrupted_not_failed() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a b c d e f g h"), LOOK, id="s1"))
        await b.clock.advance(0.2)
        b.driver.abort_speech()  # type: ignore[attr-defined]
        await b.clock.advance(2)

    b = timed_run(body)
    say_events = [e for e in b.action_events() if e.index == 0]
    assert [e.status for e in say_events] == ["started", "interrupted"]
    assert say_events[-1].reason == "speech stopped on the robot"
    assert (1, "completed") in [(i, s) for _, i, s in b.actions()]  # the rest of the script went on
    final = [e for _, e in b.events if isinstance(e, ScriptEvent)][-1]
    assert (final.status, final.error) == ("interrupted", "")
    assert "stop_speech" not in [c for _, c in b.driver.calls]  # nobody here stopped it


def test_a_script_does_not_start_on_a_robot_that_is_not_ready() -> None:
    async def body(b: Bench) -> None:
        b.driver.not_ready = "no event stream at ws://robot/pubsub within 3 s"  # type: ignore[attr-defined]
        b.runner.submit(script(LOOK, say("hello"), id="s1"))
        await b.clock.advance(1)
        b.driver.not_ready = ""  # type: ignore[attr-defined]
        b.runner.submit(script(LOOK, id="s2"))
        await b.clock.advance(1)

    b = timed_run(body)
    assert [c for _, c in b.driver.calls] == ["ready", "ready", "look_in_direction(left)"]
    s1 = [e for _, e in b.events if isinstance(e, ScriptEvent) and e.script_id == "s1"]
    assert [e.status for e in s1] == ["accepted", "started", "failed"]
    assert s1[-1].error == "not started: no event stream at ws://robot/pubsub within 3 s"
    assert not [e for e in b.action_events() if e.script_id == "s1"]  # not one action sent or reported
    assert b.scripts()[-1][1:] == ("s2", "finished")


def test_readiness_is_waited_for_within_its_bound() -> None:
    async def body(b: Bench) -> None:
        b.driver.ready_after = 1.0  # type: ignore[attr-defined]
        b.runner.submit(script(LOOK, id="s1"))
        await b.clock.advance(3)
        b.driver.ready_after = 10.0  # type: ignore[attr-defined]
        b.runner.submit(script(LOOK, id="s2"))
        await b.clock.advance(10)

    b = timed_run(body, ready_timeout=2.0)
    assert (1.0, 0, "started") in b.actions()  # the script's clock starts once the robot is ready
    assert ("s1", "finished") in [(i, s) for _, i, s in b.scripts()]
    failed = [e for _, e in b.events if isinstance(e, ScriptEvent) and e.status == "failed"]
    assert [(e.script_id, e.error) for e in failed] == [("s2", "not started: fake was not ready within 2 s")]


def test_each_action_is_awaited_as_long_as_it_takes_and_stopped_when_overdue() -> None:
    long = " ".join(["word"] * 1000)  # 100 s of speech at the fake's rate: longer than action_timeout

    async def body(b: Bench) -> None:
        b.runner.submit(script(say(long), id="s1"))
        await b.clock.advance(101)
        b.driver.hang.add("look_in_direction")
        b.runner.submit(script(LOOK, id="s2"))
        await b.clock.advance(8)

    b = timed_run(body, action_timeout=60)
    assert ("s1", "finished") in [(i, s) for _, i, s in b.scripts()]
    assert b.runner.completion_bound(LOOK) == pytest.approx(MOTION_S + 5.0)
    overdue = [e for e in b.action_events() if e.script_id == "s2" and e.status == "failed"]
    assert overdue[0].error == "LookInDirection: no completion reported within 5.5 s; stopped"
    assert [c for t, c in b.driver.calls if c == "stop_motion" and 106 < t < 107]  # stopped on time
    assert ("s2", "failed") in [(i, s) for _, i, s in b.scripts()]


def test_overdue_speech_is_stopped_with_the_speech_stop() -> None:
    async def body(b: Bench) -> None:
        b.driver.hang.add("say_text")
        b.runner.submit(script(say("a b c d"), id="s1"))
        await b.clock.advance(8)

    b = timed_run(body)
    assert [c for _, c in b.driver.calls] == ["ready", "say_text(a b c d)", "stop_speech"]
    assert b.driver.calls[-1][0] == pytest.approx(0.4 + 5.0)


def test_an_action_the_robot_cut_short_by_itself_is_interrupted_and_so_is_its_script() -> None:
    async def body(b: Bench) -> None:
        b.driver.cut.add("say_text")
        b.runner.submit(script(say("a b c"), LOOK, id="s1"))
        await b.clock.advance(2)

    b = run(body)
    statuses = {(e.index, e.status): e for e in b.action_events()}
    assert (0, "completed") not in statuses and (1, "completed") in statuses
    assert "someone else" in statuses[0, "interrupted"].reason
    assert b.scripts()[-1][1:] == ("s1", "interrupted")


def test_a_driver_that_bounds_an_action_itself_gets_its_limit_and_grace_not_the_runners_timeout() -> None:
    long = say(" ".join(["word"] * 700))  # 70 s of speech at the fake robot's rate

    async def body(b: Bench) -> None:
        b.driver.time_limit = lambda action: 150.0 if action.name == "SayText" else None  # type: ignore[attr-defined]
        b.runner.submit(script(long, id="long"))
        b.runner.submit(script(Action("LookInDirection", ("left",)), id="hung"))
        b.driver.hang.add("look_in_direction")
        await b.clock.advance(135)

    b = run(body, action_timeout=60)
    assert (70, "long", "finished") in b.scripts()  # not failed at 60 s while the robot talks on
    assert (130, "hung", "failed") in b.scripts()  # an action the driver does not bound: 60 s as before


def test_speech_that_fails_to_send_does_not_block_later_speech() -> None:
    async def body(b: Bench) -> None:
        b.driver.fail["say_text"] = "POST tts/speak: HTTP 503"
        b.runner.submit(script(say("a"), say("b"), id="s1"))
        await b.clock.advance(5)

    b = run(body)
    assert [(i, s) for _, i, s in b.actions()] == [(0, "failed"), (1, "failed")]
    assert b.scripts()[-1][2] == "failed"


def test_close_cancels_what_runs() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a b c d e f"), id="s1"))
        await b.clock.advance(0.1)

    b = run(body)
    assert b.scripts()[-1] == (0.1, "s1", "cancelled")


def test_the_fake_driver_satisfies_the_protocol_and_limits_are_required() -> None:
    clock = ManualClock()
    assert isinstance(FakeDriver(clock), Driver)
    no_limits = FakeDriver(clock)
    no_limits.limits = None  # type: ignore[assignment]
    with pytest.raises(TypeError):
        ScriptRunner(no_limits, robot="fake", origin=ORIGIN, emit=print)


def test_limits_clamp_and_refuse_undeclared_names() -> None:
    limits = Limits({"head.pitch": Range(-40, 26, "deg")})
    assert limits.clamp("head.pitch", -55) == -40 and limits.clamp("head.pitch", 3) == 3
    with pytest.raises(LimitError):
        limits.clamp("head.yaw", 0)
    with pytest.raises(LimitError):
        limits.clamp("head.pitch", float("nan"))


def test_every_clamp_is_counted_and_a_limits_repeats_are_logged_at_its_1st_10th_100th() -> None:
    limits = Limits({"head.pitch": Range(-40, 26, "deg"), "led": Range(0, 255)})
    with structlog.testing.capture_logs() as logged:
        for _ in range(120):
            limits.clamp("head.pitch", -55)
        limits.clamp("head.pitch", 3)  # in range: not a clamp
        limits.clamp("led", 300)
    assert limits.clamped == {"head.pitch": 120, "led": 1}
    lines = [(e["limit"], e["times"]) for e in logged if e["event"] == "command clamped"]
    assert lines == [("head.pitch", 1), ("head.pitch", 10), ("head.pitch", 100), ("led", 1)]
    assert logged[0]["asked"] == -55 and logged[0]["sent"] == -40 and logged[0]["log_level"] == "warning"


def test_the_loop_clock_never_wakes_early() -> None:
    """Its sleeps end on time rather than up to a millisecond late (see LoopClock); never before time."""

    async def body() -> list[float]:
        clock, late = LoopClock(), []
        for seconds in (0.0, 0.0005, 0.003, 0.02):
            start = clock.time()
            await clock.sleep(seconds)
            late.append(clock.time() - start - seconds)
        return late

    assert all(x >= 0 for x in asyncio.run(body()))


# ---- the actions are the ontology's --------------------------------------------------------------
def test_a_new_ontology_action_reaches_its_driver_method_on_its_channel_with_no_runner_edit() -> None:
    """The driver method (the name in snake case), the arguments and the channel are the ontology's:
    an action added there, ``Nod`` on the head, is sent to ``nod(times)`` after the head's look."""
    base = onto.load()
    times = onto.WireArg(name="times", type="integer", source="times")
    count = onto.Param(name="times", type="duration")
    nod = onto.RobotAction(name="Nod", description="Nod.", channel="head", params=(count,), args=(times,))
    extended = msgspec.structs.replace(base, actions=(*base.actions, nod))
    assert driven(extended)["Nod"].method == "nod" and "Nod" not in driven()

    async def body(b: Bench) -> None:
        async def nodding(n: int) -> Done:
            b.driver._record(f"nod({n})")
            return b.driver._after(MOTION_S, "nod")

        b.driver.nod = nodding  # type: ignore[attr-defined]
        b.driver.slow["look_in_direction"] = 0.05
        b.runner.submit(script(LOOK, say("a"), Action("Nod", (2,)), id="s1"))
        await b.clock.advance(5)

    actions = frozenset({"SayText", "LookInDirection", "Nod"})
    b = run(body, actions=actions, ontology=extended)
    assert b.driver.calls == [(0, "look_in_direction(left)"), (0, "say_text(a)"), (0.05, "nod(2)")]
    assert b.scripts()[-1][2] == "finished"


def test_an_ontology_action_without_a_channel_is_named() -> None:
    base = onto.load()
    bare = msgspec.structs.replace(base.action_by_name["SetEyes"], channel="")
    pause = msgspec.structs.replace(base.action_by_name["Pause"], channel="voice")
    broken = msgspec.structs.replace(base, actions=(bare, pause))
    problems = onto.check(broken)
    assert (
        "action SetEyes: every action but Pause needs a channel (the part of the robot it commands)"
        in problems
    )
    assert "action Pause: the script runner keeps it, it commands no channel" in problems


def test_a_second_script_with_an_accepted_ones_id_is_refused_and_not_run() -> None:
    async def body(b: Bench) -> None:
        b.runner.submit(script(say("a"), id="once"))
        await settle()
        b.runner.submit(script(say("b"), id="once"))
        await b.clock.advance(5)

    b = run(body)
    assert [(s, st) for _, s, st in b.scripts()] == [
        ("once", "accepted"),
        ("once", "started"),
        ("once", "refused"),
        ("once", "finished"),
    ]
    assert b.driver.calls == [(0, "say_text(a)")]
    [refused] = [e for _, e in b.events if isinstance(e, ScriptEvent) and e.status == "refused"]
    assert refused.error.startswith("duplicate:")

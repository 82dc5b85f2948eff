"""The reactive layer end to end: real processes over a real Zenoh router, and on every registered robot.

- percepts from the perception SDK reach the reactive service, whose reactions a bridge runs beside a
  script by the arbiter's policy (held while the script has the head, run after it; dropped; cancelled);
- the simulated tangram user's percepts alone make a robot follow gaze, backchannel and move when idle;
- on each registered robot's simulated driver, a script takes the head from a reaction at once and its
  actions go out on time, and the held reaction runs once the script ends (the rule is the same on every
  robot).
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator
from contextlib import AsyncExitStack
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from sar import robots as registry
from services.perception.sdk import Perception, PerceptionError
from services.reactive.rules import RULES_FILE, load_rules
from shared.bus import Bus, Received
from shared.messages import (
    Action,
    ActionEvent,
    ActionScript,
    Cancel,
    Event,
    Origin,
    ReactiveAction,
    ReactiveEvent,
    ScriptEvent,
)
from shared.reactive_arbiter import Arbiter
from shared.robots import RobotEntry
from shared.script_runner import ScriptRunner
from shared.testing import RouterProcess, run_service, start_router, wait_subscribed, wait_until

FINAL = {"completed", "dropped", "preempted", "cancelled", "failed"}
ORIGIN = Origin(service="test", instance="t")


@pytest.fixture(scope="module")
def router() -> Iterator[RouterProcess]:
    with start_router() as running:
        assert isinstance(running, RouterProcess)
        yield running


class Watch:
    """Everything the stack says about one robot's reactions and scripts, as it comes."""

    def __init__(self, bus: Bus, robot: str) -> None:
        self.lock = threading.Lock()
        self.reactions: list[tuple[ReactiveAction, Received]] = []
        self.events: list[tuple[ReactiveEvent, Received]] = []
        self.script_events: list[Event] = []
        bus.subscribe(bus.keys.reactive(robot), ReactiveAction, self._add(self.reactions))
        bus.subscribe(bus.keys.reactive_event(robot), ReactiveEvent, self._add(self.events))
        bus.subscribe(bus.keys.event(robot), Event, lambda e, _: self.script_events.append(e))

    def _add(self, into: list[Any]) -> Any:
        def add(msg: Any, received: Received) -> None:
            with self.lock:
                into.append((msg, received))

        return add

    def statuses(self, rule: str | None = None) -> list[tuple[str, str]]:
        with self.lock:
            return [(e.rule, e.status) for e, _ in self.events if rule in (None, e.rule)]

    def of(self, status: str, rule: str | None = None) -> list[ReactiveEvent]:
        with self.lock:
            return [e for e, _ in self.events if e.status == status and rule in (None, e.rule)]

    def script_status(self, script_id: str) -> list[str]:
        return [
            e.status for e in self.script_events if isinstance(e, ScriptEvent) and e.script_id == script_id
        ]


def head_script(ms: int, robot: str = "misty") -> ActionScript:
    return ActionScript(
        origin=ORIGIN,
        intent_id="i-react",
        robot=robot,
        intent="instruct",
        description="a look held for a while",
        actionList=(
            Action("LookInDirection", ("left",)),
            Action("Pause", (ms,)),
            Action("SetEyes", ("happy",)),
        ),
    )


def test_percepts_become_reactions_that_live_beside_a_script_and_stop_with_a_cancel(
    router: RouterProcess,
) -> None:
    config = router.client_config("t-reactive", instance="pytest")
    with (
        run_service(
            "services.simrobot", "--robot", "misty", config=replace(config, instance="r1"), ready="simrobot"
        ),
        run_service(
            "services.reactive", "--robot", "misty", config=replace(config, instance="x1"), ready="reactive"
        ) as reactive,
        Bus("test", config) as bus,
        Perception("tangram", replace(config, instance="p1"), service="perception") as perception,
    ):
        watch = Watch(bus, "misty")
        wait_subscribed(bus)
        with pytest.raises(PerceptionError, match="looking cannot be 'sideways'"):
            perception.perceive(looking="sideways")

        # on an idle robot: a look where the user looks, sent in the percept's trace, run at once
        sent = perception.perceive(looking="lowerLeft")
        assert wait_until(lambda: ("follow-gaze", "completed") in watch.statuses("follow-gaze")), (
            reactive.output()
        )
        (action, received), *_ = watch.reactions
        assert action.trigger == sent.id and action.actionList == (Action("LookInDirection", ("lowerLeft",)),)
        assert watch.of("started", "follow-gaze")[0].parts == ("head",)

        # a script that holds the head: the next look is held, and runs once the script has finished
        planned = head_script(1500)
        bus.publish(bus.keys.script("misty"), planned)
        assert wait_until(lambda: "started" in watch.script_status(planned.id))
        time.sleep(0.3)  # the script's look has gone out; the head stays the script's through its Pause
        perception.perceive(looking="robot", face=(20.0, 0.0))
        assert wait_until(lambda: watch.of("held", "meet-gaze"))
        (held,) = watch.of("held", "meet-gaze")
        assert held.reason == f"part busy: head ({planned.id}) used by a script"
        assert wait_until(lambda: watch.of("completed", "meet-gaze"), timeout=10)
        finished = next(
            e for e in watch.script_events if isinstance(e, ScriptEvent) and e.status == "finished"
        )
        (started,) = watch.of("started", "meet-gaze")
        assert started.time >= finished.time  # after the script, not during it
        assert [a for a, _ in watch.reactions if a.rule == "meet-gaze"][0].actionList == (
            Action("LookInDirection", ("left",)),  # toward the face, 20° to the robot's left
        )

        # a cancel of everything stops the reaction that runs, and the robot stays still a while
        perception.perceive(speaking=True)
        assert wait_until(lambda: watch.of("started", "nod-along"), timeout=10)
        cancel = Cancel(origin=ORIGIN, robot="misty")
        bus.publish(bus.keys.cancel("misty"), cancel)
        assert wait_until(lambda: watch.of("cancelled", "nod-along") or watch.of("completed", "nod-along"))
        if watch.of("cancelled", "nod-along"):
            assert watch.of("cancelled", "nod-along")[0].by == cancel.id
        perception.perceive(looking="down")
        assert wait_until(
            lambda: [e for e in watch.of("dropped", "follow-gaze") if "quiet after cancel" in e.reason]
        )

        # every reaction the bridge took ended exactly once
        with watch.lock:
            ids = {e.action_id for e, _ in watch.events}
            ends = [e.action_id for e, _ in watch.events if e.status in FINAL]
        assert wait_until(
            lambda: len({e.action_id for e, _ in watch.events if e.status in FINAL}) >= len(ids)
        )
        assert len(ends) == len(set(ends))


def quick_idle_rules(folder: Path) -> Path:
    """The shipped rules with the idle spells four times shorter (motion after 1 s, a blink after 0.5 s):
    the same rules, so that the quiet spells they wait for come in seconds, not tens of seconds."""
    text = RULES_FILE.read_text(encoding="utf-8")
    for shipped, quick in (("after-s = 4.0", "after-s = 1.0"), ("after-s = 2.0", "after-s = 0.5")):
        assert text.count(shipped) == 1, f"{RULES_FILE} changed: {shipped!r}"
        text = text.replace(shipped, quick)
    quick_rules = folder / "rules.toml"
    quick_rules.write_text(text, encoding="utf-8")
    return quick_rules


def test_the_simulated_user_alone_makes_the_robot_follow_gaze_backchannel_move_and_blink_when_idle(
    router: RouterProcess, tmp_path: Path
) -> None:
    config = router.client_config("t-reactive-sim", instance="pytest")
    rules = str(quick_idle_rules(tmp_path))
    with (
        run_service(
            "services.simrobot", "--robot", "nao", config=replace(config, instance="r1"), ready="simrobot"
        ),
        run_service(
            "services.reactive",
            *("--robot", "nao", "--rules", rules),
            config=replace(config, instance="x1"),
            ready="reactive",
        ),
        Bus("test", config) as bus,
    ):
        watch = Watch(bus, "nao")
        wait_subscribed(bus)
        args = ("--seed", "7", "--rate", "10", "--no-warm-up")  # a seed whose user talks and looks soon
        with run_service("services.perception", *args, config=replace(config, instance="p1")) as perception:
            behaviours = lambda: {e.behaviour for e in watch.of("completed")}  # noqa: E731
            wanted = {"gaze-following", "backchannel", "idle-motion", "blink"}
            assert wait_until(lambda: wanted <= behaviours(), timeout=40), (behaviours(), perception.output())
        # a percept is named as the trigger of every reaction but the timed ones (a quiet spell, speech
        # going on), which the clock fires
        timed = {r.name for r in load_rules(RULES_FILE).rules if r.on in ("idle", "speaking")}
        assert timed == {"idle-motion", "idle-blink", "nod-along"}
        assert all(a.trigger for a, _ in watch.reactions if a.rule not in timed)
        assert {a.actionList for a, _ in watch.reactions if a.behaviour == "blink"} == {
            (Action("Blink", ()),)
        }


# ---- the same rule on every robot ---------------------------------------------------------------------
@pytest.mark.parametrize("entry", registry.robots(), ids=registry.names())
def test_on_every_robot_a_script_takes_the_head_from_a_reaction_on_time_and_the_held_one_runs_after(
    entry: RobotEntry,
) -> None:
    scale, pause_ms, lead = (
        0.2,
        2500,
        0.1,
    )  # the simulated robot's time scale; the nod's pause; the script's lag
    nod = (
        Action("LookInDirection", ("down",)),
        Action("Pause", (pause_ms,)),
        Action("LookInDirection", ("center",)),
    )

    def reaction(*actions: Action, when_busy: str = "drop") -> ReactiveAction:
        return ReactiveAction(
            origin=ORIGIN,
            robot=entry.name,
            rule="r" if when_busy == "drop" else "h",
            behaviour="test",
            actionList=actions,
            when_busy=when_busy,  # type: ignore[arg-type]
            hold_ms=5000,
        )

    first, held = reaction(*nod), reaction(Action("LookInDirection", ("right",)), when_busy="hold")
    planned = head_script(300, entry.name)

    async def body() -> tuple[list[tuple[float, Any]], float]:
        log: list[tuple[float, Any]] = []
        loop = asyncio.get_running_loop()
        async with AsyncExitStack() as stack:
            driver = await registry.simulated(entry).open(stack, scale, None, lambda _: None)
            arbiter = Arbiter(
                driver, robot=entry.name, origin=ORIGIN, emit=lambda e: log.append((loop.time(), e))
            )
            runner = ScriptRunner(
                driver,
                robot=entry.name,
                origin=ORIGIN,
                emit=lambda e: log.append((loop.time(), e)),
                parts=arbiter,
            )
            worker = asyncio.create_task(runner.run())
            arbiter.submit(first)
            await asyncio.sleep(lead)
            submitted = loop.time()
            runner.submit(planned)
            await asyncio.sleep(0.1)
            arbiter.submit(held)
            ok = await asyncio.wait_for(_until(lambda: any(_is(e, held, "completed") for _, e in log)), 15)
            assert ok
            await runner.close()
            await worker
        return log, submitted

    log, submitted = asyncio.run(body())
    events = [e for _, e in log]
    assert [e.status for e in events if isinstance(e, ReactiveEvent) and e.action_id == first.id] == [
        "started",
        "preempted",
    ]
    look = next(t for t, e in log if isinstance(e, ActionEvent) and e.index == 0 and e.status == "started")
    # on time: the script's first look went out before the nod's pause would have run out, so it took the
    # head from the reaction (preempted above), it did not wait for it (how soon, in milliseconds, is
    # benchmarks/reactive.py's measure)
    pause_left = pause_ms / 1000 * scale - lead
    assert look - submitted < pause_left / 2, (
        f"the script's first look went out {1000 * (look - submitted):.1f} ms after it was submitted"
    )
    finished = next(t for t, e in log if isinstance(e, ScriptEvent) and e.status == "finished")
    held_started = next(t for t, e in log if _is(e, held, "started"))
    assert [e.status for e in events if isinstance(e, ReactiveEvent) and e.action_id == held.id] == [
        "held",
        "started",
        "completed",
    ]
    assert held_started >= finished


def _is(event: object, action: ReactiveAction, status: str) -> bool:
    return isinstance(event, ReactiveEvent) and event.action_id == action.id and event.status == status


async def _until(check: Any) -> bool:
    while not check():
        await asyncio.sleep(0.01)
    return True

"""The Misty bridge against the simulated Misty over real sockets: mapping, stops, faults, limits, the service."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import subprocess
import sys
import time
import tracemalloc
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from typing import Any

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.misty_bridge.client import MISTY_LIMITS, MistyClient, MistyError, Retry
from services.misty_bridge.driver import MistyDriver
from services.misty_bridge.mapping import EYES, LOOK, POINT, TILT, Timing
from services.misty_bridge.simulator import server
from services.misty_bridge.simulator.server import MistySim
from shared import ontology as onto
from shared.backoff import Backoff
from shared.bus import Bus, RawSample
from shared.messages import (
    Action,
    ActionEvent,
    ActionScript,
    Cancel,
    Capabilities,
    Error,
    Event,
    Origin,
    ScriptEvent,
)
from shared.robot_limits import Limits, Range
from shared.script_runner import DRIVER_GRACE, Interrupted, ScriptRunner
from shared.testing import ROOT, run_service, start_router, wait_subscribed, wait_until, wait_until_async

ORIGIN = Origin(service="test", instance="t")
FAST = Timing(look=0.1, tilt=0.1, point=0.1)  # Misty's shortest Duration (see MISTY_LIMITS)
ONTOLOGY = onto.load()


def values(vocabulary: str) -> list[str]:
    return [str(v.value) for v in ONTOLOGY.symbols(vocabulary).values()]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def script(*actions: Action, priority: int = 0, id: str = "s1") -> ActionScript:
    return ActionScript(
        id=id,
        origin=ORIGIN,
        intent_id="i1",
        robot="misty",
        priority=priority,
        intent="instruct",
        description="test",
        actionList=actions,
    )


@dataclass
class Rig:
    """A simulated Misty on a free port, and a runner driving it through the real client."""

    sim: MistySim
    url: str
    client: MistyClient
    runner: ScriptRunner
    events: list[Event] = field(default_factory=list)

    async def calls(self, since: int = 0) -> list[dict[str, Any]]:
        """What the simulator recorded, read over HTTP as the console would."""
        async with httpx.AsyncClient() as http:
            return (await http.get(f"{self.url}/sim/calls", params={"since": since})).json()

    async def fault(self, **fault: Any) -> None:
        async with httpx.AsyncClient() as http:
            (await http.post(f"{self.url}/sim/faults", json=fault)).raise_for_status()

    def status(self, script_id: str) -> str | None:
        done = ("finished", "failed", "cancelled", "preempted", "interrupted")
        found = [e.status for e in self.events if isinstance(e, ScriptEvent) and e.script_id == script_id]
        return next((s for s in reversed(found) if s in done), None)

    async def until(self, check: Callable[[], object], timeout: float = 5.0) -> None:
        assert await wait_until_async(check, timeout), f"timed out; events: {self.events}"

    async def run(self, s: ActionScript, timeout: float = 5.0) -> str:
        self.runner.submit(s)
        await self.until(lambda: self.status(s.id), timeout)
        return str(self.status(s.id))

    def actions(self, script_id: str = "s1") -> list[ActionEvent]:
        return [e for e in self.events if isinstance(e, ActionEvent) and e.script_id == script_id]


@asynccontextmanager
async def misty(
    *,
    port: int = 0,
    start_sim: bool = True,
    timeout: float = 1.0,
    retry: Retry | None = None,
    limits: Limits = MISTY_LIMITS,
    chars_per_second: float = server.CHARS_PER_SECOND,
    action_timeout: float = 5,
    time_limit_grace: float = DRIVER_GRACE,
) -> AsyncIterator[Rig]:
    sim = MistySim(scale=0.05, chars_per_second=chars_per_second)
    running = await server.start(sim, port=port) if start_sim else None
    url = running.url if running else f"http://127.0.0.1:{port}"
    retry = retry or Retry(attempts=3, backoff=Backoff(first=0.02, cap=0.1))
    client = MistyClient(url, timeout=timeout, retry=retry, limits=limits)
    await client.start()
    events: list[Event] = []
    runner = ScriptRunner(
        MistyDriver(client, FAST),
        robot="misty",
        origin=ORIGIN,
        emit=events.append,
        action_timeout=action_timeout,
        time_limit_grace=time_limit_grace,
    )
    worker = asyncio.create_task(runner.run())
    if running:
        await asyncio.wait_for(client.subscribed.wait(), 3)
    try:
        yield Rig(sim, url, client, runner, events)
    finally:
        await runner.close()
        await worker
        await client.close()
        if running:
            await running.close()


def run(coro: Any) -> Any:
    return asyncio.run(coro)


# ---- every ontology action makes its documented calls --------------------------------------------------
def test_look_directions_move_the_head_as_the_table_says() -> None:
    async def body() -> None:
        async with misty() as rig:
            directions = values("look-direction")
            assert await rig.run(script(*(Action("LookInDirection", (d,)) for d in directions))) == "finished"
            calls = await rig.calls()
            assert [c["path"] for c in calls] == ["head"] * len(directions)
            for d, call in zip(directions, calls, strict=True):
                pitch, yaw = LOOK[d]
                assert call["body"] == {
                    "Units": "degrees",
                    "Pitch": pitch,
                    "Roll": 0.0,
                    "Yaw": yaw,
                    "Duration": 0.1,
                }
                assert call["status"] == 200

    run(body())


def test_the_frame_is_the_robots_own() -> None:
    # Misty's yaw is positive to its left and its roll negative to its left (the reference's ranges).
    assert LOOK["left"][1] > 0 and LOOK["upperLeft"][1] > 0 and LOOK["right"][1] < 0
    assert TILT["left", "small"] < 0 < TILT["right", "small"]


def test_tilts_roll_the_head_and_keep_the_gaze() -> None:
    async def body() -> None:
        async with misty() as rig:
            tilts = [
                Action("TiltHead", (side, amount))
                for side in ("left", "right")
                for amount in ("small", "large")
            ]
            assert await rig.run(script(Action("LookInDirection", ("lowerRight",)), *tilts)) == "finished"
            calls = (await rig.calls())[1:]
            for tilt, call in zip(tilts, calls, strict=True):
                assert call["path"] == "head" and call["status"] == 200
                assert call["body"]["Roll"] == TILT[tilt.args]  # type: ignore[index]
                assert (call["body"]["Pitch"], call["body"]["Yaw"]) == LOOK["lowerRight"]

    run(body())


def test_pointing_moves_the_named_arms_and_keeps_the_other() -> None:
    async def body() -> None:
        async with misty() as rig:
            actions = [
                Action("PointAt", (d, arm))
                for d in values("point-direction")
                for arm in ("left", "right", "both")
            ]
            assert await rig.run(script(*actions), timeout=20) == "finished"
            calls = await rig.calls()
            assert len(calls) == len(actions)
            left = right = 90.0
            for action, call in zip(actions, calls, strict=True):
                direction, arm = action.args
                left = POINT[direction] if arm in ("left", "both") else left  # type: ignore[index]
                right = POINT[direction] if arm in ("right", "both") else right  # type: ignore[index]
                assert call["path"] == "arms/set" and call["status"] == 200
                assert call["body"] == {
                    "Units": "degrees",
                    "Duration": 0.1,
                    "LeftArmPosition": left,
                    "RightArmPosition": right,
                }

    run(body())


def test_each_emotion_shows_its_eye_image() -> None:
    async def body() -> None:
        async with misty() as rig:
            emotions = values("emotion")
            assert await rig.run(script(*(Action("SetEyes", (e,)) for e in emotions))) == "finished"
            calls = await rig.calls()
            assert [(c["path"], c["body"]["FileName"], c["status"]) for c in calls] == [
                ("images/display", EYES[e], 200) for e in emotions
            ]
            assert set(EYES.values()) <= server.IMAGES

    run(body())


def test_a_blink_shows_mistys_blink_image_then_the_eyes_it_showed() -> None:
    async def body() -> None:
        async with misty() as rig:
            assert await rig.run(script(Action("Blink", ()), id="b1")) == "finished"
            assert await rig.run(script(Action("SetEyes", ("terrified",)), Action("Blink", ()), id="b2")) == (
                "finished"
            )
            calls = await rig.calls()
            assert [(c["path"], c["body"]["FileName"], c["status"]) for c in calls] == [
                ("images/display", "e_SystemBlinkStandard.jpg", 200),
                ("images/display", "e_DefaultContent.jpg", 200),
                ("images/display", "e_Terror.jpg", 200),
                ("images/display", "e_SystemBlinkLarge.jpg", 200),
                ("images/display", "e_Terror.jpg", 200),
            ]
            closed = calls[1]["t"] - calls[0]["t"]
            assert 0.15 <= closed < 0.4  # Misty's own blinks keep the eyes closed 100-200 ms
            assert rig.sim.state.image == "e_Terror.jpg"

    run(body())


def test_a_blink_stopped_half_way_opens_the_eyes_again_unless_new_eyes_were_shown() -> None:
    async def body() -> None:
        async with misty() as rig:
            driver = rig.runner.driver
            assert isinstance(driver, MistyDriver)
            blinking = asyncio.ensure_future(await driver.blink())
            blinking.cancel()  # as the arbiter stops a reaction a script preempts
            await asyncio.gather(blinking, return_exceptions=True)
            assert rig.sim.state.image == "e_SystemBlinkStandard.jpg"
            await rig.until(lambda: rig.sim.state.image == "e_DefaultContent.jpg", 1.0)  # open at its time
            blinking = asyncio.ensure_future(await driver.blink())
            await (await driver.set_eyes("love"))  # a script's eyes, while the blink has them closed
            await blinking
            calls = [c["body"]["FileName"] for c in await rig.calls()]
            assert calls[-2:] == ["e_SystemBlinkStandard.jpg", "e_Love.jpg"]  # not opened on the old eyes
            assert rig.sim.state.image == "e_Love.jpg"

    run(body())


def test_speech_completes_on_its_tts_event_and_queues_behind_speech() -> None:
    async def body() -> None:
        async with misty() as rig:
            first, second = "Could you spin the small blue triangle?", "Great."
            start = time.monotonic()
            s = script(
                Action("SayText", (first,)),
                Action("SayText", (second,)),
                Action("LookInDirection", ("down",)),
            )
            assert await rig.run(s) == "finished"
            took = time.monotonic() - start
            calls = await rig.calls()
            paths = [c["path"] for c in calls]  # speech and head go out side by side, either first
            assert sorted(paths[:2]) == ["head", "tts/speak"] and paths[2] == "tts/speak"
            speak = [c for c in calls if c["path"] == "tts/speak"]
            assert speak[0]["body"]["Text"] == first and speak[0]["body"]["Flush"] is False
            assert speak[0]["body"]["UtteranceId"] != speak[1]["body"]["UtteranceId"]
            spoken = len(first) / server.CHARS_PER_SECOND / 20
            assert speak[1]["t"] >= speak[0]["t"] + spoken * 0.9  # the second waited for the first
            assert took >= (len(first) + len(second)) / server.CHARS_PER_SECOND / 20
            kinds = [(e.index, e.status) for e in rig.actions()]
            assert kinds.index((0, "completed")) < kinds.index((1, "started"))

    run(body())


def test_the_capabilities_cover_the_ontology() -> None:
    async def body() -> None:
        async with misty() as rig:
            caps = rig.runner.capabilities()
            assert set(caps.actions) == {a.name for a in ONTOLOGY.actions} and caps.substitutes == {}

    run(body())


# ---- preemption and cancel stop speech and motion ------------------------------------------------------
def test_preemption_stops_speech_and_motion_first() -> None:
    async def body() -> None:
        async with misty() as rig:
            long = "This is a rather long sentence that keeps Misty talking for a while, on purpose."
            rig.runner.submit(
                script(Action("SayText", (long,)), Action("PointAt", ("upwards", "both")), id="low")
            )
            await rig.until(lambda: len(rig.sim.calls) >= 2)
            assert await rig.run(script(Action("SayText", ("Stop!",)), priority=80, id="high")) == "finished"
            assert rig.status("low") == "preempted"
            paths = [c["path"] for c in await rig.calls()]
            assert sorted(paths[:2]) == ["arms/set", "tts/speak"]  # side by side, either first
            assert paths[2:] == ["tts/stop", "halt", "tts/speak"]
            # the interrupted utterance reported Interrupted; nothing of it completed
            assert not [e for e in rig.actions("low") if e.status == "completed"]

    run(body())


def test_cancel_stops_speech_and_motion_now() -> None:
    async def body() -> None:
        async with misty() as rig:
            long = "Another long sentence, long enough to be cancelled in the middle of it, surely."
            rig.runner.submit(script(Action("SayText", (long,)), Action("LookInDirection", ("left",))))
            await rig.until(lambda: rig.sim.speech.current is not None)
            rig.runner.cancel(Cancel(origin=ORIGIN, robot="misty", script_id="s1"))
            await rig.until(lambda: rig.status("s1"))
            assert rig.status("s1") == "cancelled"
            assert [c["path"] for c in await rig.calls()][-2:] == ["tts/stop", "halt"]
            assert rig.sim.speech.current is None

    run(body())


# ---- faults --------------------------------------------------------------------------------------------
def test_http_500_fails_the_action_naming_it_and_the_script_goes_on() -> None:
    async def body() -> None:
        async with misty() as rig:
            await rig.fault(path="head", status=500)
            s = script(Action("LookInDirection", ("left",)), Action("SetEyes", ("happy",)))
            assert await rig.run(s) == "failed"
            by_status = {e.status: e for e in rig.actions()}
            assert by_status["failed"].error == "POST head: HTTP 500 (simulated fault: HTTP 500)"
            assert [e.index for e in rig.actions() if e.status == "completed"] == [1]
            assert await rig.run(script(Action("LookInDirection", ("left",)), id="s2")) == "finished"

    run(body())


def test_bad_arguments_come_back_as_misty_errors() -> None:
    async def body() -> None:
        async with misty() as rig:
            with pytest.raises(
                MistyError, match=r"POST head: HTTP 400 \(give exactly one of Velocity or Duration\)"
            ):
                await rig.client.call("head", {"Pitch": 0, "Velocity": 10, "Duration": 1})
            with pytest.raises(MistyError, match=r"HTTP 400 \(Pitch 99 degrees is out of range"):
                await rig.client.call("head", {"Pitch": 99, "Duration": 1})
            with pytest.raises(MistyError, match="unknown argument"):
                await rig.client.call("led", {"red": 1, "green": 2, "blue": 3, "white": 4})
            with pytest.raises(MistyError, match="HTTP 404"):
                await rig.client.call("dance")

    run(body())


def test_a_call_whose_answer_is_lost_is_never_sent_again_motion_or_speech() -> None:
    async def body() -> None:
        async with misty(timeout=0.2) as rig:
            await rig.fault(path="head", status=0, delay=0.5)
            assert await rig.run(script(Action("LookInDirection", ("up",)))) == "failed"
            error = [e.error for e in rig.actions() if e.status == "failed"][0]
            assert error.startswith("POST head: ") and "not sent again: it may have run" in error
            await rig.fault(path="tts/speak", status=0, delay=0.5)
            assert await rig.run(script(Action("SayText", ("Hello",)), id="s2")) == "failed"
            error = [e.error for e in rig.actions("s2") if e.status == "failed"][0]
            assert "tts/speak" in error and "not sent again" in error
            await asyncio.sleep(0.6)  # the slow calls have run by now
            paths = [c["path"] for c in await rig.calls()]
            assert paths.count("head") == 1 and paths.count("tts/speak") == 1

    run(body())


def test_a_frozen_misty_runs_each_motion_once_and_never_speaks_late() -> None:
    """Misty hangs (0.6 s here, 5 s as observed) while a script is sent: before, ``head`` and
    ``arms/set`` were sent again and ran twice, and the timed-out speech was spoken on resume."""

    async def body() -> None:
        async with misty(timeout=0.2) as rig:
            endings: list[tuple[str, bool]] = []
            complete = rig.sim.complete

            def record(utterance: server.Utterance, *, interrupted: bool) -> None:
                endings.append((utterance.text, interrupted))
                complete(utterance, interrupted=interrupted)

            rig.sim.complete = record  # type: ignore[method-assign]
            async with httpx.AsyncClient() as http:
                await http.post(f"{rig.url}/sim/freeze", json={"seconds": 0.6})
            s = script(
                Action("LookInDirection", ("left",)),
                Action("PointAt", ("up", "both")),
                Action("SayText", ("Hello there",)),
            )
            assert await rig.run(s) == "failed"
            errors = [e.error for e in rig.actions() if e.status == "failed"]
            assert len(errors) == 3 and all("not sent again: it may have run" in e for e in errors)
            await rig.until(lambda: len(rig.sim.calls) >= 4, timeout=3)  # the robot is back
            await asyncio.sleep(0.1)
            paths = [c["path"] for c in await rig.calls()]
            assert sorted(p for p in paths if p != "tts/stop") == ["arms/set", "head", "tts/speak"]
            # the speech the bridge reported failed is stopped as soon as Misty takes it: never heard whole
            assert paths.index("tts/stop") > paths.index("tts/speak")
            assert endings == [("Hello there", True)]
            assert rig.sim.speech.current is None

    run(body())


def test_speech_stopped_on_misty_by_someone_else_is_interrupted() -> None:
    async def body() -> None:
        async with misty(chars_per_second=1) as rig:  # 4 s of speech here: still playing when stopped
            long = "A sentence long enough to be stopped from Misty's own app while she says it."
            rig.runner.submit(script(Action("SayText", (long,)), Action("SetEyes", ("happy",))))
            await rig.until(lambda: rig.sim.speech.current is not None)
            async with httpx.AsyncClient() as http:
                await http.post(f"{rig.url}/sim/speech/abort")
            await rig.until(lambda: rig.status("s1"))
            assert rig.status("s1") == "interrupted"
            said = [e for e in rig.actions() if e.index == 0]
            assert [e.status for e in said] == ["started", "interrupted"]
            assert said[-1].reason == "speech stopped on Misty before its end"
            assert "tts/stop" not in [c["path"] for c in await rig.calls()]  # the bridge stopped nothing

    run(body())


def test_misty_reporting_an_aborted_utterance_with_an_error_flag_is_interrupted() -> None:
    """What was observed: the completion of a stopped utterance carried ``Error: true`` beside its
    stop flag, and the bridge reported ``failed`` ("TextToSpeechComplete: True")."""

    async def body() -> None:
        async with misty() as rig:
            done = await rig.client.speak("Hello", utterance_id="u1")
            rig.client._deliver(
                {
                    "eventName": rig.client.event_name,
                    "message": {"UtteranceId": "u1", "Error": True, "Aborted": True},
                }
            )
            with pytest.raises(Interrupted):
                await done

    run(body())


def test_speech_longer_than_the_fixed_timeout_completes() -> None:
    """Before, one bound for every action (60 s; 0.2 s here): longer speech was reported failed while
    Misty went on talking. Its bound is now its length at Misty's rate."""

    async def body() -> None:
        async with misty(action_timeout=0.2) as rig:
            text = (
                "A sentence that takes Misty longer to say than the old fixed bound allowed."  # 0.25 s here
            )
            assert await rig.run(script(Action("SayText", (text,)))) == "finished"

    run(body())


def test_overdue_speech_is_stopped_on_misty() -> None:
    async def body() -> None:
        # "Hi there" lasts 40 s here: its event does not come within its limit (1 s) and the grace
        async with misty(chars_per_second=0.01, time_limit_grace=1.0) as rig:
            assert await rig.run(script(Action("SayText", ("Hi there",))), timeout=10) == "failed"
            error = [e.error for e in rig.actions() if e.status == "failed"][0]
            assert error == "SayText: no completion reported within 2 s; stopped"
            assert [c["path"] for c in await rig.calls()] == ["tts/speak", "tts/stop"]
            assert rig.sim.speech.current is None

    run(body())


def test_busy_robot_503_is_retried() -> None:
    async def body() -> None:
        async with misty() as rig:
            await rig.fault(path="images/display", status=503, times=2)
            assert await rig.run(script(Action("SetEyes", ("love",)))) == "finished"
            assert [c["status"] for c in await rig.calls()] == [503, 503, 200]

    run(body())


def test_an_unreachable_robot_fails_the_script_up_front_then_the_bridge_recovers() -> None:
    async def body() -> None:
        port = free_port()
        async with misty(port=port, start_sim=False) as rig:
            s = script(Action("LookInDirection", ("left",)), Action("SayText", ("Hello?",)))
            assert await rig.run(s) == "failed"
            final = [e for e in rig.events if isinstance(e, ScriptEvent)][-1]
            assert final.error.startswith("not started: no event stream at ws://127.0.0.1:")
            assert not rig.actions()  # nothing was sent, so nothing ran half
            with pytest.raises(MistyError, match=r"POST head: Misty unreachable at .* after 3 tries"):
                await rig.client.call("head", {"Pitch": 0, "Duration": 1})
            # the robot comes up: the same bridge carries on
            running = await server.start(rig.sim, port=port)
            try:
                await asyncio.wait_for(rig.client.subscribed.wait(), 3)
                assert await rig.run(script(*s.actionList, id="s2")) == "finished"
            finally:
                await running.close()

    run(body())


def test_a_behaviour_sent_as_misty_comes_back_waits_for_its_event_stream() -> None:
    """Misty restarted: HTTP answers at once, the event stream comes back only after its backoff. The
    behaviour sent at that moment ran half (its LookInDirection, not its SayText)."""

    async def body() -> None:
        port = free_port()
        running = await server.start(MistySim(scale=0.05), port=port)
        async with misty(port=port, start_sim=False, retry=Retry(attempts=3)) as rig:  # the default backoff
            await asyncio.wait_for(rig.client.subscribed.wait(), 3)
            await running.close()  # the robot goes away for a while: the stream's backoff grows
            await rig.until(lambda: not rig.client.subscribed.is_set())
            await asyncio.sleep(3.5)
            running = await server.start(rig.sim, port=port)
            try:
                loop = asyncio.get_running_loop()
                back = loop.time()
                s = script(Action("LookInDirection", ("left",)), Action("SayText", ("Hello again.",)))
                assert await rig.run(s) == "finished"
                assert rig.client.subscribed.is_set()
                assert loop.time() - back < 1.5  # within the stream's 1 s cap, not its old 5 s
            finally:
                await running.close()

    run(body())


def test_a_dropped_event_stream_fails_the_speech_and_reconnects() -> None:
    async def body() -> None:
        async with misty() as rig:
            # ~1 s of speech at the rig's speed: still spoken when the drop comes, even on a busy machine
            long = " ".join(["A sentence that is still being spoken when the event stream drops away."] * 4)
            rig.runner.submit(script(Action("SayText", (long,))))
            await rig.until(lambda: rig.sim.speech.current is not None)
            async with httpx.AsyncClient() as http:
                await http.post(f"{rig.url}/sim/disconnect")
            await rig.until(lambda: rig.status("s1"))
            assert "event stream dropped" in [e.error for e in rig.actions() if e.status == "failed"][0]
            await asyncio.wait_for(rig.client.subscribed.wait(), 3)
            assert await rig.run(script(Action("SayText", ("Back.",)), id="s2")) == "finished"

    run(body())


def test_the_simulator_keeps_the_latest_calls_and_their_sequence_numbers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(server, "MAX_CALLS", 3)

    async def body() -> None:
        async with misty() as rig:
            for value in range(5):
                await rig.client.set_led(value, 0, 0)
            assert [(c["seq"], c["body"]["red"]) for c in await rig.calls()] == [(2, 2), (3, 3), (4, 4)]
            assert [c["seq"] for c in await rig.calls(since=4)] == [4]

    run(body())


def test_the_simulators_call_record_at_its_bound_holds_under_a_mebibyte() -> None:
    # The record is bounded so that a simulator serving a soak stays flat: at the soak's pace its bound
    # must be reached early and small (10,000 calls held 6.8 MiB and took 40 minutes to fill).
    bodies = [
        '{"Text": "Let us put the big triangle on the left, like this.", "Flush": false, "UtteranceId": "%032d"}',
        '{"Pitch": -10.0, "Roll": 0.0, "Yaw": 25.0, "Velocity": 80, "Units": "degrees"}',
    ]
    tracemalloc.start()
    try:
        sim = MistySim()
        before, _ = tracemalloc.get_traced_memory()
        for n in range(server.MAX_CALLS + 100):
            sim.calls.append(
                server.Call(
                    n,
                    n * 0.1,
                    "POST",
                    "tts/speak",
                    json.loads(bodies[n % 2] % n if n % 2 == 0 else bodies[1]),
                )
            )
        held, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(sim.calls) == server.MAX_CALLS
    assert held - before < 2**20, f"{(held - before) / 2**20:.1f} MiB"


# ---- nothing out of range ever reaches the robot ---------------------------------------------------------
# Robot text: no control or bidi characters (an Action refuses them, shared/input_limits.py).
_robot_text = st.characters(blacklist_categories=("Cc", "Cf", "Cs"))


def _arg(spec: str) -> st.SearchStrategy[Any]:
    if spec == "text":
        return st.text(_robot_text, min_size=1, max_size=30).filter(str.strip)
    return st.sampled_from(values(spec))


ACTION_ARGS = {
    "SayText": ["text"],
    "PointAt": ["point-direction", "arm"],
    "LookInDirection": ["look-direction"],
    "SetEyes": ["emotion"],
    "TiltHead": ["tilt-side", "tilt-amount"],
    "Blink": [],
}
valid_action = st.one_of(
    *(
        st.tuples(*(_arg(a) for a in args)).map(lambda t, n=name: Action(n, t))
        for name, args in ACTION_ARGS.items()
    ),
    st.integers(0, 30).map(lambda ms: Action("Pause", (ms,))),
)
junk_action = st.builds(
    Action,
    st.sampled_from([*ACTION_ARGS, "Pause", "Dance"]),
    st.lists(st.one_of(st.integers(-(10**6), 10**6), st.text(_robot_text, max_size=10)), max_size=3).map(
        tuple
    ),
)


NARROW = Limits(
    {
        **MISTY_LIMITS.ranges,
        "head.pitch": Range(-5, 5),
        "head.roll": Range(-10, 10),
        "head.yaw": Range(-10, 10),
        "arm.position": Range(-10, 50),
    }
)
"""Calibrated limits narrower than the mapping's values, so generated scripts do get clamped."""

LIMITED = {  # (path, argument) → the limit it must respect
    **{("head", axis): f"head.{axis.lower()}" for axis in ("Pitch", "Roll", "Yaw")},
    ("head", "Duration"): "head.duration",
    ("head", "Velocity"): "velocity",
    ("arms/set", "LeftArmPosition"): "arm.position",
    ("arms/set", "RightArmPosition"): "arm.position",
    ("arms/set", "Duration"): "arm.duration",
    ("arms", "Position"): "arm.position",
    ("arms", "Velocity"): "velocity",
    **{("led", c): "led" for c in ("red", "green", "blue")},
    ("images/display", "Alpha"): "display.alpha",
}


def _in_range(call: dict[str, Any], limits: Limits = MISTY_LIMITS) -> bool:
    """Whether every numeric argument of ``call`` lies within ``limits`` (and none goes unchecked)."""
    for name, value in call["body"].items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        limit = LIMITED.get((call["path"], name))
        if limit is None or value not in limits[limit]:
            return False
    return True


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actions=st.lists(st.one_of(valid_action, junk_action), min_size=1, max_size=6))
def test_no_generated_script_sends_an_out_of_range_command(actions: list[Action]) -> None:
    async def body() -> None:
        async with misty(limits=NARROW) as rig:
            await rig.run(script(*actions), timeout=10)
            calls = await rig.calls()
            assert all(c["status"] == 200 for c in calls), calls
            assert all(_in_range(c, NARROW) for c in calls), calls

    run(body())


finite = st.floats(allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=40, deadline=None)
@given(
    pitch=finite,
    roll=finite,
    yaw=finite,
    duration=finite,
    left=finite,
    right=finite,
    led=st.integers(-999, 999),
)
def test_the_client_clamps_whatever_it_is_asked(
    pitch: float, roll: float, yaw: float, duration: float, left: float, right: float, led: int
) -> None:
    async def body() -> None:
        async with misty() as rig:
            await rig.client.move_head(pitch=pitch, roll=roll, yaw=yaw, duration=duration)
            await rig.client.move_head(pitch=pitch, velocity=duration)
            await rig.client.move_arms(left=left, right=right, duration=duration)
            await rig.client.move_arm("left", left, velocity=roll)
            await rig.client.set_led(led, -led, led)
            await rig.client.display_image("e_Joy.jpg", alpha=pitch)
            calls = await rig.calls()
            assert all(c["status"] == 200 for c in calls), calls
            assert all(_in_range(c) for c in calls)

    run(body())


def test_limits_cover_every_axis_within_misty_ranges() -> None:
    for axis, (lo, hi) in server.HEAD.items():
        assert lo <= MISTY_LIMITS[f"head.{axis}"].low <= MISTY_LIMITS[f"head.{axis}"].high <= hi
    assert (
        server.ARM[0] <= MISTY_LIMITS["arm.position"].low
        and MISTY_LIMITS["arm.position"].high <= server.ARM[1]
    )
    assert all(not math.isinf(r.high) for r in MISTY_LIMITS.ranges.values())


# ---- the service: bus, HTTP endpoint, separate processes ---------------------------------------------------
def test_the_bridge_serves_the_bus_and_http_against_a_simulator_process() -> None:
    sim_port, http_port = free_port(), free_port()
    sim = subprocess.Popen(
        [sys.executable, "-m", "services.misty_bridge.simulator", "--port", str(sim_port), "--scale", "0.05"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        assert sim.stdout is not None and "simulated Misty" in sim.stdout.readline().decode()
        with start_router(in_process=True) as router:
            config = router.client_config("misty-test")
            args = ["--misty", f"http://127.0.0.1:{sim_port}", "--http", f"127.0.0.1:{http_port}"]
            args += ["--motion-scale", "0.1"]
            with (
                run_service("services.misty_bridge", *args, config=config, ready="misty-bridge") as bridge,
                Bus("test", config) as bus,
            ):
                _exercise_bridge(bus, sim_port, http_port, bridge.output)
    finally:
        sim.terminate()
        sim.wait(5)


def _exercise_bridge(bus: Bus, sim_port: int, http_port: int, output: Callable[[], str]) -> None:
    events: list[Event] = []
    errors: list[Error] = []
    bus.subscribe(bus.keys.event("misty"), ActionEvent | ScriptEvent, lambda e, _r: events.append(e))  # type: ignore[arg-type]
    bus.subscribe(bus.keys.error("misty-bridge"), Error, lambda e, _r: errors.append(e))

    def finished(script_id: str) -> str | None:
        done = [e.status for e in events if isinstance(e, ScriptEvent) and e.script_id == script_id]
        return next((s for s in done if s in ("finished", "failed")), None)

    def wait(check: Callable[[], object], what: str) -> None:
        assert wait_until(check), f"no {what}; events {events}\n{output()}"

    caps = bus.query(bus.keys.capabilities("misty"), None, Capabilities)
    assert caps and isinstance(caps[0], Capabilities) and "SayText" in caps[0].actions

    wait_subscribed(bus)  # the event subscription, before the first script
    s = script(Action("SayText", ("Hello there",)), Action("LookInDirection", ("lowerLeft",)), id="bus1")
    bus.publish(bus.keys.script("misty"), s)
    wait(lambda: finished("bus1"), "finished script from the bus")
    assert finished("bus1") == "finished"
    assert {e.intent_id for e in events if e.script_id == "bus1"} == {"i1"}

    paper = {
        "intent": "confirm",
        "description": "from HTTP",
        "actionList": [{"name": "SetEyes", "args": ["happy"]}],
    }
    reply = httpx.post(f"http://127.0.0.1:{http_port}/script", json=paper, timeout=5)
    assert reply.status_code == 202, reply.text
    script_id = reply.json()["script_id"]
    wait(lambda: finished(script_id), "finished script from HTTP")
    assert httpx.post(f"http://127.0.0.1:{http_port}/script", content=b'{"intent": 1}').status_code == 400
    assert httpx.get(f"http://127.0.0.1:{http_port}/capabilities").json()["robot"] == "misty"

    bus.publish_raw(bus.keys.script("misty"), RawSample(b'{"not": "a script"}'))
    wait(lambda: errors, "error for a malformed script")
    assert errors[0].error == "malformed"

    calls = httpx.get(f"http://127.0.0.1:{sim_port}/sim/calls").json()
    paths = [c["path"] for c in calls]  # the bus script's speech and head move go out side by side
    assert sorted(paths[:2]) == ["head", "tts/speak"] and paths[2] == "images/display"
    assert calls[2]["body"] == {"FileName": "e_Admiration.jpg", "Alpha": 1}

"""The NAO bridge against the simulated NAO over real qi sockets: mapping, limits, speech, stops, lost sessions."""

from __future__ import annotations

import asyncio
import math
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import tracemalloc
from collections.abc import AsyncIterator, Callable, Iterator
from concurrent.futures import Future
from contextlib import asynccontextmanager, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest
import qi
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.nao_bridge import mapping
from services.nao_bridge.client import NaoCallError, NaoClient, NaoUnavailable, Posted
from services.nao_bridge.driver import NaoDriver, prepare
from services.nao_bridge.joints import DEGREES, HEAD_PITCH_DEG, LIMITS, head_pitch_range
from services.nao_bridge.simulator import base
from services.nao_bridge.simulator.server import SimulatedNao
from services.nao_bridge.simulator.speech import CHAR_S, speech_seconds
from shared import ontology as onto
from shared.backoff import Backoff
from shared.bus import Bus
from shared.messages import (
    Action,
    ActionEvent,
    ActionScript,
    Cancel,
    Capabilities,
    Event,
    Origin,
    ScriptEvent,
)
from shared.script_runner import ScriptRunner
from shared.testing import (
    WAIT_TIMEOUT,
    ServiceProcess,
    run_service,
    start_router,
    wait_subscribed,
    wait_until,
    wait_until_async,
)

ORIGIN = Origin(service="test", instance="t")
ONTOLOGY = onto.load()
SCALE = 0.2  # the simulated NAO at five times a robot's speed
FAST = Backoff(first=0.05, cap=0.2)
SAY = "Could you spin the small blue triangle to the right?"
TERMINAL = ("finished", "failed", "cancelled", "preempted")


def values(vocabulary: str) -> list[str]:
    return [str(v.value) for v in ONTOLOGY.symbols(vocabulary).values()]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def script(*actions: Action, id: str = "s1", priority: int = 0) -> ActionScript:
    return ActionScript(
        id=id,
        origin=ORIGIN,
        intent_id="i1",
        robot="nao",
        priority=priority,
        intent="instruct",
        description="test",
        actionList=actions,
    )


def every_action() -> list[Action]:
    """One of each ontology action with each value of its vocabularies (and both tilt sides)."""
    return [
        *(Action("LookInDirection", (d,)) for d in values("look-direction")),
        *(Action("PointAt", (d, arm)) for d in values("point-direction") for arm in values("arm")),
        *(Action("SetEyes", (e,)) for e in values("emotion")),
        *(Action("TiltHead", (side, "small")) for side in values("tilt-side")),
        Action("SayText", ("Hello.",)),
        Action("Pause", (10,)),
        Action("Blink", ()),
    ]


# ---- the limits the reference gives, read from it independently ----------------------------------------
ROOT = Path(__file__).resolve().parents[1]
NAO_DOC = ROOT / "docs" / "robots" / "nao.md"


def reference_limits() -> dict[str, tuple[float, float]]:
    """docs/robots/nao.md's joint table (degrees), with ``L/RX`` rows split into ``LX`` and ``RX``."""
    text = NAO_DOC.read_text().replace("−", "-")
    table = text.split("## Joint limits (degrees)", 1)[1].strip().split("\n\n", 1)[0]
    limits: dict[str, tuple[float, float]] = {}
    for name, cell in re.findall(r"^\| (\w[\w/]*) \| ([^|]+) \|$", table, re.MULTILINE):
        if name == "joint":
            continue
        numbers = [float(n) for n in re.findall(r"-?\d+(?:\.\d+)?", cell)]
        names = [f"{side}{name[3:]}" for side in "LR"] if name.startswith("L/R") else [name]
        for joint in names:
            limits[joint] = (numbers[0], numbers[1])
    return limits


def out_of_range(call: dict[str, Any] | mapping.Call) -> list[str]:
    """What is out of the reference's range in an ``angleInterpolation`` call (nothing: ``[]``)."""
    args = call.args if isinstance(call, mapping.Call) else call["args"]
    names, angles = args[0], [a[0] for a in args[1]]
    targets = dict(zip(names, angles, strict=True))
    problems = []
    for joint, angle in targets.items():
        low, high = (0.0, 1.0) if joint.endswith("Hand") else map(math.radians, DEGREES[joint])
        if joint == "HeadPitch":
            edge = head_pitch_range(targets.get("HeadYaw", 0.0))
            low, high = max(low, edge.low), min(high, edge.high)
        if not low - 1e-9 <= angle <= high + 1e-9:
            problems.append(f"{joint}={angle} not in {low}..{high}")
    return problems


def test_the_joint_table_is_the_references() -> None:
    reference = reference_limits()
    hands = {joint: reference.pop(joint) for joint in ("LHand", "RHand")}
    assert reference == DEGREES
    assert hands == {"LHand": (0.0, 1.0), "RHand": (0.0, 1.0)}
    assert {j: (r.low, r.high) for j, r in LIMITS.ranges.items() if j in DEGREES} == {
        j: (math.radians(lo), math.radians(hi)) for j, (lo, hi) in DEGREES.items()
    }


def reference_head_pitch() -> list[tuple[float, float, float]]:
    """docs/robots/nao.md's anti-collision table: (HeadYaw, HeadPitch min, max) in degrees."""
    text = NAO_DOC.read_text().replace("−", "-")
    table = text.split("| HeadYaw | HeadPitch min | HeadPitch max |", 1)[1].split("\n\n", 1)[0]
    rows = re.findall(r"^\| (-?[\d.]+) \| (-?[\d.]+) \| (-?[\d.]+) \|$", table, re.MULTILINE)
    return [(float(y), float(lo), float(hi)) for y, lo, hi in rows]


def test_the_head_pitch_limits_are_the_references_anti_collision_table() -> None:
    reference = reference_head_pitch()
    assert len(reference) == 7 and list(HEAD_PITCH_DEG) == reference
    joint_lo, joint_hi = DEGREES["HeadPitch"]
    for yaw, low, high in reference:  # at every row, on both sides: the row (within the joint's range)
        for side in (1, -1):
            got = head_pitch_range(math.radians(side * yaw))
            assert math.degrees(got.low) == pytest.approx(max(low, joint_lo))
            assert math.degrees(got.high) == pytest.approx(min(high, joint_hi))


def test_between_rows_the_head_pitch_range_is_interpolated_linearly() -> None:
    at_30 = head_pitch_range(math.radians(30))  # between 27.85 (24.18) and 43.32 (21.20)
    share = (30 - 27.85) / (43.32 - 27.85)
    assert math.degrees(at_30.high) == pytest.approx(24.18 + (21.20 - 24.18) * share)
    assert math.degrees(at_30.low) == pytest.approx(-38.50 + (-31.40 + 38.50) * share)
    # the old model (the two ends only) allowed 21.7 at 87.49; the table allows 11.46
    assert math.degrees(head_pitch_range(math.radians(87.49)).high) == pytest.approx(11.46)
    beyond = head_pitch_range(math.radians(130))
    assert math.degrees(beyond.high) == pytest.approx(18.91)


def test_every_head_command_the_mapping_makes_is_inside_the_table_unclamped() -> None:
    """Every look (and so TiltHead's substitute) at its own yaw: the mapped values, before any clamp,
    are inside NAO's anti-collision range, and the bridge sends them as they are (no clamp moved them)."""
    for direction, (yaw, pitch) in mapping.LOOK_DEG.items():
        allowed = head_pitch_range(math.radians(yaw))
        assert math.radians(DEGREES["HeadYaw"][0]) <= math.radians(yaw) <= math.radians(DEGREES["HeadYaw"][1])
        assert allowed.low <= math.radians(pitch) <= allowed.high, (direction, yaw, pitch, allowed)
        call = mapping.look(direction).call()
        assert out_of_range(call) == [], direction
        assert call.args[1] == [[math.radians(yaw)], [math.radians(pitch)]], direction
    for side in ("left", "right"):
        for amount in ("small", "large"):
            (look,) = mapping.tilt_substitute(Action("TiltHead", (side, amount)))
            assert out_of_range(mapping.look(look.args[0]).call()) == []


# ---- the mapping (pure) ---------------------------------------------------------------------------------
def test_the_frame_is_the_robots_own() -> None:
    # NAO's HeadYaw and ShoulderRoll are positive toward its left; its pitches positive downwards.
    yaw, pitch = mapping.look("left").angles
    assert yaw > 0 and pitch == 0 and mapping.look("right").angles[0] < 0
    assert mapping.look("down").angles[1] > 0 > mapping.look("up").angles[1]
    left = mapping.point("left", "left")
    right = mapping.point("right", "right")
    assert left.angles[left.names.index("LShoulderRoll")] > 0
    assert right.angles[right.names.index("RShoulderRoll")] < 0
    low = mapping.point("down", "left")
    assert low.angles[low.names.index("LShoulderPitch")] > 0


def test_every_mapped_call_is_within_the_references_limits() -> None:
    moves = [mapping.look(d) for d in values("look-direction")]
    moves += [mapping.point(d, arm) for d in values("point-direction") for arm in values("arm")]
    for move in moves:
        assert out_of_range(move.call()) == [], move
    assert all(len(mapping.point(d, "both").names) == 12 for d in values("point-direction"))


def test_speech_text_cannot_carry_naoqi_tags() -> None:
    assert mapping.say("Well \\pau=5000\\ done") == (mapping.Say("Well pau=5000 done"),)
    assert mapping.say("  ") == ()


def test_tilt_is_substituted_by_a_look_to_its_side() -> None:
    for amount in values("tilt-amount"):
        assert mapping.tilt_substitute(Action("TiltHead", ("left", amount))) == (
            Action("LookInDirection", ("lowerLeft",)),
        )
        assert mapping.tilt_substitute(Action("TiltHead", ("right", amount))) == (
            Action("LookInDirection", ("lowerRight",)),
        )


@given(
    yaw=st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6),
    pitch=st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6),
)
def test_the_head_is_clamped_whatever_it_is_asked(yaw: float, pitch: float) -> None:
    assert out_of_range(mapping.head_move(yaw, pitch, 0.5).call()) == []


# ---- rigs -----------------------------------------------------------------------------------------------
@dataclass
class Rig:
    """A runner driving a NAO through the real client; ``events`` is everything it emitted."""

    nao: SimulatedNao | None
    client: NaoClient
    runner: ScriptRunner
    events: list[Event] = field(default_factory=list)

    def status(self, script_id: str = "s1") -> str | None:
        found = [e.status for e in self.events if isinstance(e, ScriptEvent) and e.script_id == script_id]
        return next((s for s in reversed(found) if s in TERMINAL), None)

    def actions(self, script_id: str = "s1") -> list[ActionEvent]:
        return [e for e in self.events if isinstance(e, ActionEvent) and e.script_id == script_id]

    def when(self, index: int, status: str, script_id: str = "s1") -> float:
        times = [
            e.time.timestamp() for e in self.actions(script_id) if (e.index, e.status) == (index, status)
        ]
        assert times, f"no {status} for action {index}: {self.events}"
        return times[0]

    async def until(self, check: Callable[[], object], timeout: float = WAIT_TIMEOUT) -> None:
        assert await wait_until_async(check, timeout), f"timed out; events: {self.events}"

    async def run(self, s: ActionScript, timeout: float = WAIT_TIMEOUT) -> str:
        self.runner.submit(s)
        await self.until(lambda: self.status(s.id), timeout)
        return str(self.status(s.id))

    def sent(self, since: int = 0) -> list[dict[str, Any]]:
        """What the simulator received since call ``since``, except the bridge's preparation (and the
        client's subscription to the speech events it follows)."""
        assert self.nao is not None
        skip = {"wakeUp", "setAutonomousAbilityEnabled", "subscriber"}
        return [c for c in self.nao.calls()[since:] if c["method"] not in skip]


@asynccontextmanager
async def rig(url: str | None = None, *, scale: float = SCALE) -> AsyncIterator[Rig]:
    """A simulated NAO (unless ``url`` names one) and a runner driving it through the real client."""
    nao = SimulatedNao(scale=scale) if url is None else None
    client = NaoClient(url or nao.url, on_connect=prepare, backoff=FAST)  # type: ignore[union-attr]
    client.start()
    events: list[Event] = []
    runner = ScriptRunner(NaoDriver(client), robot="nao", origin=ORIGIN, emit=events.append, action_timeout=5)
    worker = asyncio.create_task(runner.run())
    if nao is not None:
        assert await asyncio.to_thread(client.wait_connected, 5.0)
    try:
        yield Rig(nao, client, runner, events)
    finally:
        await runner.close()
        await worker
        client.close()
        if nao is not None:
            nao.close()


def run(coro: Any) -> Any:
    return asyncio.run(coro)


# ---- every action makes its documented calls ------------------------------------------------------------
def test_every_ontology_action_makes_the_documented_naoqi_calls() -> None:
    async def body() -> None:
        async with rig(scale=0.02) as r:
            actions = every_action()
            assert await r.run(script(*actions), timeout=20) == "finished", r.events
            sent = r.sent()
            assert [c["error"] for c in sent] == [""] * len(sent)
            expected = []
            for action in actions:
                if action.name == "TiltHead":
                    action = mapping.tilt_substitute(action)[0]
                expected += [command.call() for command in _commands(action)]
            got = sorted(repr(_rounded([c["service"], c["method"], c["args"]])) for c in sent)
            want = sorted(repr(_rounded([c.service, c.method, list(c.args)])) for c in expected)
            assert got == want  # as multisets: calls sent together may be served in either order
            for call in sent:
                if call["method"] == "angleInterpolation":
                    assert out_of_range(call) == []
            tilts = [i for i, a in enumerate(actions) if a.name == "TiltHead"]
            for index in tilts:
                events = [e for e in r.actions() if e.index == index]
                assert [e.status for e in events] == ["substituted", "started", "completed"]
            first = next(e for e in r.actions() if e.index == tilts[0])
            assert first.substitute == (Action("LookInDirection", ("lowerLeft",)),)

    run(body())


def _rounded(value: Any) -> Any:
    """Floats to 5 decimals: ``fadeRGB``'s arguments cross qi as 32-bit floats."""
    if isinstance(value, list | tuple):
        return [_rounded(v) for v in value]
    return round(value, 5) if isinstance(value, float) else value


def _commands(action: Action) -> tuple[mapping.Command, ...]:
    if action.name == "SayText":
        return mapping.say(str(action.args[0]))
    if action.name == "LookInDirection":
        return (mapping.look(str(action.args[0])),)
    if action.name == "PointAt":
        return (mapping.point(str(action.args[0]), str(action.args[1])),)
    if action.name == "SetEyes":
        return (mapping.eyes(str(action.args[0])),)
    if action.name == "Blink":  # after the SetEyes of every_action(): back to the last one's colour
        return mapping.blink(mapping.EYES[values("emotion")[-1]])
    return ()


def test_the_robot_ends_where_the_mapping_sends_it() -> None:
    async def body() -> None:
        async with rig() as r:
            actions = (Action("LookInDirection", ("upperRight",)), Action("SetEyes", ("confused",)))
            assert await r.run(script(*actions, Action("PointAt", ("left", "left")))) == "finished"
            state = r.nao.state()  # type: ignore[union-attr]
            yaw, pitch = mapping.look("upperRight").angles
            assert state["joints"]["HeadYaw"] == pytest.approx(yaw, abs=1e-6)
            assert state["joints"]["HeadPitch"] == pytest.approx(pitch, abs=1e-6)
            assert state["leds"]["FaceLeds"] == pytest.approx(list(mapping.EYES["confused"]), abs=1e-6)
            assert state["stiffness"]["LShoulderRoll"] == 1.0  # the bridge woke the robot
            assert state["abilities"]["BasicAwareness"] is False

    run(body())


def test_a_blink_turns_the_face_leds_off_and_back_to_their_colour_even_when_stopped() -> None:
    async def body() -> None:
        async with rig() as r:
            assert await r.run(script(Action("SetEyes", ("love",)), Action("Blink", ()))) == "finished"
            fades = [c["args"] for c in r.sent() if c["method"] == "fadeRGB"]
            love = list(mapping.EYES["love"])
            assert _rounded(fades) == _rounded(
                [["FaceLeds", *love, 0.3], ["FaceLeds", 0.0, 0.0, 0.0, 0.05], ["FaceLeds", *love, 0.05]]
            )
            assert r.nao.state()["leds"]["FaceLeds"] == pytest.approx(love, abs=1e-6)  # type: ignore[union-attr]
            driver = r.runner.driver
            assert isinstance(driver, NaoDriver)
            since = len(r.nao.calls())  # type: ignore[union-attr]
            blinking = asyncio.ensure_future(await driver.blink())
            blinking.cancel()  # as the arbiter stops a reaction a script preempts
            await asyncio.gather(blinking, return_exceptions=True)
            await r.until(lambda: len([c for c in r.sent(since) if c["method"] == "fadeRGB"]) == 2, 2.0)
            fades = [c["args"] for c in r.sent(since) if c["method"] == "fadeRGB"]
            assert _rounded(fades) == _rounded([["FaceLeds", 0.0, 0.0, 0.0, 0.05], ["FaceLeds", *love, 0.05]])
            assert r.nao.state()["leds"]["FaceLeds"] == pytest.approx(love, abs=1e-6)  # type: ignore[union-attr]

    run(body())


def test_the_capabilities_name_the_substitute() -> None:
    async def body() -> None:
        async with rig() as r:
            caps = r.runner.capabilities()
            assert set(caps.actions) == {"SayText", "PointAt", "LookInDirection", "SetEyes", "Blink", "Pause"}
            assert "TiltHead" in caps.substitutes and "head roll" in caps.substitutes["TiltHead"]

    run(body())


# ---- speech, stops -------------------------------------------------------------------------------------
def test_speech_completes_when_the_say_future_does_and_queues_behind_speech() -> None:
    async def body() -> None:
        async with rig() as r:
            actions = (
                Action("SayText", (SAY,)),
                Action("SayText", ("Thanks.",)),
                Action("SetEyes", ("happy",)),
            )
            assert await r.run(script(*actions)) == "finished"
            spoken = speech_seconds(SAY) * SCALE
            # bounds of a ratio, not a tolerance in ms: far from ending early or speaking twice. `started`
            # is NAO's TextStarted event, which reaches the bridge a little after the voice began.
            assert 0.95 * spoken <= r.when(0, "completed") - r.when(0, "started") < 2 * spoken
            assert r.when(1, "started") >= r.when(0, "completed")  # the second waited its turn
            assert r.when(2, "completed") < r.when(0, "completed")  # others did not wait for speech
            says = [c for c in r.sent() if c["method"] == "say"]
            assert [c["args"] for c in says] == [[SAY], ["Thanks."]]
            assert spoken <= says[1]["t"] - says[0]["t"] < 2 * spoken

    run(body())


def test_speech_spoken_to_its_end_leaves_no_waiter_for_its_events_behind() -> None:
    # Each SayText asks for the next TextStarted, TextDone and TextInterrupted. Speech that is not
    # stopped never raises TextInterrupted: its waiter (a future, and the asyncio future wrapping it)
    # was kept until one came, one more a sentence (the NAO bridge's memory grew all through a soak).
    async def body() -> None:
        async with rig() as r:
            for n in range(20):
                assert await r.run(script(Action("SayText", ("Hi.",)), id=f"s{n}")) == "finished"
            waiting = {name: len(futures) for name, futures in r.client._waiting.items()}
            assert all(count <= 1 for count in waiting.values()), waiting

    run(body())


def test_cancel_stops_speech_and_motion_at_once() -> None:
    async def body() -> None:
        async with rig(scale=1.0) as r:
            nao = r.nao
            assert nao is not None
            r.runner.submit(script(Action("SayText", (SAY,)), Action("PointAt", ("upwards", "both"))))
            await r.until(lambda: nao.state()["speaking"] == SAY and any(e.index == 1 for e in r.actions()))
            await r.until(lambda: nao.state()["joints"]["LShoulderPitch"] < 1.3)  # the arms have set off
            r.runner.cancel(Cancel(origin=ORIGIN, robot="nao", id="c1"))
            await r.until(lambda: r.status() == "cancelled")
            methods = [c["method"] for c in nao.calls()]
            assert "stopAll" in methods and "killTasksUsingResources" in methods
            state = nao.state()
            assert state["speaking"] == "" and state["queued"] == []
            await asyncio.sleep(0.2)  # time passing, not a wait: moving arms would have moved by now
            assert nao.state()["joints"] == state["joints"]  # the arms stopped where they were
            assert -math.pi / 2 < state["joints"]["LShoulderPitch"] < 1.4  # …on their way up

    run(body())


def test_a_higher_priority_script_preempts_and_stops_the_robot_first() -> None:
    async def body() -> None:
        async with rig(scale=1.0) as r:
            nao = r.nao
            assert nao is not None
            r.runner.submit(script(Action("SayText", (SAY,))))
            await r.until(lambda: nao.state()["speaking"] == SAY)
            urgent = script(Action("SayText", ("Careful!",)), id="s2", priority=50)
            await r.run(urgent)
            assert r.status("s1") == "preempted" and r.status("s2") == "finished"
            methods = [c["method"] for c in nao.calls()]
            assert methods.index("stopAll") < len(methods) - 1 - methods[::-1].index("say")

    run(body())


# ---- the simulator enforces NAOqi's rules -------------------------------------------------------------
def test_the_simulator_refuses_out_of_range_angles_and_records_it() -> None:
    with SimulatedNao(scale=SCALE) as nao:
        client = NaoClient(nao.url, backoff=FAST)
        client.start()
        try:
            assert client.wait_connected(5)
            client.call_sync("ALMotion", "wakeUp")
            with pytest.raises(NaoCallError, match=r"HeadYaw 2.2000 is out of its range"):
                client.call_sync("ALMotion", "angleInterpolation", "HeadYaw", 2.2, 0.5, True)
            # HeadPitch's range at large yaw is narrower than at yaw 0 (naoqi.md).
            with pytest.raises(NaoCallError, match=r"HeadPitch 0.4000 is out of its range"):
                client.call_sync(
                    "ALMotion",
                    "angleInterpolation",
                    ["HeadYaw", "HeadPitch"],
                    [[2.0], [0.4]],
                    [[0.5], [0.5]],
                    True,
                )
            with pytest.raises(NaoCallError, match=r"LElbowRoll"):
                client.call_sync("ALMotion", "setAngles", ["LElbowRoll"], [0.1], 0.5)
            with pytest.raises(NaoCallError, match=r"red 1.5 is outside"):
                client.call_sync("ALLeds", "fadeRGB", "FaceLeds", 1.5, 0.0, 0.0, 0.1)
            refused = [c for c in nao.calls() if c["error"]]
            assert [c["method"] for c in refused] == ["angleInterpolation"] * 2 + ["setAngles", "fadeRGB"]
            assert nao.state()["joints"]["HeadYaw"] == 0.0  # a refused command moves nothing
        finally:
            client.close()


def test_the_simulator_keeps_the_latest_calls_with_their_arguments_as_sent(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(base, "MAX_CALLS", 2)
    recorder = base.Recorder()
    for k in range(3):
        recorder.record("ALMotion", "angleInterpolation", (["HeadYaw"], [[k * 0.1]], [[0.6]], True))
    recorder.record("ALMemory", "insertData", ("sar/key", {"a": [1, 2], "b": ("x",)}))
    assert [c["args"] for c in recorder.calls()] == [
        [["HeadYaw"], [[0.2]], [[0.6]], True],
        ["sar/key", {"a": [1, 2], "b": ["x"]}],
    ]


def test_the_simulators_call_record_at_its_bound_holds_under_a_mebibyte() -> None:
    # Bounded so that a simulator serving a soak stays flat: at the soak's pace the bound must be reached
    # early and small (10,000 calls held 4.8 MiB and were still filling after 30 minutes).
    tracemalloc.start()
    try:
        recorder = base.Recorder()
        before, _ = tracemalloc.get_traced_memory()
        for n in range(base.MAX_CALLS + 100):
            if n % 2:
                recorder.record("ALTextToSpeech", "say", (f"Let us put the big triangle on the left {n}.",))
            else:
                recorder.record(
                    "ALMotion",
                    "angleInterpolation",
                    (["HeadYaw", "HeadPitch"], [n * 1e-3, -0.1], [0.5, 0.5], True),
                )
        held, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(recorder.calls()) == base.MAX_CALLS
    assert held - before < 2**20, f"{(held - before) / 2**20:.1f} MiB"


def test_the_simulated_robots_speak_at_one_rate() -> None:
    """The simulated Misty and NAO take as long to say one text, so speech queued behind it starts at the
    same moment on both (what ``sar compare`` measures is the bridges, not two voices' tempos)."""
    from services.misty_bridge.simulator.server import CHARS_PER_SECOND

    assert speech_seconds(SAY) == pytest.approx(len(SAY) / CHARS_PER_SECOND)


def test_the_simulator_takes_its_time_like_naoqi() -> None:
    with SimulatedNao(scale=1.0) as nao:
        session = qi_session(nao.url)
        try:
            motion, leds = session.service("ALMotion"), session.service("ALLeds")
            motion.wakeUp()
            # A blocking call lasts its motion (never less, and not twice); a non-blocking one returns
            # before the motion ends, which the joint shows: ratios and order, not milliseconds.
            start = time.monotonic()
            motion.angleInterpolation(["HeadYaw"], [[0.3, 0.5]], [[0.2, 0.4]], True)
            assert 0.4 <= time.monotonic() - start < 0.8
            motion.setAngles("HeadYaw", -0.5, 0.1)  # 1 rad at a tenth of the top speed: ~1.2 s
            assert -0.5 < motion.getAngles("HeadYaw", True)[0] <= 0.5  # returned with the head on its way
            start = time.monotonic()
            leds.fadeRGB("FaceLeds", "green", 0.3)
            assert 0.3 <= time.monotonic() - start < 0.6
            sim = session.service("SARSimulator")
            assert [c["method"] for c in sim.calls()][-3:] == ["setAngles", "getAngles", "fadeRGB"]
            heard: list[object] = []
            done = session.service("ALMemory").subscriber("ALTextToSpeech/TextDone")
            done.signal.connect(heard.append)
            start = time.monotonic()
            session.service("ALTextToSpeech").say("Hi \\pau=200\\ there")  # 9 characters and a pause
            assert 9 * CHAR_S + 0.2 <= time.monotonic() - start < 2 * (9 * CHAR_S + 0.2)
            assert wait_until(lambda: heard) and heard == [True]
        finally:
            session.close()


# ---- losing the session ---------------------------------------------------------------------------------
def test_a_session_lost_mid_script_fails_its_actions_then_the_client_reconnects() -> None:
    async def body() -> None:
        url = f"tcp://127.0.0.1:{free_port()}"
        nao = SimulatedNao(url, scale=1.0)
        async with rig(url) as r:
            assert await asyncio.to_thread(r.client.wait_connected, 5.0)
            r.runner.submit(script(Action("SayText", (SAY,)), Action("PointAt", ("up", "left"))))
            await r.until(lambda: nao.state()["speaking"] == SAY)
            nao.close()  # the robot goes away mid-sentence
            await r.until(lambda: r.status() is not None)
            assert r.status() == "failed"
            failed = {e.index: e.error for e in r.actions() if e.status == "failed"}
            assert set(failed) == {0, 1} and failed[0].startswith("ALTextToSpeech.say: ")
            # While it is away, actions fail at once, naming why.
            assert await r.run(script(Action("SetEyes", ("happy",)), id="s2")) == "failed"
            assert "not connected" in r.actions("s2")[0].error
            again = SimulatedNao(url, scale=SCALE)
            try:
                assert await asyncio.to_thread(r.client.wait_connected, 5.0)
                assert [c["method"] for c in again.calls()][:1] == ["wakeUp"]  # prepared again
                assert await r.run(script(Action("SetEyes", ("love",)), id="s3")) == "finished"
            finally:
                again.close()

    run(body())


def test_the_client_raises_at_once_without_a_robot_and_backs_off() -> None:
    delays = Backoff(first=0.1, cap=0.5).delays()
    assert [next(delays) for _ in range(5)] == [0.1, 0.2, 0.4, 0.5, 0.5]
    client = NaoClient(f"tcp://127.0.0.1:{free_port()}", backoff=FAST)
    client.start()
    try:
        assert not client.wait_connected(0.3)
        with pytest.raises(NaoUnavailable, match="not connected"):
            client.call("ALTextToSpeech", "say", "hello")
    finally:
        client.close()


# ---- no generated script sends an out-of-range angle ---------------------------------------------------
class Recording:
    """Calls as the driver sends them, answered at once: the runner's and driver's path, no robot."""

    url = "fake"

    def __init__(self) -> None:
        self.calls: list[mapping.Call] = []

    def call(self, service: str, method: str, *args: Any) -> Future[Any]:
        self.calls.append(mapping.Call(service, method, args))
        done: Future[Any] = Future()
        done.set_result(None)
        return done

    def post(self, service: str, method: str, *args: Any) -> Posted:
        started: Future[int] = Future()
        started.set_result(len(self.calls))
        return Posted(f"{service}.{method}", started, self.call(service, method, *args))

    def stop(self, service: str, method: str, *args: Any) -> Future[Any]:
        return self.call(service, method, *args)

    def has(self, service: str) -> bool:
        return False

    def next_event(self, name: str) -> Future[Any]:
        return Future()  # never raised: speech counts as started when its task has ended


ACTIONS = st.one_of(
    st.builds(lambda d: Action("LookInDirection", (d,)), st.sampled_from(values("look-direction"))),
    st.builds(
        lambda d, a: Action("PointAt", (d, a)),
        st.sampled_from(values("point-direction")),
        st.sampled_from(values("arm")),
    ),
    st.builds(
        lambda s, a: Action("TiltHead", (s, a)),
        st.sampled_from(values("tilt-side")),
        st.sampled_from(values("tilt-amount")),
    ),
    st.builds(lambda e: Action("SetEyes", (e,)), st.sampled_from(values("emotion"))),
    st.builds(lambda ms: Action("Pause", (ms,)), st.integers(0, 3)),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(ACTIONS, min_size=1, max_size=12))
def test_no_generated_script_sends_an_out_of_range_joint_angle(actions: list[Action]) -> None:
    async def body() -> list[mapping.Call]:
        calls = Recording()
        events: list[Event] = []
        runner = ScriptRunner(NaoDriver(calls), robot="nao", origin=ORIGIN, emit=events.append)
        worker = asyncio.create_task(runner.run())
        runner.submit(script(*actions))
        done = lambda: any(isinstance(e, ScriptEvent) and e.status in TERMINAL for e in events)  # noqa: E731
        assert await wait_until_async(done, interval=0), events
        await runner.close()
        await worker
        assert events[-1].status == "finished", events
        return calls.calls

    sent = run(body())
    moves = [c for c in sent if c.method == "angleInterpolation"]
    assert len(moves) == sum(a.name in ("LookInDirection", "PointAt", "TiltHead") for a in actions)
    for call in moves:
        assert out_of_range(call) == []


@pytest.fixture(scope="module")
def shared_nao() -> Iterator[SimulatedNao]:
    with SimulatedNao(scale=0.01) as nao:
        yield nao


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(ACTIONS, min_size=1, max_size=6))
def test_generated_scripts_pass_the_simulators_own_limit_checks(
    shared_nao: SimulatedNao, actions: list[Action]
) -> None:
    async def body() -> None:
        async with rig(shared_nao.url) as r:
            assert await asyncio.to_thread(r.client.wait_connected, 5.0)
            since = len(shared_nao.calls())
            assert await r.run(script(*actions)) == "finished", r.events
            assert [c["error"] for c in shared_nao.calls()[since:]] == [""] * (
                len(shared_nao.calls()) - since
            )

    run(body())


# ---- the bridge process over the bus --------------------------------------------------------------------
def start_simulator(port: int, config: Any) -> ServiceProcess:
    sim = ServiceProcess(
        "services.nao_bridge.simulator", ["--port", str(port), "--scale", "0.5"], config=config
    )
    wait_until(lambda: "listening on" in sim.output() or sim.process.poll() is not None)
    if "listening on" not in sim.output():
        sim.stop()
        raise AssertionError(f"the simulator did not start:\n{sim.output()}")
    return sim


def test_the_bridge_process_keeps_serving_through_a_lost_session() -> None:
    port, http_port = free_port(), free_port()
    with start_router() as router:
        config = router.client_config("nao-test")
        sim = start_simulator(port, config)
        try:
            with (
                run_service(
                    "services.nao_bridge",
                    "--nao",
                    f"tcp://127.0.0.1:{port}",
                    "--http",
                    f"127.0.0.1:{http_port}",
                    config=config,
                    ready="nao-bridge",
                ) as bridge,
                Bus("test", router.client_config("nao-test", "tester")) as bus,
            ):
                events: list[Event] = []
                bus.subscribe(bus.keys.event("nao"), Event, lambda e, _: events.append(e))
                wait_subscribed(bus)

                def status(script_id: str) -> str | None:
                    found = [
                        e.status for e in events if isinstance(e, ScriptEvent) and e.script_id == script_id
                    ]
                    return next((s for s in found if s in TERMINAL), None)

                def send(s: ActionScript, timeout: float = WAIT_TIMEOUT) -> str:
                    bus.publish(bus.keys.script("nao"), s)
                    assert wait_until(lambda: status(s.id), timeout), f"{events}\n{bridge.output()}"
                    return str(status(s.id))

                def capabilities() -> Capabilities:
                    (caps,) = bus.query(bus.keys.capabilities("nao"), None, Capabilities)
                    assert isinstance(caps, Capabilities), caps
                    return caps

                def send_until_finished(*actions: Action, timeout: float = WAIT_TIMEOUT) -> None:
                    """Until the bridge has (re)connected, its actions fail at once, naming why."""
                    deadline = time.monotonic() + timeout
                    while send(script(*actions, id=f"try-{time.monotonic_ns()}")) != "finished":
                        assert time.monotonic() < deadline, bridge.output()
                        time.sleep(0.1)

                assert "TiltHead" in capabilities().substitutes
                over_http = httpx.get(f"http://127.0.0.1:{http_port}/capabilities", timeout=5).json()
                assert over_http["robot"] == "nao" and "TiltHead" in over_http["substitutes"]
                send_until_finished(Action("TiltHead", ("right", "large")), Action("SayText", ("Hi.",)))
                long = script(Action("SayText", (SAY * 3,)), id="p2")
                bus.publish(bus.keys.script("nao"), long)
                assert wait_until(
                    lambda: any(isinstance(e, ActionEvent) and e.script_id == "p2" for e in events)
                )
                sim.process.kill()  # the robot dies mid-sentence
                sim.process.wait()
                assert wait_until(lambda: status("p2")), events
                assert status("p2") == "failed"
                assert capabilities().robot == "nao"  # still serving
                sim.stop()
                sim = start_simulator(port, config)
                send_until_finished(Action("SetEyes", ("happy",)))
                # nothing is sent twice: the phrase cut off by the loss is not said by the robot that came back
                watcher = qi_session(f"tcp://127.0.0.1:{port}")
                try:
                    received = watcher.service("SARSimulator").calls()
                finally:
                    watcher.close()
                assert [c["args"] for c in received if c["method"] == "say"] == []
                assert [c["method"] for c in received if c["method"] == "fadeRGB"]
        finally:
            sim.stop()


# ---- a robot whose worker threads are few, a frozen robot, a slow one, speech stopped by others ------------
@contextmanager
def simulator_process(*options: str) -> Iterator[tuple[subprocess.Popen[str], str]]:
    """The simulated NAO in a process of its own with ``options``: the process and its URL."""
    command = [sys.executable, "-m", "services.nao_bridge.simulator", "--port", "0", *options]
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        found = re.search(r"tcp://\S+", proc.stdout.readline())
        assert found, "the simulator did not start"
        yield proc, found.group(0)
    finally:
        proc.send_signal(signal.SIGCONT)  # (a test may have left it stopped)
        proc.terminate()
        proc.wait(10)


@contextmanager
def busy_nao(threads: int = 2) -> Iterator[tuple[subprocess.Popen[str], str]]:
    """A simulated NAO whose timed methods hold their qi worker thread (as NAOqi's do) and whose qi pool
    has ``threads`` threads, as on a busy robot."""
    with simulator_process("--blocking", "--threads", str(threads)) as found:
        yield found


@dataclass
class Bridged:
    """The bridge process on a router, driving the NAO at ``url``; ``events`` is what it published."""

    bus: Bus
    robot: Any  # a qi session's SARSimulator, ALTextToSpeech, … : see ``service``
    session: Any
    events: list[Event] = field(default_factory=list)

    def service(self, name: str) -> Any:
        return self.session.service(name)

    def final(self, script_id: str) -> str | None:
        found = [e.status for e in self.events if isinstance(e, ScriptEvent) and e.script_id == script_id]
        return next((s for s in found if s in FINAL), None)

    def action(self, script_id: str, index: int, status: str) -> ActionEvent | None:
        found = [
            e
            for e in self.events
            if isinstance(e, ActionEvent) and (e.script_id, e.index, e.status) == (script_id, index, status)
        ]
        return found[0] if found else None

    def run(self, s: ActionScript, timeout: float = 20.0) -> str:
        self.bus.publish(self.bus.keys.script("nao"), s)
        assert wait_until(lambda: self.final(s.id), timeout), self.events
        return str(self.final(s.id))

    def calls(self, *methods: str) -> list[dict[str, Any]]:
        return [c for c in self.robot.calls() if not methods or c["method"] in methods]


FINAL = (*TERMINAL, "interrupted")


def qi_session(url: str, timeout: float = 10.0, tries: int = 3) -> Any:
    """A qi session connected to ``url``. qi's connect has no timeout of its own, and one to the
    two-thread simulator was seen blocking forever: each try gets ``timeout`` seconds on a thread."""
    for _ in range(tries):
        session = qi.Session()
        attempt = threading.Thread(target=session.connect, args=(url,), daemon=True)
        attempt.start()
        attempt.join(timeout)
        if not attempt.is_alive() and session.isConnected():
            return session
    raise AssertionError(f"no qi session to {url} in {tries} tries of {timeout} s")


@contextmanager
def bridged(url: str) -> Iterator[Bridged]:
    """A router, the bridge process connected to ``url``, and a bus client following its events; the
    bridge has finished a first script, so it is connected and prepared."""
    with start_router() as router:
        config = router.client_config("nao-test")
        with (
            run_service(
                "services.nao_bridge", "--nao", url, "--http", "off", config=config, ready="nao-bridge"
            ),
            Bus("test", router.client_config("nao-test", "tester")) as bus,
        ):
            session = qi_session(url)
            try:
                b = Bridged(bus, session.service("SARSimulator"), session)
                bus.subscribe(bus.keys.event("nao"), Event, lambda e, _: b.events.append(e))
                wait_subscribed(bus)
                deadline = time.monotonic() + 15
                while True:  # until NAO takes an action: the bridge is connected and has prepared it
                    ready = script(Action("SetEyes", ("default",)), id=f"ready-{time.monotonic_ns()}")
                    b.run(ready)
                    if b.action(ready.id, 0, "started"):
                        break
                    assert time.monotonic() < deadline, b.events
                    time.sleep(0.1)
                b.robot.clearCalls()
                yield b
            finally:
                session.close()


NAOQI = {
    "LookInDirection": "angleInterpolation",
    "PointAt": "angleInterpolation",
    "SetEyes": "fadeRGB",
    "SayText": "say",
}


def robot_seconds(call: dict[str, Any]) -> float:
    """How long the robot takes over a recorded call: a move's last keyframe, a fade's time, speech's length."""
    if call["method"] == "angleInterpolation":
        return float(max(times[-1] for times in call["args"][2]))
    if call["method"] == "fadeRGB":
        return float(call["args"][-1])
    return speech_seconds(str(call["args"][0]))


def test_under_a_two_thread_pool_actions_are_started_and_stopped_when_the_robot_does() -> None:
    """With two workers in the robot's pool and its timed methods holding them, every action is reported
    ``started`` when the robot began to run it (not before, and before the robot is a quarter of the way
    through it), a cancel stops speech and motion on the robot in a tenth of the speech it cuts short
    (the bus hop included), and an action that waits for a worker other clients hold is reported started
    when it got one. How soon, in milliseconds, is benchmarks/nao_pool.py's measure, not this test's."""
    timing = (
        Action("LookInDirection", ("left",)),
        Action("PointAt", ("up", "both")),
        Action("SetEyes", ("happy",)),
        Action("SayText", ("Hello there.",)),
        Action("Pause", (200,)),
        Action("LookInDirection", ("right",)),
    )
    with busy_nao(threads=2) as (_, url), bridged(url) as b:
        assert b.run(script(*timing, id="timing")) == "finished", b.events
        calls = b.calls(*NAOQI.values())
        for index, action in enumerate(timing):
            if action.name == "Pause":
                continue
            call = next(c for c in calls if c["method"] == NAOQI[action.name])
            calls.remove(call)
            started = b.action("timing", index, "started")
            assert started is not None, b.events
            lag = started.time.timestamp() - call["at"]  # > 0: reported after the robot began it
            # (one clock on both sides: 5 ms for the timestamps' rounding)
            assert -0.005 < lag < robot_seconds(call) / 4, (index, action.name, lag)
        time.sleep(1.5)  # the arms back at rest before the next script

        b.robot.clearCalls()
        long = script(
            Action("SayText", (SAY * 2,)),
            Action("PointAt", ("up", "both")),
            Action("LookInDirection", ("left",)),
            Action("SetEyes", ("love",)),
            id="cancelled",
        )
        b.bus.publish(b.bus.keys.script("nao"), long)
        assert wait_until(lambda: b.action("cancelled", 0, "started")), b.events
        time.sleep(0.3)
        cancelled = time.time()
        b.bus.publish(b.bus.keys.cancel("nao"), Cancel(origin=ORIGIN, robot="nao"))
        assert wait_until(lambda: b.final("cancelled")), b.events
        assert b.final("cancelled") == "cancelled"
        for method in ("stopAll", "killTasksUsingResources"):
            (stop,) = b.calls(method)
            assert stop["at"] - cancelled < speech_seconds(SAY * 2) / 10, (method, stop["at"] - cancelled)
        state = b.robot.state()
        assert state["speaking"] == "" and state["queued"] == []
        time.sleep(1.5)

        # another client's blocking moves hold both workers for 1.2 s: the bridge's call waits inside the
        # robot for one, and is reported started when the robot began it, not when it was sent
        b.robot.clearCalls()
        motion = b.service("ALMotion")
        held = [
            motion.angleInterpolation([joint], [[-0.5]], [[1.2]], True, _async=True)
            for joint in ("LShoulderPitch", "RShoulderPitch")
        ]
        # (asking the robot whether they run would wait for a worker too: they were sent first, directly)
        sent = time.time()
        assert b.run(script(Action("SetEyes", ("thinking",)), id="queued")) == "finished", b.events
        for future in held:
            future.value()
        moves = b.calls("angleInterpolation")
        (fade,) = b.calls("fadeRGB")
        started = b.action("queued", 0, "started")
        assert started is not None
        assert len(moves) == 2 and all(m["at"] < fade["at"] for m in moves)
        assert fade["at"] - sent > 0.9  # it waited in the robot for a worker: the pool is real
        # after the robot began the fade, and before the fade it was asked for was over
        assert fade["at"] - 0.005 < started.time.timestamp() < fade["at"] + fade["args"][-1], fade


def test_a_frozen_robot_fails_its_actions_and_does_not_act_on_them_when_it_resumes() -> None:
    """The robot stops (SIGSTOP) for 5 s: no action is reported started meanwhile; each fails after the
    start timeout, naming it; when the robot resumes and runs them, the bridge stops them there."""
    with busy_nao(threads=2) as (proc, url), bridged(url) as b:
        proc.send_signal(signal.SIGSTOP)
        try:
            frozen = script(Action("SayText", (SAY,)), Action("LookInDirection", ("left",)), id="frozen")
            b.bus.publish(b.bus.keys.script("nao"), frozen)
            assert wait_until(lambda: b.final("frozen"), 4.5), b.events
            assert b.final("frozen") == "failed"
            assert b.action("frozen", 0, "started") is None and b.action("frozen", 1, "started") is None
            for index in (0, 1):
                failed = b.action("frozen", index, "failed")
                assert failed is not None and "did not start it within 2 s" in failed.error, b.events
            time.sleep(max(0.0, 5.0 - (time.time() - frozen.time.timestamp())))
        finally:
            proc.send_signal(signal.SIGCONT)
        assert wait_until(lambda: b.calls("stopAll") and b.calls("killTasksUsingResources"), 5), b.calls()
        said = b.calls("say")[0]["at"]
        assert b.calls("stopAll")[0]["at"] - said < speech_seconds(SAY) / 4  # not left to talk on
        assert wait_until(lambda: b.robot.state()["speaking"] == "", 1.0)
        assert b.run(script(Action("SetEyes", ("happy",)), id="after")) == "finished"  # and it serves on


def test_an_action_past_its_own_time_is_stopped_on_the_robot_and_fails() -> None:
    """A robot five times slower than the bridge expects: speech and a look each fail once past their
    own time (2 x their duration + 1 s), and are stopped on the robot then, not left running."""
    with simulator_process("--scale", "5") as (_, url), bridged(url) as b:
        slow = script(Action("SayText", ("Hello there.",)), Action("LookInDirection", ("left",)), id="slow")
        sent = time.time()
        assert b.run(slow, timeout=15) == "failed", b.events
        spoken, looked = b.action("slow", 0, "failed"), b.action("slow", 1, "failed")
        assert (
            spoken is not None and "no end within 2.6 s" in spoken.error and "stopped on NAO" in spoken.error
        )
        assert looked is not None and "no end within 2.2 s" in looked.error
        (stop_all,) = b.calls("stopAll")
        (kill,) = b.calls("killTasksUsingResources")
        # each at its own limit, and before the slow robot would have ended it by itself
        slow_speech, slow_look = 5 * speech_seconds("Hello there."), 5 * mapping.look("left").seconds
        assert 2.6 <= stop_all["at"] - sent < slow_speech and 2.2 <= kill["at"] - sent < slow_look
        assert kill["args"][0] == ["HeadYaw", "HeadPitch"]
        state = b.robot.state()
        assert state["speaking"] == ""  # it would have spoken 4 s
        assert abs(state["joints"]["HeadYaw"] - math.radians(30)) > 0.05  # stopped on its way


def test_speech_stopped_by_someone_else_is_reported_interrupted() -> None:
    with simulator_process() as (_, url), bridged(url) as b:
        b.bus.publish(b.bus.keys.script("nao"), script(Action("SayText", (SAY * 2,)), id="talk"))
        assert wait_until(lambda: b.action("talk", 0, "started")), b.events
        b.service("ALTextToSpeech").stopAll()  # another client (a tablet, Choregraphe) silences NAO
        assert wait_until(lambda: b.final("talk")), b.events
        assert b.final("talk") == "interrupted"
        interrupted = b.action("talk", 0, "interrupted")
        assert interrupted is not None and "TextInterrupted" in interrupted.reason
        assert b.action("talk", 0, "completed") is None
        assert b.run(script(Action("SayText", ("Hi.",)), id="next")) == "finished"  # what follows runs


def test_each_actions_time_limit_comes_from_the_action() -> None:
    """What the driver tells the runner (``time_limit``): the action's own time x 2 + 1 s, and the stop's
    answer (2 s), so a phrase of 1,000 characters (67 s at 15 a second) is not cut at the runner's 60 s."""
    driver = NaoDriver(Recording())
    assert driver.time_limit(Action("SayText", ("x" * 1000,))) == pytest.approx(1000 / 15 * 2 + 3)
    assert driver.time_limit(Action("LookInDirection", ("left",))) == pytest.approx(0.6 * 2 + 3)
    assert driver.time_limit(Action("PointAt", ("up", "both"))) == pytest.approx(1.2 * 2 + 3)
    assert driver.time_limit(Action("SetEyes", ("happy",))) == pytest.approx(0.3 * 2 + 3)
    assert driver.time_limit(Action("SayText", ("   ",))) is None  # nothing is said

"""The Reachy Mini bridge against the vendor's own daemon (``reachy-mini-daemon --mockup-sim``), no simulator of
ours: the mapping inside the documented ranges, every action with the pose the daemon then reports, clamping,
speech, a planned behaviour, takeover of a running move, cancel and preemption, and the bridge over a router.

The daemon takes about 10 s to come up, so one serves the whole module (``daemon``); the moves run at a fifth
of their real durations (the daemon runs in real time, so the bridge is given shorter moves).
"""

from __future__ import annotations

import asyncio
import itertools
import json
import math
import socket
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path

import httpx
import psutil
import pytest

from services.planner.behaviour import plan_behaviour
from services.reachy_bridge import mapping
from services.reachy_bridge.client import LIMITS, ReachyClient, tilt_of
from services.reachy_bridge.driver import ACTIONS, SUBSTITUTIONS, ReachyDriver
from services.reachy_bridge.mapping import Pose, Timing
from services.reachy_bridge.simulator.daemon import Daemon
from services.reachy_bridge.speech import synthesize
from shared import ontology as onto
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
from shared.script_runner import DriverError, ScriptRunner, driven
from shared.testing import run_service, start_router

ORIGIN = Origin(service="test", instance="t")
ONTOLOGY = onto.load()
DRIVEN = driven(ONTOLOGY)
SCALE = 0.2
TIMING = Timing().scaled(SCALE)
TERMINAL = ("finished", "failed", "cancelled", "preempted", "interrupted")
LANDED_DEG = 0.5  # how close the reported pose must be to the command (the daemon's own IK and FK)
# The daemon reports its present pose a control period or two after it set the target (measured: up to 5°
# off right at move_completed, within 0.3° 20 ms later, settled by 50 ms, on the busy two-core machine).
SETTLE = 0.1
_ids = itertools.count()


def values(vocabulary: str) -> list[str]:
    return [str(v.value) for v in ONTOLOGY.symbols(vocabulary).values()]


def every_action() -> list[Action]:
    return [
        *(Action("LookInDirection", (d,)) for d in values("look-direction")),
        *(Action("TiltHead", (s, a)) for s in values("tilt-side") for a in values("tilt-amount")),
        *(Action("PointAt", (d, arm)) for d in values("point-direction") for arm in ("left", "both")),
        *(Action("SetEyes", (e,)) for e in values("emotion")),
    ]


def script(*actions: Action, priority: int = 0) -> ActionScript:
    return ActionScript(
        id=f"s{next(_ids)}",
        origin=ORIGIN,
        intent_id="i1",
        robot="reachy",
        priority=priority,
        intent="instruct",
        description="test",
        actionList=actions,
    )


def assert_landed(reported: Pose, commanded: Pose) -> None:
    pairs = {
        "roll": (reported.roll, commanded.roll),
        "pitch": (reported.pitch, commanded.pitch),
        "yaw": (reported.yaw, commanded.yaw),
        "body_yaw": (reported.body_yaw, commanded.body_yaw),
        "right antenna": (reported.antennas[0], commanded.antennas[0]),
        "left antenna": (reported.antennas[1], commanded.antennas[1]),
    }
    off = {k: (r, c) for k, (r, c) in pairs.items() if abs((r - c + 180) % 360 - 180) > LANDED_DEG}
    assert not off, f"reported vs commanded (deg): {off}"


async def settled(client: ReachyClient, within: float = 2.0, target: Pose | None = None) -> Pose:
    """The pose the daemon reports once it stops changing (a control period or two, longer when the
    machine is loaded), at most ``within`` s after the move. With ``target``: once it is there, at most
    10 s (a starved daemon's control loop can stand still between two reads in the middle of a move)."""
    await asyncio.sleep(SETTLE)
    last, deadline = await client.state(), time.monotonic() + (within if target is None else 10.0)
    while target is not None and time.monotonic() < deadline:
        if all(
            abs((a - b + 180) % 360 - 180) <= LANDED_DEG
            for a, b in zip(_axes(last), _axes(target), strict=True)
        ):
            return last
        await asyncio.sleep(SETTLE / 2)
        last = await client.state()
    if target is not None:
        return last
    while time.monotonic() < deadline:
        await asyncio.sleep(SETTLE / 2)
        now = await client.state()
        if now == last or all(abs(a - b) < 0.05 for a, b in zip(_axes(now), _axes(last), strict=True)):
            return now
        last = now
    return last


def _axes(pose: Pose) -> tuple[float, ...]:
    return (pose.roll, pose.pitch, pose.yaw, pose.body_yaw, *pose.antennas)


@pytest.fixture(scope="module")
def daemon() -> Iterator[Daemon]:
    with Daemon() as running:
        yield running


@asynccontextmanager
async def driving(daemon: Daemon, upload: bool | None = None) -> AsyncIterator[ReachyDriver]:
    async with ReachyClient(daemon.url) as client:
        await asyncio.wait_for(client.listening.wait(), 10)

        async def sleep(seconds: float) -> None:
            await asyncio.sleep(seconds * SCALE)

        driver = ReachyDriver(client, TIMING, sleep=sleep, upload=upload)
        try:
            yield driver
        finally:
            await driver.stop_motion()


class Run:
    """A runner on a driver, with every event it emits."""

    def __init__(self, driver: ReachyDriver) -> None:
        self.events: list[Event] = []
        self.runner = ScriptRunner(driver, robot="reachy", origin=ORIGIN, emit=self.events.append)

    def status(self, script_id: str) -> str | None:
        found = [e.status for e in self.events if isinstance(e, ScriptEvent) and e.script_id == script_id]
        return next((s for s in found if s in TERMINAL), None)

    def actions(self, script_id: str) -> list[ActionEvent]:
        return [e for e in self.events if isinstance(e, ActionEvent) and e.script_id == script_id]

    async def until(self, script_id: str, timeout: float = 30) -> str:
        deadline = time.monotonic() + timeout
        while self.status(script_id) is None:
            assert time.monotonic() < deadline, self.events
            await asyncio.sleep(0.01)
        return str(self.status(script_id))


@asynccontextmanager
async def running(daemon: Daemon) -> AsyncIterator[Run]:
    async with driving(daemon) as driver:
        run = Run(driver)
        task = asyncio.get_running_loop().create_task(run.runner.run())
        try:
            yield run
        finally:
            await run.runner.close()
            await task


# ---- the mapping (pure) ------------------------------------------------------------------------------
# a pose of each action with its largest pitch, roll and head-from-body yaw, as a script may leave them
STARTS = [
    Pose(),
    mapping.point(Pose(), "upperLeft", "left"),
    mapping.point(Pose(), "upwards", "both"),
    mapping.eyes(Pose(), "terrified"),
    mapping.eyes(Pose(), "confused"),
    mapping.tilt(mapping.look(Pose(), "lowerRight"), "left", "large"),
    mapping.tilt(mapping.point(Pose(), "upwards", "both"), "right", "large"),
]


@pytest.mark.parametrize("start", STARTS)
def test_every_mapped_pose_is_inside_the_documented_ranges(start: Pose) -> None:
    """No action of the mapping needs a clamp, whatever pose it starts from (clamps are for bad input)."""
    client = ReachyClient("http://127.0.0.1:9")
    poses = [
        *(mapping.look(start, d) for d in values("look-direction")),
        *(mapping.tilt(start, s, a) for s in values("tilt-side") for a in values("tilt-amount")),
        *(mapping.point(start, d, arm) for d in values("point-direction") for arm in values("arm")),
        *(mapping.eyes(start, e) for e in values("emotion")),
    ]
    before = sum(LIMITS.clamped.values())
    for pose in poses:
        assert client.clamp(pose) == pose
    assert sum(LIMITS.clamped.values()) == before


def test_the_driver_covers_every_ontology_action_natively_or_by_its_own_means() -> None:
    assert set(ACTIONS) | set(SUBSTITUTIONS) == set(driven())
    assert set(SUBSTITUTIONS) == {"PointAt", "SetEyes", "Blink"} and "TiltHead" in ACTIONS


def test_tilt_is_the_head_roll_toward_the_robots_side_and_keeps_the_gaze() -> None:
    gaze = mapping.look(Pose(), "upperLeft")
    left, right = mapping.tilt(gaze, "left", "large"), mapping.tilt(gaze, "right", "small")
    assert (left.roll, right.roll) == (-22, 10)
    assert (left.pitch, left.yaw) == (right.pitch, right.yaw) == (gaze.pitch, gaze.yaw)


def test_clamping_keeps_each_axis_and_the_head_within_reach_of_the_body() -> None:
    client = ReachyClient("http://127.0.0.1:9")
    clamped = client.clamp(Pose(roll=0, pitch=115, yaw=170, body_yaw=200, antennas=(-400, 250)))
    assert clamped == Pose(roll=0, pitch=35, yaw=170, body_yaw=160, antennas=(-180, 180))
    assert client.clamp(Pose(yaw=120, body_yaw=0)).yaw == 55  # the body stays; the head goes as far as it may
    leaning = client.clamp(Pose(roll=-40, pitch=-40))  # each in its range, together out of reach
    assert tilt_of(leaning.roll, leaning.pitch) == pytest.approx(35, abs=0.01)
    assert leaning.roll == pytest.approx(leaning.pitch)  # the same way, less


# ---- against the daemon -------------------------------------------------------------------------------
def test_the_simulated_daemon_stays_on_loopback(daemon: Daemon) -> None:
    assert daemon.process is not None
    family = psutil.Process(daemon.process.pid)
    sockets = [c for p in (family, *family.children(recursive=True)) for c in p.net_connections("inet")]
    addresses = {c.laddr.ip for c in sockets if c.laddr}
    assert addresses <= {"127.0.0.1"}, sockets  # no mDNS on 5353, nothing on another interface


def test_each_action_lands_where_it_was_commanded(daemon: Daemon) -> None:
    """Every action with every argument, one after another: the pose the daemon reports is the command.

    No failure is tolerated: the driver streams each move and sets its last target itself, so the
    daemon's goto, whose interpolation fails a move at its end when its thread is starved ("time value
    is out of range [0,1]", docs/robots/reachy.md), is not in the path; a refused target is reported
    with the daemon's words (the test after the next)."""

    async def main() -> None:
        async with driving(daemon) as driver:
            for action in every_action():
                done = await getattr(driver, DRIVEN[action.name].method)(*action.args)
                await asyncio.wait_for(done, 5)
                target = driver.client.clamp(driver.pose)
                assert_landed(await settled(driver.client, target=target), target)

    asyncio.run(main())


def test_a_target_out_of_range_is_clamped_and_the_clamped_target_is_reached(daemon: Daemon) -> None:
    """The daemon took a 115° pitch and moved the head elsewhere; clamped first, the head goes where sent."""

    async def main() -> None:
        async with ReachyClient(daemon.url) as client:
            await asyncio.wait_for(client.listening.wait(), 10)
            for wild in (
                Pose(pitch=115),
                Pose(roll=-70, pitch=-60),
                Pose(roll=40, pitch=40, yaw=60, body_yaw=0),
                Pose(roll=-30, pitch=30, yaw=170, body_yaw=0),
                Pose(yaw=-20, body_yaw=-200, antennas=(-300, 300)),
                Pose(pitch=38, yaw=-100, body_yaw=-160),
            ):
                before = sum(client.limits.clamped.values())
                assert await client.set_target(wild)  # as the driver sends a move's first and last targets
                assert sum(client.limits.clamped.values()) > before
                sent = client.clamp(wild)
                assert sent != wild
                assert_landed(await settled(client, target=sent), sent)

    asyncio.run(main())


def test_a_target_the_daemon_refuses_fails_the_move_with_the_daemons_own_words_and_nothing_more_is_sent(
    daemon: Daemon,
) -> None:
    """The daemon answers a target it cannot take on the target stream with an error ``detail``: the
    move being streamed fails with exactly that, it is not sent again, and the robot stays put."""

    async def main() -> None:
        async with driving(daemon) as driver:
            driver.timing = Timing(look=3.0)
            said: list[str] = []
            refused = driver.client.on_target_error
            assert refused is not None

            def note(detail: str) -> None:
                said.append(detail)
                refused(detail)

            driver.client.on_target_error = note
            done = await driver.look_in_direction("left")
            sent: list[Pose] = []
            streamed = driver.client.stream_target

            async def counted(pose: Pose) -> None:
                sent.append(pose)
                await streamed(pose)

            driver.client.stream_target = counted  # type: ignore[method-assign]
            await driver.client.open_target_stream()
            assert driver.client._targets is not None
            await driver.client._targets.send_str("{not a target")  # what the daemon cannot read
            with pytest.raises(DriverError) as failed:
                await asyncio.wait_for(done, 5)
            assert said and str(failed.value) == f"the daemon refused a target: {said[0]}"
            stopped_at, streamed_before = await settled(driver.client), len(sent)
            await asyncio.sleep(0.3)
            assert len(sent) == streamed_before  # nothing sent after the refusal
            assert_landed(await driver.client.state(), stopped_at)
            assert abs(stopped_at.yaw - 30) > 1  # stopped on the way to 30°

    asyncio.run(main())


def test_a_move_that_comes_while_another_runs_takes_over_and_keeps_both_targets(daemon: Daemon) -> None:
    """The daemon ignores a goto while a move runs (and reports it completed): the driver stops the running
    move and sends one pose with both targets; both actions complete when it does."""

    async def main() -> None:
        async with driving(daemon) as driver:
            driver.timing = Timing(look=1.0, eyes=0.3)
            look = await driver.look_in_direction("left")
            await asyncio.sleep(0.1)
            eyes = await driver.set_eyes("happy")
            await asyncio.wait_for(asyncio.gather(look, eyes), 5)
            reported = await settled(driver.client)
            assert_landed(reported, Pose(yaw=30, pitch=-10, antennas=(-40, 40)))

    asyncio.run(main())


def test_a_blink_is_an_antenna_twitch_out_and_back_that_the_daemon_runs(daemon: Daemon) -> None:
    """Reachy Mini has no eyes: a Blink is two moves, the antennas 20° apart and back to where they were
    (here a SetEyes's), each taken by the daemon; the rest of the pose is kept."""

    async def main() -> None:
        async with driving(daemon) as driver:
            sent: list[Pose] = []  # each move's target, as the driver streams it to the daemon
            send = driver._send

            async def noting(pose: Pose, seconds: float, actions: int) -> list[asyncio.Future[None]]:
                sent.append(pose)
                return await send(pose, seconds, actions)

            driver._send = noting  # type: ignore[method-assign]
            await asyncio.wait_for(await driver.set_eyes("happy"), 5)
            await asyncio.wait_for(await driver.blink(), 5)
            happy = mapping.eyes(Pose(), "happy")
            assert [p.antennas for p in sent] == [(-40, 40), (-60, 60), (-40, 40)]
            assert {(p.roll, p.pitch, p.yaw, p.body_yaw) for p in sent} == {
                (happy.roll, happy.pitch, happy.yaw, happy.body_yaw)
            }
            assert_landed(await settled(driver.client, target=happy), happy)

    asyncio.run(main())


def test_speech_is_synthesised_played_and_lasts_as_long_as_its_audio(daemon: Daemon) -> None:
    async def main() -> None:
        text = "Could you spin the small blue triangle to the right?"
        spoken = await synthesize(text)
        assert spoken.wav[:4] == b"RIFF" and 1.5 < spoken.seconds < 6
        async with driving(daemon, upload=True) as driver:  # as to a daemon on another computer
            t0 = time.monotonic()
            done = await driver.say_text(text)
            await done
            took = time.monotonic() - t0
            assert spoken.seconds * SCALE <= took < spoken.seconds * SCALE + 3  # upload included
            async with httpx.AsyncClient() as http:
                sounds = (await http.get(daemon.url + "/api/media/sounds")).json()
            uploaded = driver._sounds[text].result()
            assert uploaded.name in sounds["files"]  # uploaded under its content's name
            assert uploaded.seconds == pytest.approx(spoken.seconds, abs=0.05)
        async with driving(daemon) as driver:  # the daemon is on this computer: played by its path
            assert driver.sounds_here is not None
            await (await driver.say_text(text))
            (played,) = driver.sounds_here.glob("sar-*.wav")
            assert driver._sounds[text].result().name == str(played)

    asyncio.run(main())


def test_a_planned_behaviour_runs_with_every_substitution_reported(daemon: Daemon) -> None:
    behaviour = plan_behaviour(
        "instruct",
        {
            "level": 4,
            "rapport": "low",
            "affect": "negative",
            "gaze": "away",
            "next-move": "small-blue-triangle spin clockwise",
        },
    )

    async def main() -> None:
        async with running(daemon) as run:
            planned = script(*behaviour.action_list)
            run.runner.submit(planned)
            assert await run.until(planned.id) == "finished", run.events
            by_index: dict[int, list[str]] = {}
            for e in run.actions(planned.id):
                by_index.setdefault(e.index, []).append(e.status)
            for i, action in enumerate(planned.actionList):
                expected = ["started", "completed"]
                if action.name in SUBSTITUTIONS:
                    expected = ["substituted", *expected]
                assert by_index[i] == expected, (action, by_index[i])
            assert any(a.name in SUBSTITUTIONS for a in planned.actionList)

    asyncio.run(main())


def test_a_cancel_mid_script_stops_speech_and_motion(daemon: Daemon) -> None:
    async def main() -> None:
        async with running(daemon) as run:
            long = script(
                Action("SayText", ("This sentence goes on for a good while, so it is still playing. " * 3,)),
                Action("PointAt", ("upperLeft", "left")),
            )
            run.runner.driver.timing = Timing(point=4.0)  # type: ignore[attr-defined]
            run.runner.submit(long)
            deadline = time.monotonic() + 10
            while len([e for e in run.actions(long.id) if e.status == "started"]) < 2:
                assert time.monotonic() < deadline, run.events
                await asyncio.sleep(0.01)
            run.runner.cancel(Cancel(origin=ORIGIN, robot="reachy", script_id=long.id))
            assert await run.until(long.id, 5) == "cancelled"
            client = run.runner.driver.client  # type: ignore[attr-defined]
            assert await client.running() == []
            first = await settled(client)
            await asyncio.sleep(0.3)
            assert_landed(await client.state(), first)  # the head stays where it was stopped
            assert abs(first.yaw) < 44  # stopped on the way to 45°

    asyncio.run(main())


def test_a_higher_priority_script_preempts_the_running_one(daemon: Daemon) -> None:
    async def main() -> None:
        async with running(daemon) as run:
            low = script(Action("SayText", ("A long explanation of the next step, " * 4,)))
            high = script(Action("LookInDirection", ("down",)), priority=5)
            run.runner.submit(low)
            while not run.actions(low.id):
                await asyncio.sleep(0.01)
            run.runner.submit(high)
            assert await run.until(low.id) == "preempted"
            assert await run.until(high.id) == "finished"
            assert_landed(
                await settled(run.runner.driver.client, target=replace(Pose(), pitch=20)),
                replace(Pose(), pitch=20),
            )  # type: ignore[attr-defined]

    asyncio.run(main())


def test_a_move_another_program_starts_on_the_daemon_interrupts_ours_and_is_not_fought(
    daemon: Daemon,
) -> None:
    """Another program's goto takes the robot over (the daemon ignores targets while its own move runs):
    the look being streamed is interrupted, naming the daemon's move, the rest of the script runs on, and
    the robot ends where the other program's move took it (toward yaw −17°, antennas 0), not ours."""

    async def main() -> None:
        async with running(daemon) as run:
            run.runner.driver.timing = Timing(look=3.0)  # type: ignore[attr-defined]
            s = script(Action("LookInDirection", ("upperLeft",)), Action("SayText", ("Still here.",)))
            run.runner.submit(s)
            deadline = time.monotonic() + 10
            while not [e for e in run.actions(s.id) if e.index == 0 and e.status == "started"]:
                assert time.monotonic() < deadline, run.events
                await asyncio.sleep(0.01)
            theirs = {"head_pose": {"x": 0, "y": 0, "z": 0, "roll": 0, "pitch": 0, "yaw": -0.3}}
            async with httpx.AsyncClient() as http:  # another program on the robot moves it
                reply = await http.post(
                    f"{daemon.url}/api/move/goto",
                    json={**theirs, "antennas": [0, 0], "body_yaw": 0, "duration": 0.3},
                )
            uuid = reply.json()["uuid"]
            assert await run.until(s.id) == "interrupted"
            looked = [e for e in run.actions(s.id) if e.index == 0]
            assert looked[-1].status == "interrupted"
            assert looked[-1].reason == f"a move of the daemon's own ({uuid}) took the robot over"
            assert [e.status for e in run.actions(s.id) if e.index == 1][-1] == "completed"
            client = run.runner.driver.client  # type: ignore[attr-defined]
            await asyncio.sleep(0.4)  # their move is over (the daemon's goto ends short of its target)
            theirs_at = await settled(client)
            assert theirs_at.yaw < -10 and all(abs(a) < 5 for a in theirs_at.antennas), theirs_at
            await asyncio.sleep(0.3)
            assert_landed(await client.state(), theirs_at)  # and the bridge sends nothing after it

    asyncio.run(main())


def test_a_script_for_a_daemon_without_its_event_stream_fails_up_front() -> None:
    async def main() -> None:
        with socket.socket() as free:
            free.bind(("127.0.0.1", 0))
            url = f"http://127.0.0.1:{free.getsockname()[1]}"
        async with ReachyClient(url, timeout=0.5) as client:
            run = Run(ReachyDriver(client, TIMING))
            task = asyncio.get_running_loop().create_task(run.runner.run())
            try:
                s = script(Action("LookInDirection", ("left",)), Action("SayText", ("Hello?",)))
                run.runner.submit(s)
                assert await run.until(s.id, 10) == "failed"
                final = [e for e in run.events if isinstance(e, ScriptEvent)][-1]
                assert final.error.startswith(f"not started: no event stream at ws://{url[7:]}/api/move/ws")
                assert not run.actions(s.id)
            finally:
                await run.runner.close()
                await task

    asyncio.run(main())


def test_the_bridge_over_the_bus(daemon: Daemon) -> None:
    """The bridge as a process, on a real router, against the daemon: capabilities, a script, a cancel."""
    with start_router() as router:
        config = router.client_config("reachy-test")
        with (
            run_service(
                "services.reachy_bridge",
                "--reachy",
                daemon.url,
                "--http",
                "off",
                "--sim-scale",
                "0.2",
                config=config,
                ready="reachy-bridge",
            ) as bridge,
            Bus("test", router.client_config("reachy-test", "tester")) as bus,
        ):
            events: list[Event] = []
            bus.subscribe(bus.keys.event("reachy"), Event, lambda e, _: events.append(e))
            (caps,) = bus.query(bus.keys.capabilities("reachy"), None, Capabilities)
            assert isinstance(caps, Capabilities)
            assert set(caps.substitutes) == {"PointAt", "SetEyes", "Blink"}
            assert "antenna" in caps.substitutes["SetEyes"] and "TiltHead" in caps.actions
            assert "antenna twitch" in caps.substitutes["Blink"]

            def status(script_id: str) -> str | None:
                found = [e.status for e in events if isinstance(e, ScriptEvent) and e.script_id == script_id]
                return next((s for s in found if s in TERMINAL), None)

            def wait(script_id: str, timeout: float = 20) -> str:
                deadline = time.monotonic() + timeout
                while status(script_id) is None:
                    assert time.monotonic() < deadline, f"{events}\n{bridge.output()}"
                    time.sleep(0.02)
                return str(status(script_id))

            done = script(
                Action("TiltHead", ("left", "large")),
                Action("SetEyes", ("love",)),
                Action("SayText", ("Hi.",)),
            )
            bus.publish(bus.keys.script("reachy"), done)
            assert wait(done.id) == "finished", bridge.output()
            long = script(Action("SayText", ("Let me tell you about this piece at some length. " * 4,)))
            bus.publish(bus.keys.script("reachy"), long)
            while not any(
                isinstance(e, ActionEvent) and e.script_id == long.id and e.status == "started"
                for e in events
            ):
                time.sleep(0.02)
            bus.publish(bus.keys.cancel("reachy"), Cancel(origin=ORIGIN, robot="reachy", script_id=long.id))
            assert wait(long.id, 5) == "cancelled"
            reported = httpx.get(
                daemon.url + "/api/state/full",
                params={"with_head_pose": "true", "with_antenna_positions": "true"},
                timeout=5,
            ).json()
            assert math.degrees(reported["head_pose"]["roll"]) == pytest.approx(-10, abs=LANDED_DEG)  # love's
            assert [math.degrees(a) for a in reported["antennas_position"]] == pytest.approx(
                [-30, 30], abs=LANDED_DEG
            )


# ---- beside the other robots ------------------------------------------------------------------------
@pytest.mark.slow  # the compare harness (make test-fast leaves it out, as it does tests/test_compare.py)
@pytest.mark.serial  # its start-time bounds, in milliseconds, need the cores to themselves
def test_sar_compare_runs_it_beside_the_others_and_reports_what_it_does_otherwise(tmp_path: Path) -> None:
    """`sar compare` takes every robot of the registry: Reachy Mini's daemon started for it, its substitutes
    reported as the action itself, its raw calls the daemon's REST calls and the targets streamed."""
    paper = {
        "intent": "instruct",
        "description": "three robots",
        "actionList": [
            {"name": "TiltHead", "args": ["left", "small"]},
            {"name": "PointAt", "args": ["lowerLeft", "right"]},
            {"name": "Pause", "args": [300]},
            {"name": "SetEyes", "args": ["happy"]},
            {"name": "SayText", "args": ["Hello there."]},
        ],
    }
    path = tmp_path / "script.json"
    path.write_text(json.dumps(paper))
    done = subprocess.run(
        [sys.executable, "-m", "sar.cli", "compare", str(path), "--scale", "0.2", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    (result,) = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert result["script"]["reachy"] == "finished" and len(result["script"]) >= 3, done.stderr
    tilt, point, _, eyes, say = (a["robots"]["reachy"] for a in result["actions"])
    assert tilt["substitute"] == [] and tilt["events"] == ["started", "completed"]
    sent = tilt["calls"][0]["robot"]  # the move's first target, then the targets streamed
    assert sent[0].startswith("POST /api/move/set_target")
    assert sent[1].startswith("WS /api/move/ws/set_target")
    for substituted, action in ((point, paper["actionList"][1]), (eyes, paper["actionList"][3])):
        assert substituted["substitute"] == [action]
        assert substituted["events"] == ["substituted", "started", "completed"]
    assert any("/api/media/play_sound" in raw for call in say["calls"] for raw in call["robot"])

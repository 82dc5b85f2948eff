"""Misty as the shared script runner drives it: the :class:`~shared.script_runner.Driver` over ``client.py``.

Each action method maps the action (``mapping.py``, pure), sends Misty's REST call and returns its
completion: speech on ``TextToSpeechComplete``, a motion after its ``Duration`` (Misty has no
motion-complete event), the eyes once Misty took the image, a blink once the eyes are shown again.
``stop_speech`` is ``tts/stop``, ``stop_motion`` is ``halt``. A blink stopped half way (a script
preempting it) still shows the eyes again at its time, unless a ``SetEyes`` came since.

A script starts only once the event stream is up (:meth:`MistyDriver.ready`, within ``READY_TIMEOUT``):
after a restart Misty answers HTTP at once, and a script started then would run its motions and fail
its speech. Each action's time limit (:meth:`MistyDriver.time_limit`, which the runner waits plus its
grace before it stops the action on the robot) is its ``Duration`` for a motion, and for speech its
length at ``mapping.SPEECH_CHARS_PER_SECOND`` times ``SPEECH_SLACK`` (Misty's rate is an estimate).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Mapping
from typing import Final

from services.misty_bridge.client import MistyClient
from services.misty_bridge.mapping import (
    EYES,
    ArmsPose,
    HeadPose,
    Timing,
    blink,
    eyes,
    look,
    point,
    speech_seconds,
    tilt,
)
from shared.messages import Action
from shared.robot_limits import Limits
from shared.script_runner import Done, Substitution, carried_through, done_now

READY_TIMEOUT: Final = 3.0  # for the event stream before a script starts (it reconnects within 1 s)
SPEECH_SLACK: Final = 1.5  # a speech's time limit: its estimated length times this


class MistyDriver:
    """The script runner's :class:`~shared.script_runner.Driver` for Misty, through ``client``.

    ``sleep`` waits out a motion's ``Duration`` (robot time) before it reports ``completed``: the loop's
    own by default; a simulated Misty running faster than real time (``sar compare``) is given the real
    Durations, as a robot would be, and a ``sleep`` on its faster clock.
    """

    actions: frozenset[str] = frozenset(
        {"SayText", "LookInDirection", "TiltHead", "PointAt", "SetEyes", "Blink"}
    )
    substitutions: Mapping[str, Substitution] = {}

    def __init__(
        self,
        client: MistyClient,
        timing: Timing | None = None,
        *,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
    ) -> None:
        self.client, self.timing, self.sleep = client, timing or Timing(), sleep
        self.head, self.arms = HeadPose(), ArmsPose()
        self.eyes_shown = EYES["default"]  # the image a blink opens the eyes on

    @property
    def limits(self) -> Limits:
        return self.client.limits

    async def ready(self) -> None:
        """Return once Misty's event stream is up (reconnecting it now if need be); MistyError if not
        within ``READY_TIMEOUT``."""
        await self.client.wait_stream(READY_TIMEOUT)

    def time_limit(self, call: Action) -> float | None:
        """How long ``call`` may take on Misty once taken: its Duration, or its speech's estimated
        length with slack."""
        if call.name == "SayText":
            return speech_seconds(str(call.args[0])) * SPEECH_SLACK
        return {
            "LookInDirection": self.timing.look,
            "TiltHead": self.timing.tilt,
            "PointAt": self.timing.point,
            "Blink": self.timing.blink,
        }.get(call.name, 0.0)

    async def say_text(self, text: str) -> Done:
        return await self.client.speak(text)

    async def look_in_direction(self, direction: str) -> Done:
        return await self._move_head(look(self.head, direction), self.timing.look)

    async def tilt_head(self, side: str, amount: str) -> Done:
        return await self._move_head(tilt(self.head, side, amount), self.timing.tilt)

    async def point_at(self, direction: str, arm: str) -> Done:
        pose = point(self.arms, direction, arm)
        seconds = await self.client.move_arms(left=pose.left, right=pose.right, duration=self.timing.point)
        self.arms = pose
        return self.sleep(seconds)

    async def set_eyes(self, emotion: str) -> Done:
        self.eyes_shown = eyes(emotion)
        await self.client.display_image(self.eyes_shown)
        return done_now()

    async def blink(self) -> Done:
        shown = self.eyes_shown
        await self.client.display_image(blink(shown))
        return carried_through(self._open_eyes(shown))  # stopped or not, the eyes open again

    async def _open_eyes(self, shown: str) -> None:
        await self.sleep(self.timing.blink)
        if self.eyes_shown == shown:  # else a SetEyes since has shown other eyes
            await self.client.display_image(shown)

    async def stop_speech(self) -> None:
        await self.client.stop_speech()

    async def stop_motion(self) -> None:
        await self.client.halt()

    async def _move_head(self, pose: HeadPose, seconds: float) -> Done:
        sent = await self.client.move_head(pitch=pose.pitch, roll=pose.roll, yaw=pose.yaw, duration=seconds)
        self.head = pose
        return self.sleep(sent or seconds)  # no completion event: the move takes its Duration

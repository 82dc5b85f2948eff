"""The stand-in's driver: every ontology action performed by waiting its nominal time, no robot called.

Speech takes :data:`WORD_MS` a word; a motion its :data:`MOTION_MS`; an eye expression or a blink no time. The
runner keeps the timing semantics (due times, speech queueing, one command at a time per part), so this
only says when each command completes. ``stop_speech`` / ``stop_motion`` cut what is in progress short
(:class:`~shared.script_runner.Interrupted`), as on a robot. It sends nothing anywhere, so its limits
declare no range.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from typing import Final, Literal

from shared.robot_limits import Limits
from shared.script_runner import Done, Interrupted, Substitution, done_now, driven

WORD_MS: Final = 60
MOTION_MS: Final = {"LookInDirection": 400, "PointAt": 600, "TiltHead": 300}

Part = Literal["speech", "motion"]


class StandInDriver:
    """A :class:`~shared.script_runner.Driver` that performs every action the runner has a method for."""

    def __init__(self) -> None:
        self._limits = Limits()
        self._busy: dict[Part, dict[asyncio.Future[None], asyncio.TimerHandle]] = {"speech": {}, "motion": {}}

    @property
    def limits(self) -> Limits:
        return self._limits

    @property
    def actions(self) -> frozenset[str]:
        return frozenset(driven())

    @property
    def substitutions(self) -> Mapping[str, Substitution]:
        return {}

    async def say_text(self, text: str) -> Done:
        return self._for("speech", WORD_MS * len(text.split()))

    async def point_at(self, direction: str, arm: str) -> Done:
        return self._for("motion", MOTION_MS["PointAt"])

    async def look_in_direction(self, direction: str) -> Done:
        return self._for("motion", MOTION_MS["LookInDirection"])

    async def set_eyes(self, emotion: str) -> Done:
        return done_now()

    async def tilt_head(self, side: str, amount: str) -> Done:
        return self._for("motion", MOTION_MS["TiltHead"])

    async def blink(self) -> Done:
        return done_now()

    async def stop_speech(self) -> None:
        self._stop("speech")

    async def stop_motion(self) -> None:
        self._stop("motion")

    def _for(self, part: Part, ms: int) -> Done:
        """A completion ``ms`` from now, which a stop of ``part`` cuts short."""
        loop = asyncio.get_running_loop()
        done: asyncio.Future[None] = loop.create_future()
        busy = self._busy[part]
        busy[done] = loop.call_later(ms / 1000, _complete, done)
        done.add_done_callback(lambda _: busy.pop(done, None))
        return done

    def _stop(self, part: Part) -> None:
        for done, timer in list(self._busy[part].items()):
            timer.cancel()
            if not done.done():
                done.set_exception(Interrupted(f"{part} stopped"))


def _complete(done: asyncio.Future[None]) -> None:
    if not done.done():
        done.set_result(None)

"""The harness's instruments: a recording driver around each robot's own, and a scaled clock for the runners.

:class:`RecordingDriver` notes every driver method the runner calls and, through :func:`note_raw`, the raw
robot calls each one made (a context variable carries the current call down into the robot's client).
:class:`ScaledClock` makes the runners' time run ``1 / scale`` times as fast, so Pauses shrink with the
simulators' speech and motion.
"""

from __future__ import annotations

import asyncio
import contextvars
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from shared.compare.measure import DriverCall
from shared.messages import Action
from shared.robot_limits import Limits
from shared.script_runner import Done, Driver, LoopClock, Substitution, driven

_CURRENT: contextvars.ContextVar[DriverCall | None] = contextvars.ContextVar("compare_call", default=None)


class ScaledClock:
    """Simulated time for the runners: it runs ``1 / scale`` times as fast as the loop's, so every sleep
    (``Pause``, timeouts) takes ``scale`` times as long in wall time and due times stay consistent."""

    def __init__(self, scale: float) -> None:
        self.scale = scale
        self._wall = LoopClock()  # the bridges' own clock, so sleeps end as precisely as theirs

    def time(self) -> float:
        return asyncio.get_running_loop().time() / self.scale

    async def sleep(self, seconds: float) -> None:
        await self._wall.sleep(seconds * self.scale)


class RecordingDriver:
    """A driver that records each call the runner makes (and, through :func:`note_raw`, its raw calls)."""

    def __init__(self, inner: Driver) -> None:
        self.inner = inner
        self.pending: list[DriverCall] = []

    @property
    def limits(self) -> Limits:
        return self.inner.limits

    @property
    def actions(self) -> frozenset[str]:
        return self.inner.actions

    @property
    def substitutions(self) -> Mapping[str, Substitution]:
        return self.inner.substitutions

    async def _call(self, method: str, *args: Any) -> Done:
        record = DriverCall(method, args)
        token = _CURRENT.set(record)
        try:
            return await getattr(self.inner, method)(*args)
        finally:
            _CURRENT.reset(token)
            self.pending.append(record)

    @property
    def keeps_order(self) -> frozenset[str]:
        """The inner driver's optional ``keeps_order`` (see ``shared/script_runner.py``)."""
        return frozenset(getattr(self.inner, "keeps_order", ()))

    def prepare(self, actions: Sequence[Action]) -> None:
        """The inner driver's optional ``prepare`` (see ``shared/script_runner.py``), if it has one."""
        prepare = getattr(self.inner, "prepare", None)
        if prepare is not None:
            prepare(actions)

    async def say_text(self, text: str) -> Done:
        return await self._call("say_text", text)

    async def point_at(self, direction: str, arm: str) -> Done:
        return await self._call("point_at", direction, arm)

    async def look_in_direction(self, direction: str) -> Done:
        return await self._call("look_in_direction", direction)

    async def set_eyes(self, emotion: str) -> Done:
        return await self._call("set_eyes", emotion)

    async def tilt_head(self, side: str, amount: str) -> Done:
        return await self._call("tilt_head", side, amount)

    async def blink(self) -> Done:
        return await self._call("blink")

    async def stop_speech(self) -> None:
        await self.inner.stop_speech()

    async def stop_motion(self) -> None:
        await self.inner.stop_motion()

    def take(self, names: Iterable[str]) -> list[DriverCall]:
        """The oldest pending call of each of ``names``'s driver methods, removed from the pending."""
        taken: list[DriverCall] = []
        for name in names:
            action = driven().get(name)
            method = action.method if action else None
            match = next((c for c in self.pending if c.method == method), None)
            if match is not None:
                self.pending.remove(match)
                taken.append(match)
        return taken


def note_raw(text: str) -> None:
    """Note a raw robot call (``text`` as the robot's protocol spells it) on the driver call that made it.

    A simulated robot's client calls it as it starts sending each call (see :class:`SimulatedRobot`);
    outside a recorded driver call it does nothing."""
    record = _CURRENT.get()
    if record is not None:
        record.raw.append(text)
        record.sent_at.append(asyncio.get_running_loop().time())

"""The simulated NAO's joints: where each is, where it is going, and the limits it will not go past.

A motion is a task holding a piecewise-linear track per joint (keyframes at times after its start). A
newer motion on a joint takes the joint from the older task; a task left with no joint, or killed
(``killAll``, ``killTasksUsingResources``), ends at once and its blocking call returns, as on NAO. Joints
without stiffness do not move (the call still takes its time). Every keyframe is checked against
``joints.LIMITS`` (``HeadPitch`` against its range at the yaw the head has at that moment): a command with
an angle out of range is refused with an error and moves nothing. The reference does not say whether NAO
refuses or clamps such a command, so the simulator takes the strict reading, which catches a bridge bug.

Speeds: ``setAngles``/``angleInterpolationWithSpeed`` move at ``fraction`` × :data:`MAX_SPEED`. NAOqi's
per-joint maximum velocities are not in the reference; :data:`MAX_SPEED` is the simulator's assumption.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Final

import qi

from services.nao_bridge.joints import JOINTS, LIMITS, expand, head_pitch_range
from services.nao_bridge.simulator.base import Sim
from services.nao_bridge.simulator.scheduler import Timer

MAX_SPEED: Final = 7.0  # rad/s (an open fraction a second, for the hands)
TOLERANCE: Final = 1e-6  # rad: what a double round-trip over qi may add
POSE: Final = {  # the arms down, hands half open: where the simulated NAO starts and a posture returns
    "HeadYaw": 0.0,
    "HeadPitch": 0.0,
    "LShoulderPitch": 1.4,
    "RShoulderPitch": 1.4,
    "LShoulderRoll": 0.2,
    "RShoulderRoll": -0.2,
    "LElbowYaw": -1.2,
    "RElbowYaw": 1.2,
    "LElbowRoll": -0.5,
    "RElbowRoll": 0.5,
    "LWristYaw": 0.0,
    "RWristYaw": 0.0,
    "LHand": 0.3,
    "RHand": 0.3,
}


@dataclass(eq=False, slots=True)
class Task:
    """One motion call: its joints, the promise its caller waits on (None: non-blocking), its end."""

    id: int
    method: str
    joints: set[str]
    promise: qi.Promise | None = None
    timer: Timer | None = None
    ended: bool = False
    value: object = None  # what the blocking call returns


@dataclass(slots=True)
class Track:
    """A joint's path: from ``origin`` at ``start`` (monotonic s) through ``keys`` ((s after start, angle))."""

    start: float
    origin: float
    keys: list[tuple[float, float]]
    task: Task

    def at(self, now: float) -> float:
        return position(self.origin, self.keys, now - self.start)


@dataclass
class Body:
    """The joints of one simulated NAO; callers hold ``sim.lock`` around every method but :meth:`ends`."""

    sim: Sim
    angles: dict[str, float] = field(default_factory=lambda: dict(POSE))
    stiffness: dict[str, float] = field(default_factory=lambda: dict.fromkeys(JOINTS, 0.0))
    tracks: dict[str, Track] = field(default_factory=dict)
    _ids: itertools.count[int] = field(default_factory=lambda: itertools.count(1))

    # ---- reading -----------------------------------------------------------------------------------
    def angle(self, joint: str, now: float | None = None) -> float:
        track = self.tracks.get(joint)
        return self.angles[joint] if track is None else track.at(time.monotonic() if now is None else now)

    def joints(self, names: object) -> list[str]:
        """NAOqi's ``names`` (a joint, a chain, or a list) as known joints; a ValueError names a stranger."""
        if not isinstance(names, str | list | tuple) or not all(isinstance(n, str) for n in _listed(names)):
            raise TypeError(f"joint names must be a string or a list of strings, not {names!r}")
        joints = expand(names if isinstance(names, str) else list(names))
        unknown = [j for j in joints if j not in self.angles]
        if unknown or not joints:
            raise ValueError(f"unknown joint(s) {unknown or names!r}; known: {', '.join(JOINTS)} or a chain")
        return joints

    # ---- moving ------------------------------------------------------------------------------------
    def move(
        self, method: str, keys: dict[str, list[tuple[float, float]]], *, blocking: bool, value: object = None
    ) -> Task:
        """Start ``keys`` (joint → (s, angle), absolute, robot time) after checking every keyframe."""
        now = time.monotonic()
        scaled = {j: [(t * self.sim.scale, a) for t, a in ks] for j, ks in keys.items()}
        self._check(scaled, now)
        task = Task(next(self._ids), method, set(keys), qi.Promise() if blocking else None, value=value)
        for joint, path in scaled.items():
            if self.stiffness[joint] <= 0.0:
                continue  # a limp joint does not follow its command
            self._take(joint, now)
            self.tracks[joint] = Track(now, self.angle(joint, now), path, task)
        longest = max((p[-1][0] for p in scaled.values()), default=0.0)
        task.timer = self.sim.scheduler.after(longest, lambda: self._finish(task))
        return task

    def kill(self, joints: set[str] | None = None) -> list[Task]:
        """End every task using one of ``joints`` (None: all), its joints stopping where they are."""
        tasks = {t.task for j, t in self.tracks.items() if joints is None or j in joints}
        now = time.monotonic()
        for joint in [j for j, t in self.tracks.items() if t.task in tasks]:
            self.angles[joint] = self.tracks.pop(joint).at(now)
        return [t for t in tasks if self._end(t)]

    def ends(self, tasks: list[Task]) -> None:
        """Keep the promises of ended tasks; outside the lock, since keeping one can run a caller's callback."""
        for task in tasks:
            if task.promise is not None:
                task.promise.setValue(task.value)

    # ---- inside ------------------------------------------------------------------------------------
    def _check(self, keys: dict[str, list[tuple[float, float]]], now: float) -> None:
        for joint, path in keys.items():
            for seconds, angle in path:
                limit = LIMITS[joint]
                if joint == "HeadPitch":
                    limit = head_pitch_range(self._future_yaw(keys, now, seconds))
                if not limit.low - TOLERANCE <= angle <= limit.high + TOLERANCE:
                    raise ValueError(f"{joint} {angle:.4f} is out of its range {limit}")

    def _future_yaw(self, keys: dict[str, list[tuple[float, float]]], now: float, seconds: float) -> float:
        """Where the head's yaw will be ``seconds`` into a command (its own yaw track, if it has one)."""
        yaw = self.angle("HeadYaw", now)
        return position(yaw, keys["HeadYaw"], seconds) if "HeadYaw" in keys else yaw

    def _take(self, joint: str, now: float) -> None:
        """Take ``joint`` from the task moving it; a task left with nothing to move ends."""
        old = self.tracks.pop(joint, None)
        if old is None:
            return
        self.angles[joint] = old.at(now)
        old.task.joints.discard(joint)
        if not any(t.task is old.task for t in self.tracks.values()) and self._end(old.task):
            self.sim.scheduler.after(0.0, lambda: self.ends([old.task]))

    def _finish(self, task: Task) -> None:
        with self.sim.lock:
            for joint in [j for j, t in self.tracks.items() if t.task is task]:
                self.angles[joint] = self.tracks.pop(joint).keys[-1][1]
            ended = self._end(task)
        if ended:
            self.ends([task])

    def _end(self, task: Task) -> bool:
        """Mark ``task`` ended; False if it already was (its promise is kept once)."""
        if task.ended:
            return False
        task.ended = True
        if task.timer is not None:
            task.timer.cancel()
        return True


def position(origin: float, keys: list[tuple[float, float]], elapsed: float) -> float:
    """Where a joint that started at ``origin`` is ``elapsed`` s into ``keys`` (linear between keyframes)."""
    t0, a0 = 0.0, origin
    for t1, a1 in keys:
        if elapsed < t1:
            return a0 + (a1 - a0) * (elapsed - t0) / (t1 - t0)
        t0, a0 = t1, a1
    return a0


def _listed(names: str | list[object] | tuple[object, ...]) -> list[object]:
    return [names] if isinstance(names, str) else list(names)


def speed_seconds(distance: float, fraction: float) -> float:
    """How long a move of ``distance`` takes at ``fraction`` of :data:`MAX_SPEED`."""
    return abs(distance) / (fraction * MAX_SPEED) if distance else 0.0

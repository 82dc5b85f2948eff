"""Simulated ``ALMotion`` and ``ALRobotPosture`` over :class:`~services.nao_bridge.simulator.body.Body`.

Blocking calls (``angleInterpolation``, ``angleInterpolationWithSpeed``, ``wakeUp``, ``rest``,
``openHand``/``closeHand``, ``goToPosture``) return a future kept when the motion ends or is killed, so
they hold no qi thread meanwhile; ``setAngles`` and ``changeAngles`` return at once. ``angleInterpolation``
takes NAOqi's shapes: for one joint an angle or a list of angles (and times); for several, a list per joint.
Times are seconds from the call, positive and increasing.
"""

from __future__ import annotations

from typing import Any, Final

import qi

from services.nao_bridge.joints import JOINTS
from services.nao_bridge.simulator.base import Posting, Sim, Stop, flag, number, numbers, serve, text
from services.nao_bridge.simulator.body import POSE, Body, Task, speed_seconds

NAME = "ALMotion"
POSTURE = "ALRobotPosture"
WAKE_S: Final = 1.0
POSTURE_S: Final = 2.0  # at full speed
HAND_S: Final = 0.5
POSTURES: Final = ("Stand", "StandInit", "StandZero", "Crouch", "Sit", "SitRelax", "LyingBelly", "LyingBack")


class Motions:
    """What ALMotion and ALRobotPosture do to the body; each method takes the simulator's lock."""

    def __init__(self, sim: Sim, body: Body) -> None:
        self.sim, self.body, self.posture = sim, body, "Crouch"

    def interpolate(self, names: Any, angles: Any, times: Any, absolute: bool) -> qi.Future:
        with self.sim.lock:
            joints = self.body.joints(names)
            angle_lists, time_lists = (
                _per_joint(angles, len(joints), "angle"),
                _per_joint(times, len(joints), "time"),
            )
            keys: dict[str, list[tuple[float, float]]] = {}
            for joint, angle_list, time_list in zip(joints, angle_lists, time_lists, strict=True):
                _check_times(joint, angle_list, time_list)
                base = 0.0 if absolute else self.body.angle(joint)
                keys[joint] = [(t, base + a) for t, a in zip(time_list, angle_list, strict=True)]
            return self._blocking(self.body.move("angleInterpolation", keys, blocking=True))

    def at_speed(
        self, method: str, names: Any, targets: Any, fraction: float, *, relative: bool, blocking: bool
    ) -> qi.Future | None:
        with self.sim.lock:
            joints = self.body.joints(names)
            fraction = number(fraction, "fractionMaxSpeed", 0.0, 1.0)
            if fraction == 0.0:
                raise ValueError("fractionMaxSpeed must be more than 0")
            values = _one_each(targets, len(joints), "angle")
            keys = {}
            for joint, value in zip(joints, values, strict=True):
                start = self.body.angle(joint)
                target = start + value if relative else value
                keys[joint] = [(max(speed_seconds(target - start, fraction), 1e-3), target)]
            task = self.body.move(method, keys, blocking=blocking)
            return self._blocking(task) if blocking else None

    def angles(self, names: Any) -> list[float]:
        with self.sim.lock:
            return [self.body.angle(j) for j in self.body.joints(names)]

    def set_stiffness(self, names: Any, values: Any) -> None:
        with self.sim.lock:
            joints = self.body.joints(names)
            for joint, value in zip(joints, _one_each(values, len(joints), "stiffness"), strict=True):
                self.body.stiffness[joint] = number(value, "stiffness", 0.0, 1.0)

    def stiffnesses(self, names: Any) -> list[float]:
        with self.sim.lock:
            return [self.body.stiffness[j] for j in self.body.joints(names)]

    def wake_up(self) -> qi.Future:
        with self.sim.lock:
            self.body.stiffness.update(dict.fromkeys(JOINTS, 1.0))
            return self.sim.later(WAKE_S)

    def rest(self) -> qi.Future:
        future = self.pose("rest", 1.0)
        with self.sim.lock:
            self.body.stiffness.update(dict.fromkeys(JOINTS, 0.0))
        return future

    def pose(self, method: str, speed: float, value: object = None) -> qi.Future:
        """Every joint to the simulator's resting pose (what postures and ``rest`` come to here)."""
        with self.sim.lock:
            seconds = POSTURE_S / number(speed, "maxSpeedFraction", 0.01, 1.0)
            keys = {joint: [(seconds, angle)] for joint, angle in POSE.items()}
            return self._blocking(self.body.move(method, keys, blocking=True, value=value))

    def hand(self, method: str, hand: str, value: float) -> qi.Future:
        if text(hand, "hand") not in ("LHand", "RHand"):
            raise ValueError(f"hand {hand!r} is not LHand or RHand")
        with self.sim.lock:
            return self._blocking(self.body.move(method, {hand: [(HAND_S, value)]}, blocking=True))

    def kill(self, names: Any | None) -> None:
        with self.sim.lock:
            ended = self.body.kill(None if names is None else set(self.body.joints(names)))
        self.body.ends(ended)

    def go_to_posture(self, name: str, speed: float) -> qi.Future:
        if text(name, "posture") not in POSTURES:
            raise ValueError(f"posture {name!r} is not one of {', '.join(POSTURES)}")
        with self.sim.lock:
            self.body.stiffness.update(dict.fromkeys(JOINTS, 1.0))  # NAO stiffens to change posture
            self.posture = name
            return self.pose("goToPosture", speed, value=True)

    @staticmethod
    def _blocking(task: Task) -> qi.Future:
        assert task.promise is not None, "a blocking motion has a promise"
        return task.promise.future()


@qi.multiThreaded()
class ALMotion(Posting):
    """The qi service object; see the module docstring. ``pCall`` starts ``angleInterpolation``,
    ``angleInterpolationWithSpeed``, ``openHand``/``closeHand``, ``wakeUp`` or ``rest`` as a task; its
    ``stop`` kills the motion tasks on the joints it names (``rest`` and ``wakeUp``: on every joint)."""

    def __init__(self, sim: Sim, motions: Motions) -> None:
        super().__init__(sim, NAME)
        self.__sim, self.__do = sim, motions

    @qi.nobind
    def posted(self, method: str, args: tuple[Any, ...]) -> tuple[qi.Future, Stop]:
        do = self.__do
        if method == "angleInterpolation" and len(args) == 4:
            names, angles, times, absolute = args
            future = do.interpolate(names, angles, times, flag(absolute, "isAbsolute"))
            return future, lambda: do.kill(names)
        if method == "angleInterpolationWithSpeed" and len(args) == 3:
            names, targets, fraction = args
            future = do.at_speed(method, names, targets, fraction, relative=False, blocking=True)
            assert future is not None, "a blocking motion has a future"
            return future, lambda: do.kill(names)
        if method in ("openHand", "closeHand") and len(args) == 1:
            return do.hand(method, args[0], 1.0 if method == "openHand" else 0.0), lambda: do.kill(args[0])
        if method in ("wakeUp", "rest") and not args:
            return (do.wake_up() if method == "wakeUp" else do.rest()), lambda: do.kill(None)
        return super().posted(method, args)

    @qi.bind(qi.Void, [qi.Dynamic, qi.Dynamic, qi.Dynamic, qi.Bool])
    def angleInterpolation(self, names: Any, angles: Any, times: Any, absolute: bool) -> qi.Future:
        args = (names, angles, times, absolute)
        return serve(
            self.__sim,
            NAME,
            "angleInterpolation",
            args,
            lambda: self.__do.interpolate(names, angles, times, flag(absolute, "isAbsolute")),
        )

    @qi.bind(qi.Void, [qi.Dynamic, qi.Dynamic, qi.Float])
    def angleInterpolationWithSpeed(self, names: Any, targets: Any, fraction: float) -> qi.Future:
        return serve(
            self.__sim,
            NAME,
            "angleInterpolationWithSpeed",
            (names, targets, fraction),
            lambda: self.__do.at_speed(
                "angleInterpolationWithSpeed", names, targets, fraction, relative=False, blocking=True
            ),
        )

    @qi.bind(qi.Void, [qi.Dynamic, qi.Dynamic, qi.Float])
    def setAngles(self, names: Any, angles: Any, fraction: float) -> None:
        serve(
            self.__sim,
            NAME,
            "setAngles",
            (names, angles, fraction),
            lambda: self.__do.at_speed("setAngles", names, angles, fraction, relative=False, blocking=False),
        )

    @qi.bind(qi.Void, [qi.Dynamic, qi.Dynamic, qi.Float])
    def changeAngles(self, names: Any, changes: Any, fraction: float) -> None:
        serve(
            self.__sim,
            NAME,
            "changeAngles",
            (names, changes, fraction),
            lambda: self.__do.at_speed(
                "changeAngles", names, changes, fraction, relative=True, blocking=False
            ),
        )

    @qi.bind(qi.List(qi.Float), [qi.Dynamic, qi.Bool])
    def getAngles(self, names: Any, use_sensors: bool) -> list[float]:
        return serve(self.__sim, NAME, "getAngles", (names, use_sensors), lambda: self.__do.angles(names))

    @qi.bind(qi.Void, [qi.Dynamic, qi.Dynamic])
    def setStiffnesses(self, names: Any, values: Any) -> None:
        serve(
            self.__sim,
            NAME,
            "setStiffnesses",
            (names, values),
            lambda: self.__do.set_stiffness(names, values),
        )

    @qi.bind(qi.List(qi.Float), [qi.Dynamic])
    def getStiffnesses(self, names: Any) -> list[float]:
        return serve(self.__sim, NAME, "getStiffnesses", (names,), lambda: self.__do.stiffnesses(names))

    @qi.bind(qi.Void, [])
    def wakeUp(self) -> qi.Future:
        return serve(self.__sim, NAME, "wakeUp", (), self.__do.wake_up)

    @qi.bind(qi.Void, [])
    def rest(self) -> qi.Future:
        return serve(self.__sim, NAME, "rest", (), self.__do.rest)

    @qi.bind(qi.Bool, [])
    def robotIsWakeUp(self) -> bool:
        return serve(self.__sim, NAME, "robotIsWakeUp", (), lambda: min(self.__do.stiffnesses("Body")) > 0.0)

    @qi.bind(qi.Void, [qi.String])
    def openHand(self, hand: str) -> qi.Future:
        return serve(self.__sim, NAME, "openHand", (hand,), lambda: self.__do.hand("openHand", hand, 1.0))

    @qi.bind(qi.Void, [qi.String])
    def closeHand(self, hand: str) -> qi.Future:
        return serve(self.__sim, NAME, "closeHand", (hand,), lambda: self.__do.hand("closeHand", hand, 0.0))

    @qi.bind(qi.Void, [qi.Dynamic])
    def killTasksUsingResources(self, names: Any) -> None:
        serve(self.__sim, NAME, "killTasksUsingResources", (names,), lambda: self.__do.kill(names))

    @qi.bind(qi.Void, [])
    def killAll(self) -> None:
        serve(self.__sim, NAME, "killAll", (), lambda: self.__do.kill(None))


@qi.multiThreaded()
class ALRobotPosture(Posting):
    """The qi service object: postures are named; every one brings the joints to the resting pose.
    ``pCall("goToPosture", name, speed)`` starts one as a task."""

    def __init__(self, sim: Sim, motions: Motions) -> None:
        super().__init__(sim, POSTURE)
        self.__sim, self.__do = sim, motions

    @qi.nobind
    def posted(self, method: str, args: tuple[Any, ...]) -> tuple[qi.Future, Stop]:
        if method == "goToPosture" and len(args) == 2:
            return self.__do.go_to_posture(args[0], args[1]), lambda: self.__do.kill(None)
        return super().posted(method, args)

    @qi.bind(qi.Bool, [qi.String, qi.Float])
    def goToPosture(self, name: str, speed: float) -> qi.Future:
        return serve(
            self.__sim, POSTURE, "goToPosture", (name, speed), lambda: self.__do.go_to_posture(name, speed)
        )

    @qi.bind(qi.String, [])
    def getPosture(self) -> str:
        return serve(self.__sim, POSTURE, "getPosture", (), lambda: self.__do.posture)

    @qi.bind(qi.List(qi.String), [])
    def getPostureList(self) -> list[str]:
        return serve(self.__sim, POSTURE, "getPostureList", (), lambda: list(POSTURES))

    @qi.bind(qi.Void, [])
    def stopMove(self) -> None:
        serve(self.__sim, POSTURE, "stopMove", (), lambda: self.__do.kill(None))


def _per_joint(value: Any, count: int, what: str) -> list[list[float]]:
    """NAOqi's angle or time lists: for one joint a number or a list; for several, one entry a joint."""
    if count == 1 and not (isinstance(value, list | tuple) and value and isinstance(value[0], list | tuple)):
        return [numbers(value, what)]
    if not isinstance(value, list | tuple) or len(value) != count:
        raise ValueError(f"expected {count} {what} lists (one a joint), got {value!r}")
    return [numbers(v, what) for v in value]


def _one_each(value: Any, count: int, what: str) -> list[float]:
    """One value a joint, or a single value for all of them."""
    values = numbers(value, what)
    if len(values) == 1:
        return values * count
    if len(values) != count:
        raise ValueError(f"expected {count} {what} values (one a joint), got {len(values)}")
    return values


def _check_times(joint: str, angles: list[float], times: list[float]) -> None:
    if len(angles) != len(times) or not times:
        raise ValueError(f"{joint}: {len(angles)} angle(s) but {len(times)} time(s)")
    if any(t <= 0 for t in times) or any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise ValueError(f"{joint}: times must be positive and increasing, got {times}")

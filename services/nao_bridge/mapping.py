"""Ontology actions → NAOqi calls: what NAO does for each action of a script. Pure: no qi, no bus.

One frame for every robot: left and right are the robot's own. NAO's axes already agree with it:
``HeadYaw`` and both ``ShoulderRoll`` joints turn toward the robot's left when positive, and
``HeadPitch`` / ``ShoulderPitch`` look or point *down* when positive. Every angle is clamped into
``joints.LIMITS`` (``HeadPitch`` into its yaw-dependent range) before it leaves this module.

| action | NAOqi call | values |
|---|---|---|
| `SayText text` | `ALTextToSpeech.say(text)` | backslashes removed, so text cannot smuggle in NAOqi tags (`\\pau=…\\`); empty text: no call |
| `LookInDirection d` | `ALMotion.angleInterpolation(["HeadYaw","HeadPitch"], [[yaw],[pitch]], [[0.6],[0.6]], True)` | yaw +30° left / 0 / −30° right; pitch −25° upper row / 0 / +25° lower row (`up`, `down`, `center`…) |
| `PointAt d arm` | `ALMotion.angleInterpolation([<S>ShoulderPitch, <S>ShoulderRoll, <S>ElbowYaw, <S>ElbowRoll, <S>WristYaw, <S>Hand], …, 1.2 s, True)` per arm (`both`: L and R in one call) | a gaze direction: straight arm (ElbowRoll ∓2°), open hand, ShoulderPitch −30° (upper) / 0 / +25° (lower), ShoulderRoll +30° (left) / 0 / −30° (right), clamped per arm (L −18…76°, R −76…18°); `upwards` pitch −90°; `straightOut` pitch 0; `downwards` pitch +45°; `default` the rest pose (pitch 80°, roll ±8°, ElbowYaw ∓70°, ElbowRoll ∓30°, hand 0.3) |
| `SetEyes e` | `ALLeds.fadeRGB("FaceLeds", r, g, b, 0.3)` | happy (1, .8, 0) yellow; confused (0, .3, 1) blue; thinking (.6, 0, 1) violet; scared (1, 0, 0) red; terrified (1, 0, .3) crimson; love (1, .2, .6) pink; looking (0, 1, 1) cyan; default (1, 1, 1) white |
| `TiltHead side amount` | **substituted** (NAO has no head roll): `ALMotion.angleInterpolation(["HeadYaw","HeadPitch"], …, 0.5 s, True)` | from the head's last commanded pose, yaw +8° / +15° toward the side (small / large) and pitch +6° / +12° down: a cocked-head look; reported as `substituted` by `TiltTowards side amount` |
| `Pause ms` | none: the script runner waits | |

Timing: each call's future is its completion (``say`` returns when spoken, ``angleInterpolation`` when
the last keyframe is reached, ``fadeRGB`` when the fade is done).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, TypeVar

from services.nao_bridge.joints import LIMITS, head_pitch_range
from shared.messages import Action

T = TypeVar("T")

HEAD_S: Final = 0.6
ARM_S: Final = 1.2
TILT_S: Final = 0.5
FADE_S: Final = 0.3
FACE: Final = "FaceLeds"

# Degrees in the robot's frame: (yaw toward the left, pitch down) for the head.
LOOK_DEG: Final[dict[str, tuple[float, float]]] = {
    "upperLeft": (30.0, -25.0),
    "up": (0.0, -25.0),
    "upperRight": (-30.0, -25.0),
    "left": (30.0, 0.0),
    "center": (0.0, 0.0),
    "right": (-30.0, 0.0),
    "lowerLeft": (30.0, 25.0),
    "down": (0.0, 25.0),
    "lowerRight": (-30.0, 25.0),
}
# An arm's (ShoulderPitch down, ShoulderRoll toward the left) for each pointing direction but `default`.
POINT_DEG: Final[dict[str, tuple[float, float]]] = {
    "upperLeft": (-30.0, 30.0),
    "up": (-30.0, 0.0),
    "upperRight": (-30.0, -30.0),
    "left": (0.0, 30.0),
    "center": (0.0, 0.0),
    "right": (0.0, -30.0),
    "lowerLeft": (25.0, 30.0),
    "down": (25.0, 0.0),
    "lowerRight": (25.0, -30.0),
    "upwards": (-90.0, 0.0),
    "straightOut": (0.0, 0.0),
    "downwards": (45.0, 0.0),
}
REST_DEG: Final = {"ShoulderPitch": 80.0, "ShoulderRoll": 8.0, "ElbowYaw": -70.0, "ElbowRoll": -30.0}
REST_HAND: Final = 0.3
ARMS: Final = {"left": ("L",), "right": ("R",), "both": ("L", "R")}
EYES: Final[dict[str, tuple[float, float, float]]] = {
    "happy": (1.0, 0.8, 0.0),
    "confused": (0.0, 0.3, 1.0),
    "thinking": (0.6, 0.0, 1.0),
    "scared": (1.0, 0.0, 0.0),
    "terrified": (1.0, 0.0, 0.3),
    "love": (1.0, 0.2, 0.6),
    "looking": (0.0, 1.0, 1.0),
    "default": (1.0, 1.0, 1.0),
}
TILT_DEG: Final = {"small": (8.0, 6.0), "large": (15.0, 12.0)}  # (yaw toward the side, pitch down)
TILT_SIDE: Final = {"left": 1.0, "right": -1.0}
SUBSTITUTES: Final = {
    "TiltHead": "TiltTowards: a small head turn toward the side and a dip (HeadYaw + HeadPitch); NAO has no head roll"
}
SUPPORTED: Final = ("SayText", "PointAt", "LookInDirection", "SetEyes", "TiltHead", "Pause")


class MappingError(ValueError):
    """An action whose arguments NAO cannot make sense of (the message says which and why)."""


@dataclass(frozen=True, slots=True)
class Say:
    """``ALTextToSpeech.say(text)``."""

    text: str


@dataclass(frozen=True, slots=True)
class Move:
    """``ALMotion.angleInterpolation(names, [[a] …], [[seconds] …], True)``: one keyframe a joint."""

    names: tuple[str, ...]
    angles: tuple[float, ...]
    seconds: float

    def target(self, joint: str) -> float | None:
        return self.angles[self.names.index(joint)] if joint in self.names else None


@dataclass(frozen=True, slots=True)
class Fade:
    """``ALLeds.fadeRGB(group, r, g, b, seconds)``."""

    group: str
    rgb: tuple[float, float, float]
    seconds: float


Command = Say | Move | Fade


@dataclass(frozen=True, slots=True)
class HeadPose:
    """Where the head was last sent (radians), which a substituted tilt starts from."""

    yaw: float = 0.0
    pitch: float = 0.0


@dataclass(frozen=True, slots=True)
class Mapped:
    """The calls that realise an action; ``substitute`` names what NAO did instead, when it did."""

    commands: tuple[Command, ...]
    substitute: tuple[Action, ...] = ()


def map_action(action: Action, head: HeadPose = HeadPose()) -> Mapped:
    """The NAOqi calls for ``action``; ``head`` is the head's last commanded pose (for ``TiltHead``)."""
    args = action.args
    if action.name == "SayText":
        return Mapped(say(_arg(action, args, 0)))
    if action.name == "LookInDirection":
        return Mapped((look(_arg(action, args, 0)),))
    if action.name == "PointAt":
        return Mapped((point(_arg(action, args, 0), _arg(action, args, 1)),))
    if action.name == "SetEyes":
        return Mapped((eyes(_arg(action, args, 0)),))
    if action.name == "TiltHead":
        side, amount = _arg(action, args, 0), _arg(action, args, 1)
        return Mapped((tilt(side, amount, head),), (Action("TiltTowards", (side, amount)),))
    raise MappingError(f"NAO has no mapping for action {action.name!r}")


def say(text: str) -> tuple[Say, ...]:
    # NAOqi reads `\tag=value\` sequences in the text as speech commands: keep script text plain.
    clean = " ".join(text.replace("\\", " ").split())
    return (Say(clean),) if clean else ()


def look(direction: str) -> Move:
    yaw, pitch = _choose(LOOK_DEG, direction, "LookInDirection direction")
    return head_move(math.radians(yaw), math.radians(pitch), HEAD_S)


def head_move(yaw: float, pitch: float, seconds: float) -> Move:
    """Both head joints, clamped: yaw into its range, then pitch into the range at that yaw."""
    yaw = LIMITS.clamp("HeadYaw", yaw)
    pitch = head_pitch_range(yaw).clamp(pitch)
    return Move(("HeadYaw", "HeadPitch"), (yaw, pitch), seconds)


def point(direction: str, arm: str) -> Move:
    sides = _choose(ARMS, arm, "PointAt arm")
    if direction == "default":
        joints = {name: value for side in sides for name, value in _rest(side).items()}
    else:
        pitch, roll = _choose(POINT_DEG, direction, "PointAt direction")
        joints = {name: value for side in sides for name, value in _pointing(side, pitch, roll).items()}
    return _move(joints, ARM_S)


def eyes(emotion: str) -> Fade:
    return Fade(FACE, _choose(EYES, emotion, "SetEyes emotion"), FADE_S)


def tilt(side: str, amount: str, head: HeadPose) -> Move:
    sign = _choose(TILT_SIDE, side, "TiltHead direction")
    turn, dip = _choose(TILT_DEG, amount, "TiltHead amount")
    return head_move(head.yaw + sign * math.radians(turn), head.pitch + math.radians(dip), TILT_S)


def _pointing(side: str, pitch: float, roll: float) -> dict[str, float]:
    """A straight arm with an open hand; ``side`` is ``L`` or ``R``."""
    elbow = -2.0 if side == "L" else 2.0  # the straightest each elbow goes
    return {
        f"{side}ShoulderPitch": math.radians(pitch),
        f"{side}ShoulderRoll": math.radians(roll),
        f"{side}ElbowYaw": 0.0,
        f"{side}ElbowRoll": math.radians(elbow),
        f"{side}WristYaw": 0.0,
        f"{side}Hand": 1.0,
    }


def _rest(side: str) -> dict[str, float]:
    mirror = 1.0 if side == "L" else -1.0  # the right arm's roll and elbow axes mirror the left's
    angles = {
        f"{side}ShoulderPitch": math.radians(REST_DEG["ShoulderPitch"]),
        f"{side}ShoulderRoll": mirror * math.radians(REST_DEG["ShoulderRoll"]),
        f"{side}ElbowYaw": mirror * math.radians(REST_DEG["ElbowYaw"]),
        f"{side}ElbowRoll": mirror * math.radians(REST_DEG["ElbowRoll"]),
        f"{side}WristYaw": 0.0,
    }
    return angles | {f"{side}Hand": REST_HAND}


def _move(joints: dict[str, float], seconds: float) -> Move:
    clamped = LIMITS.clamp_all(joints)
    return Move(tuple(clamped), tuple(clamped.values()), seconds)


def _arg(action: Action, args: tuple[object, ...], index: int) -> str:
    if index >= len(args) or not isinstance(args[index], str):
        raise MappingError(f"{action.name} needs a string argument {index + 1}, got {list(args)!r}")
    return str(args[index])


def _choose(table: dict[str, T], value: str, what: str) -> T:
    if value not in table:
        raise MappingError(f"{what} {value!r} is not one of {', '.join(table)}")
    return table[value]

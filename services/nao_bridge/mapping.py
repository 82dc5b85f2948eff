"""Ontology actions → NAOqi calls: what NAO does for each action of a script. Pure: no qi, no bus.

One frame for every robot: left and right are the robot's own. NAO's axes already agree with it:
``HeadYaw`` and both ``ShoulderRoll`` joints turn toward the robot's left when positive, and
``HeadPitch`` / ``ShoulderPitch`` look or point *down* when positive. Every angle goes through
``joints.LIMITS`` (``HeadPitch`` through its range at the commanded yaw) before it leaves this module.

| action | NAOqi call | values |
|---|---|---|
| `SayText text` | `ALTextToSpeech.say(text)` | backslashes dropped, so text cannot carry NAOqi tags (`\\pau=…\\`); text of only spaces: no call |
| `LookInDirection d` | `ALMotion.angleInterpolation(["HeadYaw", "HeadPitch"], [[yaw], [pitch]], [[0.6], [0.6]], True)` | yaw +30° (…Left, `left`) / 0 / −30° (…Right, `right`); pitch −25° (`upper…`, `up`) / 0 / +25° (`down`) / +23° (`lowerLeft`, `lowerRight`: at 30° of yaw NAO's anti-collision table allows 23.77° down) |
| `PointAt d arm` | `ALMotion.angleInterpolation([<S>ShoulderPitch, <S>ShoulderRoll, <S>ElbowYaw, <S>ElbowRoll, <S>WristYaw, <S>Hand], [[a] …], [[1.2] …], True)`, S = L, R or both in one call | a look direction: straight arm (ElbowRoll −2° L / +2° R), ElbowYaw 0, WristYaw 0, open hand (1.0), ShoulderPitch −30° (upper row) / 0 / +25° (lower row), ShoulderRoll +30° (left) / 0 / −30° (right), each clamped to its arm (L −18…76°, R −76…18°); `upwards` pitch −90°, `straightOut` 0°, `downwards` +45°, roll 0; `default` the rest pose: ShoulderPitch 80°, ShoulderRoll +8° L / −8° R, ElbowYaw −70° L / +70° R, ElbowRoll −30° L / +30° R, WristYaw 0, hand 0.3 |
| `SetEyes e` | `ALLeds.fadeRGB("FaceLeds", r, g, b, 0.3)` | happy (1, .8, 0) yellow; confused (0, .3, 1) blue; thinking (.6, 0, 1) violet; scared (1, 0, 0) red; terrified (1, 0, .3) crimson; love (1, .2, .6) pink; looking (0, 1, 1) cyan; default (1, 1, 1) white |
| `Blink` | `ALLeds.fadeRGB("FaceLeds", 0, 0, 0, 0.05)`, then `ALLeds.fadeRGB("FaceLeds", r, g, b, 0.05)` | the face LEDs off and back to the colour they showed (the last `SetEyes`, white at first): NAO has no eyelids |
| `TiltHead side amount` | **substituted**: NAO has no head roll | `LookInDirection lowerLeft` (side `left`) / `lowerRight` (`right`), small and large alike: the head turns 30° to that side and dips 23° (the runner reports `substituted`, then the look's own events) |
| `Pause ms` | none: the script runner waits | |

Completion: each call's end (``say`` when spoken, ``angleInterpolation`` at its last keyframe,
``fadeRGB`` when the fade is done). Each command's ``seconds`` is how long it should take: the motion's
and the fade's own time, and for speech its length at :data:`SPEECH_CHARS_PER_SECOND` (15 characters a
second at NAOqi's default speed: the bridge's assumption, which the simulated NAO shares; the NAOqi
reference gives no rate), from which the driver derives each action's timeout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final, TypeVar

from services.nao_bridge.joints import LIMITS, head_pitch_range
from shared.messages import Action

T = TypeVar("T")

SPEECH_CHARS_PER_SECOND: Final = 15.0  # at NAOqi's default speed (100): the bridge's assumption, see below
HEAD_S: Final = 0.6
ARM_S: Final = 1.2
FADE_S: Final = 0.3
BLINK_FADE_S: Final = 0.05  # each half of a blink: off, then on again
OFF: Final = (0.0, 0.0, 0.0)
FACE: Final = "FaceLeds"

# Degrees in the robot's frame: (yaw toward the left, pitch down) for the head.
LOOK_DEG: Final[dict[str, tuple[float, float]]] = {
    "upperLeft": (30.0, -25.0),
    "up": (0.0, -25.0),
    "upperRight": (-30.0, -25.0),
    "left": (30.0, 0.0),
    "center": (0.0, 0.0),
    "right": (-30.0, 0.0),
    "lowerLeft": (30.0, 23.0),  # at 30° of yaw the anti-collision table allows 23.77° down (joints.py)
    "down": (0.0, 25.0),
    "lowerRight": (-30.0, 23.0),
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
# The left arm's rest; the right arm's roll and elbow axes mirror the left's.
REST_DEG: Final = {"ShoulderPitch": 80.0, "ShoulderRoll": 8.0, "ElbowYaw": -70.0, "ElbowRoll": -30.0}
MIRRORED: Final = frozenset({"ShoulderRoll", "ElbowYaw", "ElbowRoll"})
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
TILT_LOOK: Final = {"left": "lowerLeft", "right": "lowerRight"}
TILT_DESCRIPTION: Final = (
    "LookInDirection lowerLeft / lowerRight toward the tilt's side (small and large alike): "
    "NAO has no head roll"
)


class MappingError(ValueError):
    """An action argument NAO has no mapping for (the message says which and why)."""


@dataclass(frozen=True, slots=True)
class Call:
    """One NAOqi call: ``service.method(*args)``."""

    service: str
    method: str
    args: tuple[Any, ...]


@dataclass(frozen=True, slots=True)
class Say:
    """``ALTextToSpeech.say(text)``."""

    text: str

    @property
    def seconds(self) -> float:
        """How long NAO takes to say it, at :data:`SPEECH_CHARS_PER_SECOND` (a timeout's basis, not a promise)."""
        return len(self.text) / SPEECH_CHARS_PER_SECOND

    def call(self) -> Call:
        return Call("ALTextToSpeech", "say", (self.text,))


@dataclass(frozen=True, slots=True)
class Move:
    """``ALMotion.angleInterpolation(names, [[a] …], [[seconds] …], True)``: one keyframe a joint."""

    names: tuple[str, ...]
    angles: tuple[float, ...]
    seconds: float

    def call(self) -> Call:
        angles = [[a] for a in self.angles]
        times = [[self.seconds] for _ in self.names]
        return Call("ALMotion", "angleInterpolation", (list(self.names), angles, times, True))


@dataclass(frozen=True, slots=True)
class Fade:
    """``ALLeds.fadeRGB(group, r, g, b, seconds)``."""

    group: str
    rgb: tuple[float, float, float]
    seconds: float

    def call(self) -> Call:
        return Call("ALLeds", "fadeRGB", (self.group, *self.rgb, self.seconds))


Command = Say | Move | Fade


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
    clamped = LIMITS.clamp_all(joints)
    return Move(tuple(clamped), tuple(clamped.values()), ARM_S)


def eyes(emotion: str) -> Fade:
    return Fade(FACE, _choose(EYES, emotion, "SetEyes emotion"), FADE_S)


def blink(shown: tuple[float, float, float]) -> tuple[Fade, Fade]:
    """A blink of the face LEDs: off, then back to ``shown`` (the colour they had)."""
    return Fade(FACE, OFF, BLINK_FADE_S), Fade(FACE, shown, BLINK_FADE_S)


def tilt_substitute(action: Action) -> Sequence[Action]:
    """What NAO does instead of ``TiltHead side amount`` (see the table)."""
    side = action.args[0] if action.args else None
    if not isinstance(side, str):
        raise MappingError(f"TiltHead needs a side, got {list(action.args)!r}")
    return (Action("LookInDirection", (_choose(TILT_LOOK, side, "TiltHead direction"),)),)


def _pointing(side: str, pitch: float, roll: float) -> dict[str, float]:
    """A straight arm with an open hand; ``side`` is ``L`` or ``R``; roll is the same for both arms."""
    elbow = -2.0 if side == "L" else 2.0  # the straightest each elbow goes
    # An arm points across the body only as far as it reaches (18°): by design, so no clamp warning.
    reach = LIMITS[f"{side}ShoulderRoll"].clamp(math.radians(roll))
    return {
        f"{side}ShoulderPitch": math.radians(pitch),
        f"{side}ShoulderRoll": reach,
        f"{side}ElbowYaw": 0.0,
        f"{side}ElbowRoll": math.radians(elbow),
        f"{side}WristYaw": 0.0,
        f"{side}Hand": 1.0,
    }


def _rest(side: str) -> dict[str, float]:
    sign = -1.0 if side == "R" else 1.0
    angles = {
        f"{side}{joint}": math.radians(sign * deg if joint in MIRRORED else deg)
        for joint, deg in REST_DEG.items()
    }
    return angles | {f"{side}WristYaw": 0.0, f"{side}Hand": REST_HAND}


def _choose(table: dict[str, T], value: str, what: str) -> T:
    if value not in table:
        raise MappingError(f"{what} {value!r} is not one of {', '.join(table)}")
    return table[value]

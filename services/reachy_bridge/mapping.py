"""Ontology actions → Reachy Mini poses: what the robot does for each action of a script. Pure: no HTTP.

A :class:`Pose` is everything a move commands at once: the head's orientation (roll, pitch, yaw), the
body's turn and the two antennas, in degrees in the robot's frame (``docs/robots/reachy-mini.md``):
x forward, y to the robot's left, z up, rotations right-handed, so positive yaw turns to the robot's
*left*, positive pitch looks *down*, positive roll tilts the head toward the robot's *right*; the head's
yaw is in the world frame (the body turning does not turn it). Antennas are ``(right, left)`` motor
angles, the daemon's order; awake, the daemon holds them at ``(-10, 10)``. Every move carries the whole
pose (the last commanded values for the parts an action leaves alone), and every value is clamped to the
documented ranges by the client (``client.LIMITS``) before it is sent.

| action | the pose it commands (degrees; kept: as last commanded) | move |
|---|---|---|
| ``LookInDirection d`` | head yaw +30 (…Left, ``left``) / 0 / −30 (…Right, ``right``), pitch −20 (``upper…``, ``up``) / 0 / +20 (``lower…``, ``down``), roll 0; body back to 0 (facing ahead); antennas kept | 0.6 s |
| ``TiltHead side amount`` | **native** (head roll): roll −10 small / −22 large to the robot's left, +10 / +22 to its right; gaze (pitch, yaw), body and antennas kept | 0.4 s |
| ``PointAt d arm`` | **by other means** (no arms): head and body turn toward ``d``: body yaw +30 (…Left, ``left``) / 0 / −30 (…Right, ``right``), head yaw +45 / 0 / −45, pitch −20 (upper row) / 0 / +20 (lower row); ``upwards`` pitch −25, ``straightOut`` 0, ``downwards`` +25, facing ahead; ``default`` (the arm's rest) faces ahead level, body 0. ``arm`` is not shown. Antennas kept | 0.8 s |
| ``SetEyes e`` | **by other means** (no eyes to light): antennas and a head motion, gaze yaw and body kept: happy antennas (−40, 40) pitch −10; confused (−35, 0) roll +15; thinking (−25, 25) pitch −15 roll −10; scared (0, 0) pitch +15; terrified (20, −20) pitch +25; love (−30, 30) pitch −5 roll −10; looking (−10, 10) pitch 0 roll 0; default (−10, 10) pitch 0 roll 0 | 0.5 s |
| ``Blink`` | **by other means** (no eyes to blink): an antenna twitch, both antennas 20° outward and back to where they were, everything else kept | 0.12 s out, 0.12 s back |
| ``SayText text`` | none: speech (``speech.py``: eSpeak NG on the host, played by the daemon) | its audio's length |
| ``Pause ms`` | none: the script runner waits | |

The look directions turn the head 30° as another robot's bridge does, with a smaller pitch: its pitch and roll share
one reach (the client keeps their combined tilt within 35°, and the head within 55° of the body's yaw),
so the values are chosen for every pose the table can make, one action after another, to stay inside it
(at most 25° of pitch with 22° of roll: a 33° tilt; the head at most 30° from the body). ``PointAt`` turns the body as far as the direction's side and the head
further, so the gaze leads, as a pointing arm would. The emotions' antenna poses: spread wide (happy,
love), drawn together (scared) or crossed (terrified), one drooping (confused); how they read on the
robot is to be seen on hardware.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Final, TypeVar

from shared.messages import Action

K = TypeVar("K", str, tuple[str, str])
V = TypeVar("V")

ANTENNAS_AWAKE: Final = (-10.0, 10.0)  # (right, left), as the daemon holds them after waking up


@dataclass(frozen=True, slots=True)
class Pose:
    """One whole target: head roll, pitch, yaw, body yaw (degrees), antennas (right, left) in degrees."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    body_yaw: float = 0.0
    antennas: tuple[float, float] = ANTENNAS_AWAKE


@dataclass(frozen=True, slots=True)
class Timing:
    """Each move's duration (s): what the daemon is told, and so when the move completes."""

    look: float = 0.6
    tilt: float = 0.4
    point: float = 0.8
    eyes: float = 0.5
    twitch: float = 0.12  # each half of an antenna twitch

    def scaled(self, scale: float) -> Timing:
        return Timing(*(getattr(self, f) * scale for f in ("look", "tilt", "point", "eyes", "twitch")))


LOOK: Final[dict[str, tuple[float, float]]] = {  # direction → (yaw toward the left, pitch down)
    "upperLeft": (30.0, -20.0),
    "up": (0.0, -20.0),
    "upperRight": (-30.0, -20.0),
    "left": (30.0, 0.0),
    "center": (0.0, 0.0),
    "right": (-30.0, 0.0),
    "lowerLeft": (30.0, 20.0),
    "down": (0.0, 20.0),
    "lowerRight": (-30.0, 20.0),
}
TILT: Final[dict[tuple[str, str], float]] = {
    ("left", "small"): -10.0,
    ("left", "large"): -22.0,
    ("right", "small"): 10.0,
    ("right", "large"): 22.0,
}
POINT: Final[dict[str, tuple[float, float, float]]] = {  # direction → (body yaw, head yaw, head pitch)
    "upperLeft": (30.0, 45.0, -20.0),
    "up": (0.0, 0.0, -20.0),
    "upperRight": (-30.0, -45.0, -20.0),
    "left": (30.0, 45.0, 0.0),
    "center": (0.0, 0.0, 0.0),
    "right": (-30.0, -45.0, 0.0),
    "lowerLeft": (30.0, 45.0, 20.0),
    "down": (0.0, 0.0, 20.0),
    "lowerRight": (-30.0, -45.0, 20.0),
    "upwards": (0.0, 0.0, -25.0),
    "straightOut": (0.0, 0.0, 0.0),
    "downwards": (0.0, 0.0, 25.0),
    "default": (0.0, 0.0, 0.0),
}
ARMS: Final = frozenset({"left", "right", "both"})
EYES: Final[dict[str, tuple[tuple[float, float], float, float]]] = {  # → (antennas, head pitch, head roll)
    "happy": ((-40.0, 40.0), -10.0, 0.0),
    "confused": ((-35.0, 0.0), 0.0, 15.0),
    "thinking": ((-25.0, 25.0), -15.0, -10.0),
    "scared": ((0.0, 0.0), 15.0, 0.0),
    "terrified": ((20.0, -20.0), 25.0, 0.0),
    "love": ((-30.0, 30.0), -5.0, -10.0),
    "looking": (ANTENNAS_AWAKE, 0.0, 0.0),
    "default": (ANTENNAS_AWAKE, 0.0, 0.0),
}
POINT_DESCRIPTION: Final = (
    "head and body orientation for PointAt: Reachy Mini has no arms, so the body turns toward the "
    "direction's side and the head further, looking where an arm would point (the arm is not shown)"
)
TWITCH_DEG: Final = 20.0  # how far each antenna flicks outward in a twitch
BLINK_DESCRIPTION: Final = (
    "an antenna twitch for Blink: Reachy Mini has no eyes to blink, so both antennas flick outward and back"
)
EYES_DESCRIPTION: Final = (
    "antenna pose and head motion for SetEyes: Reachy Mini has no eye lights, so each emotion is a pose "
    "of the two antennas with a head pitch and roll (the gaze's direction kept)"
)


class MappingError(ValueError):
    """An action argument Reachy Mini has no mapping for (the message says which and why)."""


def look(pose: Pose, direction: str) -> Pose:
    """``pose`` with the head turned toward ``direction``, level, the body facing ahead; antennas kept."""
    yaw, pitch = _choose(LOOK, direction, "LookInDirection direction")
    return replace(pose, roll=0.0, pitch=pitch, yaw=yaw, body_yaw=0.0)


def tilt(pose: Pose, side: str, amount: str) -> Pose:
    """``pose`` with the head rolled to the robot's ``side``, the gaze kept."""
    roll = _choose(TILT, (side, amount), "TiltHead direction and amount")
    return replace(pose, roll=roll)


def point(pose: Pose, direction: str, arm: str) -> Pose:
    """``pose`` with body and head turned toward ``direction`` (``arm`` checked, not shown)."""
    body, yaw, pitch = _choose(POINT, direction, "PointAt direction")
    if arm not in ARMS:
        raise MappingError(f"PointAt arm {arm!r} is not one of {', '.join(sorted(ARMS))}")
    return replace(pose, roll=0.0, pitch=pitch, yaw=yaw, body_yaw=body)


def eyes(pose: Pose, emotion: str) -> Pose:
    """``pose`` with the antennas and head pitch and roll of ``emotion``; gaze yaw and body kept."""
    antennas, pitch, roll = _choose(EYES, emotion, "SetEyes emotion")
    return replace(pose, antennas=antennas, pitch=pitch, roll=roll)


def twitch(pose: Pose) -> Pose:
    """``pose`` with both antennas flicked :data:`TWITCH_DEG` outward (right more negative, left more
    positive: apart, as the daemon's angles go)."""
    right, left = pose.antennas
    return replace(pose, antennas=(right - TWITCH_DEG, left + TWITCH_DEG))


def untwitch(pose: Pose, before: Pose, twitched: Pose) -> Pose:
    """``pose`` with the antennas back where they were ``before`` a twitch, if they are still where the
    twitch put them (else something since has set them, and that stays)."""
    return replace(pose, antennas=before.antennas) if pose.antennas == twitched.antennas else pose


def by_own_means(action: Action) -> Sequence[Action]:
    """The substitute of an action Reachy Mini does by other means: the action itself, which the
    driver performs with what the robot has (the capabilities say how)."""
    return (action,)


def _choose(table: Mapping[K, V], value: K, what: str) -> V:
    if value not in table:
        known = ", ".join(k if isinstance(k, str) else "/".join(k) for k in table)
        raise MappingError(f"{what} {value!r} is not one of {known}")
    return table[value]

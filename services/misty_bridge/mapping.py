"""The ontology's actions on Misty II: what each becomes in Misty's REST calls (pure; ``driver.py`` sends them).

Left and right are the robot's own throughout (Misty's API names them so: yaw +81 is its left, roll −40
tilts to its left, ``LeftArm`` is its left arm). The original system mirrored left/right for looking; this
table does not. Angles are degrees (Misty: pitch −40 up … 26 down, roll −40 … 40, yaw −81 … 81, arm −29 up,
0 forward, 90 down at rest), every one clamped to the robot's limits by the client before it is sent.

| ontology action | Misty calls | completes |
|---|---|---|
| ``SayText text`` | ``POST tts/speak {Text, Flush: false, UtteranceId}`` | on ``TextToSpeechComplete`` with that ``UtteranceId`` |
| ``LookInDirection d`` | ``POST head {Pitch, Roll: 0, Yaw, Duration: 0.6, Units: degrees}``, (pitch, yaw) by ``d``: upperLeft (−7, 17), up (−7, 0), upperRight (−7, −17), left (0, 17), center (0, 0), right (0, −17), lowerLeft (7, 17), down (7, 0), lowerRight (7, −17) | after ``Duration`` |
| ``TiltHead side amount`` | ``POST head {Pitch, Roll, Yaw, Duration: 0.4}``, pitch and yaw kept, roll: left small −8, left large −25, right small 8, right large 25 | after ``Duration`` |
| ``PointAt d arm`` | ``POST arms/set {LeftArmPosition, RightArmPosition, Duration: 0.8, Units: degrees}``, the named arm(s) (left, right, both) to the elevation of ``d``, the other kept: upwards −25; upperLeft, up, upperRight −15; straightOut, left, center, right 0; lowerLeft, down, lowerRight 35; downwards 45; default 90 (rest). Misty's arms only swing up and down, so a direction's left/right part is not shown by the arm | after ``Duration`` |
| ``SetEyes e`` | ``POST images/display {FileName, Alpha: 1}``: happy e_Admiration, confused e_ApprehensionConcerned, thinking e_Contempt, scared e_Fear, terrified e_Terror, love e_Love, looking e_ApprehensionConcerned, default e_DefaultContent (``.jpg``) | once Misty took it |
| ``Blink`` | ``POST images/display {FileName, Alpha: 1}`` with the blink image of the eyes shown (Misty's own default blink mapping: e_SystemBlinkLarge for e_Terror, e_SystemBlinkStandard for the others used here), then after 0.15 s the eyes shown again (the last ``SetEyes``'s, e_DefaultContent at first) | once the eyes are shown again |
| ``Pause ms`` | none: the script runner waits | after ``ms`` |
| stop speech / stop motion | ``POST tts/stop`` / ``POST halt`` | |

The look, tilt and eye values are the original system's (its Misty skill), with the frame fixed; its
mapping had no image for ``terrified``. Head and arm commands always carry every axis (the last commanded
pose for the others), so no firmware has to guess what a missing axis means. A head command sent while
the head still moves takes over from it on the robot; each still reports ``completed`` after its own
``Duration`` (Misty has no motion-complete event).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Final

LOOK: Final = {  # direction → (pitch, yaw)
    "upperLeft": (-7.0, 17.0),
    "up": (-7.0, 0.0),
    "upperRight": (-7.0, -17.0),
    "left": (0.0, 17.0),
    "center": (0.0, 0.0),
    "right": (0.0, -17.0),
    "lowerLeft": (7.0, 17.0),
    "down": (7.0, 0.0),
    "lowerRight": (7.0, -17.0),
}
TILT: Final = {
    ("left", "small"): -8.0,
    ("left", "large"): -25.0,
    ("right", "small"): 8.0,
    ("right", "large"): 25.0,
}
ARM_REST: Final = 90.0
POINT: Final = {  # direction → arm elevation
    "upwards": -25.0,
    **dict.fromkeys(("upperLeft", "up", "upperRight"), -15.0),
    **dict.fromkeys(("straightOut", "left", "center", "right"), 0.0),
    **dict.fromkeys(("lowerLeft", "down", "lowerRight"), 35.0),
    "downwards": 45.0,
    "default": ARM_REST,
}
EYES: Final = {
    "happy": "e_Admiration.jpg",
    "confused": "e_ApprehensionConcerned.jpg",
    "thinking": "e_Contempt.jpg",
    "scared": "e_Fear.jpg",
    "terrified": "e_Terror.jpg",
    "love": "e_Love.jpg",
    "looking": "e_ApprehensionConcerned.jpg",
    "default": "e_DefaultContent.jpg",
}
# Misty's own blink images (its default blink settings, GetBlinkSettings): the large one for wide-open
# eyes, the standard one for the rest; its eyes stay closed 100-200 ms, so a blink here takes 0.15 s.
BLINK_LARGE: Final = "e_SystemBlinkLarge.jpg"
BLINK_STANDARD: Final = "e_SystemBlinkStandard.jpg"
WIDE_EYES: Final = frozenset(
    f"e_{name}.jpg"
    for name in (
        "Amazement",
        "EcstacyStarryEyed",
        "JoyGoofy2",
        "Rage",
        "Rage3",
        "Rage4",
        "Surprise",
        "Terror",
        "Terror2",
        "TerrorLeft",
        "TerrorRight",
    )
)


# Misty's speaking rate, for an utterance's expected length (its completion bound, not its timing):
# about 150 words a minute; slower than measured speech, so that the bound errs long (verify on hardware)
SPEECH_CHARS_PER_SECOND: Final = 12.0


def speech_seconds(text: str) -> float:
    """How long Misty takes to say ``text`` (SSML tags take no time), at ``SPEECH_CHARS_PER_SECOND``."""
    return len(re.sub(r"<[^>]*>", "", text)) / SPEECH_CHARS_PER_SECOND


@dataclass(frozen=True, slots=True)
class Timing:
    """The ``Duration`` (s) of each motion: what Misty is told, and how long the bridge waits for it."""

    look: float = 0.6
    tilt: float = 0.4
    point: float = 0.8
    blink: float = 0.15  # how long the eyes stay closed


@dataclass(frozen=True, slots=True)
class HeadPose:
    pitch: float = 0.0
    roll: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class ArmsPose:
    left: float = ARM_REST
    right: float = ARM_REST


# ---- the table as functions (pure) -------------------------------------------------------------------
def look(pose: HeadPose, direction: str) -> HeadPose:
    """The head pose that looks toward ``direction``, level (roll 0)."""
    pitch, yaw = LOOK[direction]
    return HeadPose(pitch=pitch, roll=0.0, yaw=yaw)


def tilt(pose: HeadPose, side: str, amount: str) -> HeadPose:
    """``pose`` tilted to the robot's ``side``, gaze kept."""
    return replace(pose, roll=TILT[side, amount])


def point(arms: ArmsPose, direction: str, arm: str) -> ArmsPose:
    """``arms`` with the named arm(s) at ``direction``'s elevation."""
    elevation = POINT[direction]
    left = elevation if arm in ("left", "both") else arms.left
    right = elevation if arm in ("right", "both") else arms.right
    return ArmsPose(left=left, right=right)


def eyes(emotion: str) -> str:
    return EYES[emotion]


def blink(shown: str) -> str:
    """The image Misty blinks with while showing ``shown`` (its default blink mapping)."""
    return BLINK_LARGE if shown in WIDE_EYES else BLINK_STANDARD

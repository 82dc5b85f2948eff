"""What the simulated tangram user does moment to moment, as percepts for the reactive layer. Pure, seeded.

:class:`Signals` is stepped once per tick beside the :class:`~services.perception.simulated.Session`, with
where the session says the user looks (the ``gaze`` state: task, robot, away). Each tick gives at most one
:class:`Signal`, the fields of a ``Percept`` that changed:

- ``looking``: at the task, the user's eyes go between the loose pieces (``lowerLeft``), the work in front
  (``down``) and the picture card (``lowerRight``); looking away, somewhere off the table (``left``,
  ``right``, ``up``, ...); at the robot, ``robot``. Directions are in the robot's frame, the way the robot
  would turn to look where the user looks;
- ``speaking``: the user talks now and then, in turns of a few seconds (more often while looking at the
  robot), so there are pauses to acknowledge;
- ``face``: where the user's face is from the robot (yaw, pitch in degrees), drifting a little.

Its generator is its own (seeded from the session's seed), so adding it changes nothing the session does.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from shared.messages import Face

AT_TASK = ("lowerLeft", "down", "lowerRight")
AWAY = ("left", "right", "upperLeft", "upperRight", "up")
ROBOT = "robot"


@dataclass(frozen=True, slots=True)
class Signal:
    """The percept fields that changed this tick (None: unchanged)."""

    speaking: bool | None = None
    looking: str | None = None
    face: Face | None = None


@dataclass(frozen=True, slots=True)
class Habits:
    """How the simulated user's eyes, voice and head move: rates per second, lengths in seconds (so the
    user behaves alike whatever the tick rate)."""

    glance: float = 0.35  # the eyes move on, at the task or away
    talk: float = 0.12  # a turn of speech begins
    talk_to_robot: float = 0.6  # ... while looking at the robot
    turn_s: tuple[float, float] = (1.0, 4.0)  # how long a turn of speech lasts
    move_head: float = 0.2  # the face moves
    face_spread: float = 8.0  # degrees of yaw the face wanders (one standard deviation)


class Signals:
    """One simulated user's percepts; :meth:`step` once per tick (``period_s`` apart) with the session's gaze."""

    def __init__(self, seed: int, period_s: float = 0.5, habits: Habits | None = None) -> None:
        self.habits = habits or Habits()
        self.period_s = period_s
        self._rng = random.Random(f"signals {seed}")
        self._looking: str | None = None
        self._speaking = False
        self._talk_left = 0
        self._face = Face(yaw=0.0, pitch=0.0)
        self._ticks = 0

    def step(self, gaze: str) -> Signal | None:
        """The next tick, with the user's gaze (task, robot, away): what changed, or None."""
        self._ticks += 1
        if self._ticks == 1:
            self._looking = self._look(gaze)
            return Signal(speaking=False, looking=self._looking, face=self._face)
        looking = self._next_look(gaze)
        speaking = self._next_speech(gaze)
        face = self._next_face()
        if looking is None and speaking is None and face is None:
            return None
        return Signal(speaking=speaking, looking=looking, face=face)

    def _next_look(self, gaze: str) -> str | None:
        want = ROBOT if gaze == ROBOT else AT_TASK if gaze == "task" else AWAY
        moved = self._looking not in want if isinstance(want, tuple) else self._looking != want
        if moved or (isinstance(want, tuple) and self._chance(self.habits.glance)):
            looking = self._look(gaze)
            if looking != self._looking:
                self._looking = looking
                return looking
        return None

    def _look(self, gaze: str) -> str:
        if gaze == ROBOT:
            return ROBOT
        return self._rng.choice(AT_TASK if gaze == "task" else AWAY)

    def _next_speech(self, gaze: str) -> bool | None:
        h = self.habits
        if self._speaking:
            self._talk_left -= 1
            if self._talk_left <= 0:
                self._speaking = False
                return False
            return None
        if self._chance(h.talk_to_robot if gaze == ROBOT else h.talk):
            turn = self._rng.uniform(*h.turn_s)
            self._speaking, self._talk_left = True, max(1, round(turn / self.period_s))
            return True
        return None

    def _chance(self, per_second: float) -> bool:
        """Whether something that happens ``per_second`` times a second on average happens this tick."""
        return self._rng.random() < 1 - math.exp(-per_second * self.period_s)

    def _next_face(self) -> Face | None:
        h = self.habits
        if not self._chance(h.move_head):
            return None
        yaw = max(-40.0, min(40.0, self._rng.gauss(0.0, h.face_spread)))
        pitch = max(-30.0, min(30.0, self._rng.gauss(-4.0, 4.0)))
        self._face = Face(yaw=round(yaw, 1), pitch=round(pitch, 1))
        return self._face

"""The reactive layer as a pure state machine: percepts and ticks in, the reactions to send out.

:class:`Reactions` keeps what the user is doing as the percepts say it (speaking or not and since when,
where they look, where their face is) and, per rule, when it last fired. Each percept
(:meth:`Reactions.observe`) or tick (:meth:`Reactions.tick`) gives the rules it fires, in file order:

- ``gaze`` / ``mutual-gaze``: ``looking`` changed, to a direction / to the robot;
- ``speech-pause``: ``speaking`` went from true to false after at least ``min-speech-s`` of speech;
- ``speaking``: the user has spoken ``after-s`` without a pause (a tick; again every ``after-s``);
- ``idle``: no reaction moved the head for ``after-s`` (a tick); an idle rule held back by its limits
  waits another ``after-s`` before it tries again (each idle rule on its own clock).

A rule that fires reacts only if its refractory time has passed since its last reaction and it had fewer
than ``max-per-minute`` in the last 60 s; otherwise it is counted as suppressed (:attr:`Reactions.suppressed`).
Its alternative is drawn from a seeded generator, so the same seed and the same calls give the same
reactions. Time is a number of seconds passed in (``now``): tests need no clock and no bus.
"""

from __future__ import annotations

import random
from collections import Counter, deque
from dataclasses import dataclass, field

from services.reactive.rules import ROBOT, Rule, Rules
from shared.messages import Action, Face

HEAD: frozenset[str] = frozenset({"LookInDirection", "TiltHead"})
WINDOW_S = 60.0


@dataclass(frozen=True, slots=True)
class Reaction:
    """What to send: the rule, its behaviour, the actions (filled in) and how a busy robot treats them."""

    rule: Rule
    actions: tuple[Action, ...]

    @property
    def moves_head(self) -> bool:
        return any(a.name in HEAD for a in self.actions)


@dataclass(slots=True)
class _User:
    speaking: bool = False
    speech_since: float | None = None  # when the current speech began
    spoken_at: float | None = (
        None  # when a `speaking` rule last counted from (speech start, or its last firing)
    )
    looking: str | None = None
    face: Face | None = None


@dataclass(slots=True)
class _Fired:
    last: float = float("-inf")
    times: deque[float] = field(default_factory=deque)


class Reactions:
    """The reactive layer's state: feed it percepts and ticks, send what it returns."""

    def __init__(self, rules: Rules, seed: int = 0) -> None:
        self.rules = rules
        self._rng = random.Random(seed)
        self._user = _User()
        self._fired = {r.name: _Fired() for r in rules.rules}
        self._head_at: float | None = None  # the last reaction that moved the head (or the start)
        self._idle_retry: dict[str, float] = {}  # idle rule → when it was last held back
        self.suppressed: Counter[str] = Counter()  # rule → reactions held back by rate or refractory time
        self.reacted: Counter[str] = Counter()

    def observe(
        self,
        *,
        now: float,
        speaking: bool | None = None,
        looking: str | None = None,
        face: Face | None = None,
    ) -> list[Reaction]:
        """Take one percept (the fields it says); the reactions it calls for."""
        user, fired = self._user, []
        if self._head_at is None:
            self._head_at = now
        if face is not None:
            user.face = face
        if (
            looking is not None
            and looking != user.looking
            and (looking == ROBOT or looking in self.rules.look_directions)
        ):
            user.looking = looking
            fired.append("mutual-gaze" if looking == ROBOT else "gaze")
        if speaking is not None and speaking != user.speaking:
            if speaking:
                user.speech_since = user.spoken_at = now
            else:
                spoke = now - user.speech_since if user.speech_since is not None else 0.0
                fired.append(("speech-pause", spoke))
                user.speech_since = user.spoken_at = None
            user.speaking = speaking
        reactions: list[Reaction] = []
        for rule in self.rules.rules:
            for trigger in fired:
                name, spoke = trigger if isinstance(trigger, tuple) else (trigger, None)
                if rule.on != name or (spoke is not None and spoke < rule.min_speech_s):
                    continue
                reaction = self._react(rule, now)
                if reaction is not None:
                    reactions.append(reaction)
        return reactions

    def tick(self, now: float) -> list[Reaction]:
        """Check the timed rules (``speaking``, ``idle``); the reactions due."""
        user, reactions = self._user, []
        if self._head_at is None:
            self._head_at = now
        for rule in self.rules.rules:
            if rule.on == "speaking" and user.speaking and user.spoken_at is not None:
                if now - user.spoken_at >= rule.after_s:
                    user.spoken_at = now
                    reaction = self._react(rule, now)
                    if reaction is not None:
                        reactions.append(reaction)
            elif rule.on == "idle" and now - self._quiet_since(rule) >= rule.after_s:
                reaction = self._react(rule, now)
                if reaction is not None:
                    reactions.append(reaction)
                else:  # held back: this rule tries again after another quiet spell (the others keep theirs)
                    self._idle_retry[rule.name] = now
        return reactions

    # ---- inside --------------------------------------------------------------------------------------
    def _quiet_since(self, rule: Rule) -> float:
        assert self._head_at is not None
        return max(self._head_at, self._idle_retry.get(rule.name, float("-inf")))

    def _react(self, rule: Rule, now: float) -> Reaction | None:
        fired = self._fired[rule.name]
        while fired.times and now - fired.times[0] >= WINDOW_S:
            fired.times.popleft()
        if now - fired.last < rule.refractory_s or len(fired.times) >= rule.max_per_minute:
            self.suppressed[rule.name] += 1
            return None
        fired.last = now
        fired.times.append(now)
        steps = rule.alternatives[self._rng.randrange(len(rule.alternatives))]
        reaction = Reaction(rule, tuple(self._action(name, args) for name, args in steps))
        if reaction.moves_head:
            self._head_at = now
        self.reacted[rule.name] += 1
        return reaction

    def _action(self, name: str, args: tuple[str | int, ...]) -> Action:
        return Action(name, tuple(self._fill(a) for a in args))

    def _fill(self, arg: str | int) -> str | int:
        if arg == "{looking}":
            return self._user.looking or "center"
        if arg == "{face}":
            return face_direction(self._user.face)
        if isinstance(arg, str) and arg.startswith("@"):
            wordings = self.rules.phrases[arg[1:]]
            return wordings[self._rng.randrange(len(wordings))]
        return arg


def face_direction(face: Face | None, *, side_deg: float = 12.0, level_deg: float = 10.0) -> str:
    """The look direction toward a face (``center`` when none is known): beyond ``side_deg`` of yaw to
    one side, beyond ``level_deg`` of pitch up or down."""
    if face is None:
        return "center"
    column = "Left" if face.yaw > side_deg else "Right" if face.yaw < -side_deg else ""
    row = "lower" if face.pitch > level_deg else "upper" if face.pitch < -level_deg else ""
    if not row:
        return column.lower() or "center"
    if not column:
        return "down" if row == "lower" else "up"
    return f"{row}{column}"

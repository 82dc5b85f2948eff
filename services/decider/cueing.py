"""Graded cueing as a pure state machine: state updates and idle moments in, the intent to publish out.

:class:`Cueing` keeps the state the perception sources report (a descriptor's latest value; a source's
clear removes only the value that source set), the level of help, and how many errors and successes came
in a row. For each update (:meth:`Cueing.observe`) or idle check (:meth:`Cueing.tick`) the first
situation of the rules that matches decides:

1. its ``counts`` moves the level: an ``error`` answered when ``errors-to-step-up`` errors were already
   answered at this level raises it one step (1→2→3→4); ``successes-to-step-down`` successes in a row
   lower it one step; ``reset`` returns to the start level;
2. then, unless a ``cooldown-s`` silences it, its intent goes out at the resulting level as a
   :class:`Decision`.

Each update that sets a task descriptor is one observation: perception sends one when something happens
on the table (a piece placed, a mistake made), so the same error reported twice is two errors.

Time is a number of seconds passed in (``now``), so tests need no clock and no bus.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from services.decider.rules import IDLE, Rules, Situation, Spelling
from shared.messages import StateValue


@dataclass(frozen=True, slots=True)
class Decision:
    """An intent to publish: what situation called for it and at which level of help.

    ``conditions`` are the intent's condition overrides: the ``level`` chosen, and the facts of the update
    that triggered it, so the planner plans against what the decider saw.
    """

    situation: str
    intent: str
    level: int
    previous_level: int
    priority: int
    conditions: dict[str, StateValue]


class Cueing:
    """The decider's state: feed it updates and idle ticks, publish what it decides."""

    def __init__(self, rules: Rules) -> None:
        self.rules = rules
        self.level = rules.start
        self._errors = 0  # errors answered at the current level, in a row
        self._successes = 0  # successes in a row
        self._state: dict[str, tuple[str, StateValue]] = {}  # descriptor → (source, symbol)
        self._active_at: float | None = None  # the last task activity
        self._idle_at: float | None = None  # the last idle situation of this idle period
        self._spoke_at = -math.inf

    def value(self, descriptor: str) -> StateValue | None:
        """A descriptor's current value as a symbol: the latest reported, else its ontology default."""
        held = self._state.get(descriptor)
        return held[1] if held is not None else self.rules.defaults.get(descriptor)

    def observe(
        self, facts: Mapping[str, StateValue], cleared: Iterable[str] = (), *, source: str = "", now: float
    ) -> Decision | None:
        """Take one state update from ``source``; the intent it calls for, if any."""
        spelled = {d: self.rules.symbol(d, v) for d, v in facts.items()}
        before = {d: self.value(d) for d in spelled}
        self._apply(source, spelled, cleared)
        if self.rules.activity & spelled.keys():
            self._active_at, self._idle_at = now, None
        for situation in self.rules.situations:
            if situation.on in spelled and self._matches(situation, spelled[situation.on], before):
                trigger = {d: v for d, v in facts.items() if d != "level"}
                return self._decide(situation, now, trigger)
        return None

    def tick(self, now: float) -> Decision | None:
        """Check for idleness: once per ``idle-s`` without task activity, the first idle situation that holds."""
        if self._active_at is None:
            return None  # no task under way yet
        since = max(self._active_at, self._idle_at if self._idle_at is not None else -math.inf)
        if now - since < self.rules.idle_s:
            return None
        self._idle_at = now
        for situation in self.rules.situations:
            if situation.on == IDLE and self._holds(situation.while_):
                return self._decide(situation, now, {})
        return None

    # ---- inside --------------------------------------------------------------------------------------
    def _apply(self, source: str, facts: Mapping[str, StateValue], cleared: Iterable[str]) -> None:
        for d in cleared:
            held = self._state.get(d)
            if held is not None and held[0] == source:
                del self._state[d]
        for d, v in facts.items():
            self._state[d] = (source, v)

    def _matches(
        self, situation: Situation, value: StateValue, before: Mapping[str, StateValue | None]
    ) -> bool:
        previous = before[situation.on]
        if situation.values and value not in situation.values:
            return False
        if situation.after and previous not in situation.after:
            return False
        if situation.changed and previous == value:
            return False
        return self._holds(situation.while_)

    def _holds(self, conditions: Mapping[str, tuple[Spelling, ...]]) -> bool:
        return all(self.value(d) in allowed for d, allowed in conditions.items())

    def _decide(self, situation: Situation, now: float, trigger: dict[str, StateValue]) -> Decision | None:
        previous = self.level
        self._count(situation.counts)
        if now - self._spoke_at < situation.cooldown_s:
            return None
        self._spoke_at = now
        return Decision(
            situation=situation.name,
            intent=situation.intent,
            level=self.level,
            previous_level=previous,
            priority=situation.priority,
            conditions={**trigger, "level": self.level},
        )

    def _count(self, counts: str) -> None:
        if counts == "error":
            self._successes = 0
            if self._errors >= self.rules.errors_to_step_up and self._step(+1):
                self._errors = 0
            self._errors += 1
        elif counts == "success":
            self._errors = 0
            self._successes += 1
            if self._successes >= self.rules.successes_to_step_down:
                self._step(-1)
                self._successes = 0
        elif counts == "reset":
            self.level, self._errors, self._successes = self.rules.start, 0, 0

    def _step(self, direction: int) -> bool:
        """Move the level one step up (+1) or down (-1) the ontology's levels; False at the end."""
        levels = self.rules.levels
        at = levels.index(self.level) + direction
        if not 0 <= at < len(levels):
            return False
        self.level = levels[at]
        return True

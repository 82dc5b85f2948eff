"""A simulated tangram session: a seeded user who builds the figure, makes mistakes, pauses and reacts.

:class:`Session` is a pure model, stepped once per tick (:meth:`Session.step`). Each tick gives at most
one :class:`Observation`, the state update a tangram perception would publish when something happens:

- the user's rapport, affect and gaze first; then a warm-up (``task-state = unstarted`` with
  ``script-step`` 1 to 6) unless the temperament skips it, and the task starts;
- the user tries to place the seven pieces in a shuffled order; a right placement moves the task on
  (``on-track``, ``almost-done`` with five placed, ``done``) with ``next-move = <piece> keep``; a wrong one
  reports the fix as ``next-move = <piece> <move> [<target>]`` (every move of the ontology's
  ``move-kind``, with a target of the type it takes) and a ``task-state`` of ``error``, or of the
  problem it is (``missing-piece``, ``not-touching``, ``not-flat``, ``on-paper``, ``picture-hidden``);
  each further try at a wrong piece either fixes it or reports the error again;
- errors in a row may turn the user's affect negative, a success turns it back; the user pauses at
  times (an idle period, often looking away);
- what the robot does matters (:meth:`Session.hear`): the user looks at the robot, is more likely to fix
  an error after help (instruct, redirect, inform, ...), cheers up after encouragement, and at times
  thanks the robot for a confirmation.

The same seed and the same calls give the same observations. Every value comes from the ontology.

Reactions wait in a queue of at most :data:`MAX_QUEUED` ticks; a reaction that finds it full makes room by
dropping the oldest waiting tick, counted in :attr:`Session.dropped`. So a user sent scripts faster than
the ticks go reacts to the latest of them, and stops reacting soon after the scripts stop (an unbounded
queue kept the user reacting for minutes after a load).
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass, field

from shared import ontology as onto
from shared.messages import StateValue

WARM_UP_STEPS = 6
ALMOST_DONE = 5  # pieces placed from which the figure is almost done
HELP = frozenset({"instruct", "redirect", "inform", "reconcile-belief", "offer-help"})
ENCOURAGEMENT = frozenset({"persist", "reassure", "confirm", "celebrate"})
PRAISE = frozenset({"confirm", "celebrate"})
LAYOUT_PROBLEMS = ("not-flat", "on-paper")
_QUIET = None  # a queued tick on which nothing new happens
MAX_QUEUED = 64  # ticks of reactions waiting; a new one drops the oldest (at 10 ticks/s: 6.4 s of them)


@dataclass(frozen=True, slots=True)
class Observation:
    """A state update: ``facts`` set, descriptors ``cleared``, and a ``note`` of what happened (for logs)."""

    facts: dict[str, StateValue]
    cleared: tuple[str, ...] = ()
    note: str = ""


@dataclass(frozen=True, slots=True)
class Temperament:
    """How the simulated user behaves: chances per tick or per attempt, lengths in ticks."""

    act: float = 0.2  # per tick: the user tries a placement
    correct: float = 0.65  # a new piece goes in right
    fix: float = 0.4  # a try at a wrong piece fixes it
    helped_fix: float = 0.8  # ... on the tries right after the robot helped
    helped_tries: int = 2
    idle: float = 0.03  # per tick: the user stops to think
    idle_ticks: tuple[int, int] = (10, 50)
    look_away: float = 0.5  # an idle period has the user look away
    frustration: int = 2  # errors in a row from which affect may turn negative
    frustrated: float = 0.6
    frustration_ticks: int = 6  # ticks from the error to the frustration showing
    cheered: float = 0.6  # encouragement turns negative affect positive
    thanks: float = 0.15  # the user thanks the robot for a confirmation
    warm_up_ticks: int = 10  # ticks per warm-up step, time for the robot to do it (0: no warm-up)


@dataclass(slots=True)
class _Mistake:
    piece: str
    move: str
    status: str

    @property
    def fact(self) -> str:
        return f"{self.piece} {self.move}"


@dataclass(slots=True)
class _User:
    affect: str = "positive"
    gaze: str = "task"
    errors_in_row: int = 0
    helped: int = 0  # tries left that the robot's help makes easier
    idle_left: int = 0


@dataclass
class Session:
    """One simulated user building one tangram figure; :meth:`step` once per tick."""

    seed: int
    temperament: Temperament = field(default_factory=Temperament)
    ontology: onto.Ontology = field(default_factory=onto.load)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        self._pieces = list(self.ontology.symbols("piece"))
        self._rng.shuffle(self._pieces)
        self._moves = {v.symbol: v.takes for v in self.ontology.vocabulary_by_name["move-kind"].values}
        self._placed = 0
        self._mistake: _Mistake | None = None
        self._user = _User()
        self._queue: deque[Observation | None] = deque()
        self.dropped = 0  # queued ticks dropped, oldest first, to keep the queue within MAX_QUEUED
        self._tick = 0
        self._started = self.temperament.warm_up_ticks <= 0
        self._step = 1  # the warm-up step shown last
        self._wait = self.temperament.warm_up_ticks  # ticks until the next one
        self.finished = False

    @property
    def gaze(self) -> str:
        """Where the user looks now (task, robot, away), as perception last reported it."""
        return self._user.gaze

    # ---- stepping ------------------------------------------------------------------------------------
    def step(self) -> Observation | None:
        """The next tick: what perception sees change, or None."""
        self._tick += 1
        if self._tick == 1:
            return self._shown(self._opening())
        if not self._started:  # the warm-up keeps its pace, whatever the user does meanwhile
            due = self._warm_up()
            if due is not None:
                return self._shown(due)
        if self._queue:
            return self._shown(self._follow_up(self._queue.popleft()))
        return self._shown(self._act())

    def hear(self, intent: str) -> None:
        """The robot just expressed ``intent``: the user looks at it, and may take it to heart."""
        t, user = self.temperament, self._user
        if intent in HELP:
            user.helped = t.helped_tries
        if intent in ENCOURAGEMENT and user.affect == "negative" and self._rng.random() < t.cheered:
            self._queued(self._affect("positive", f"cheered up by {intent}"))
        if intent in PRAISE and self._rng.random() < t.thanks:
            self._queued(Observation({"utterance": "thanks"}, note="thanks the robot"))
            self._queued(Observation({}, ("utterance",), note="quiet again"))
        if user.gaze != "robot":
            self._queued(self._look("robot"), _QUIET, _QUIET, self._look("task"))

    def _queued(self, *ticks: Observation | None) -> None:
        """Queue ``ticks`` after those waiting, dropping (and counting) the oldest beyond MAX_QUEUED."""
        for tick in ticks:
            if len(self._queue) >= MAX_QUEUED:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append(tick)

    def _act(self) -> Observation | None:
        if not self._started or self.finished:
            return None
        if self._user.idle_left:
            return self._idling()
        if self._rng.random() < self.temperament.idle:
            return self._pause()
        if self._rng.random() < self.temperament.act:
            return self._attempt()
        return None

    def _shown(self, obs: Observation | None) -> Observation | None:
        """Track what the user visibly is (gaze, affect) from what perception reports."""
        if obs is not None:
            self._user.gaze = str(obs.facts.get("gaze", self._user.gaze))
            self._user.affect = str(obs.facts.get("affect", self._user.affect))
        return obs

    def _follow_up(self, obs: Observation | None) -> Observation | None:
        """A queued reaction, less what already holds (two reactions may queue the same look)."""
        if obs is None:
            return None
        held = {"gaze": self._user.gaze, "affect": self._user.affect}
        facts = {k: v for k, v in obs.facts.items() if held.get(k) != v}
        return Observation(facts, obs.cleared, obs.note) if facts or obs.cleared else None

    # ---- phases --------------------------------------------------------------------------------------
    def _opening(self) -> Observation:
        rapport = self._rng.choice(list(self.ontology.symbols("rapport-level")))
        facts: dict[str, StateValue] = {"rapport": rapport, "affect": "positive", "gaze": "task"}
        if self._started:  # no task-state yet: starting is no progress, the first placement is
            return Observation(facts, note="the task begins")
        return Observation({**facts, "task-state": "unstarted", "script-step": 1}, note="warm-up step 1")

    def _warm_up(self) -> Observation | None:
        self._wait -= 1
        if self._wait > 0:
            return None
        self._wait = self.temperament.warm_up_ticks
        self._step += 1
        if self._step <= WARM_UP_STEPS:
            return Observation({"script-step": self._step}, note=f"warm-up step {self._step}")
        self._started = True
        return Observation({"task-state": "on-track"}, ("script-step",), note="the task begins")

    def _idling(self) -> Observation | None:
        self._user.idle_left -= 1
        if self._user.idle_left == 0 and self._user.gaze == "away":
            return self._look("task")
        return None

    def _pause(self) -> Observation | None:
        low, high = self.temperament.idle_ticks
        self._user.idle_left = self._rng.randint(low, high)
        if self._rng.random() < self.temperament.look_away:
            return self._look("away")
        return None

    # ---- attempts ------------------------------------------------------------------------------------
    def _attempt(self) -> Observation:
        t, user = self.temperament, self._user
        helped = user.helped > 0
        user.helped = max(0, user.helped - 1)
        if self._mistake is None:
            if self._rng.random() < t.correct:
                return self._success(self._pieces[self._placed], "placed")
            self._mistake = self._new_mistake(self._pieces[self._placed], first=True)
            return self._error("mistake")
        if self._rng.random() < (t.helped_fix if helped else t.fix):
            piece, self._mistake = self._mistake.piece, None
            return self._success(piece, "fixed")
        if self._rng.random() < 0.3:  # tries something else that is wrong too
            self._mistake = self._new_mistake(self._mistake.piece, first=False)
        return self._error("still wrong")

    def _success(self, piece: str, how: str) -> Observation:
        self._placed += 1
        user = self._user
        user.errors_in_row = 0
        if user.affect == "negative":
            self._queued(self._affect("positive", "pleased with the progress"))
        if self._placed == len(self._pieces):
            self.finished = True
            return Observation({"task-state": "done"}, ("next-move",), note=f"{how} {piece}: done")
        status = "almost-done" if self._placed >= ALMOST_DONE else "on-track"
        facts = {"task-state": status, "next-move": f"{piece} keep"}
        return Observation(facts, note=f"{how} {piece} ({self._placed}/{len(self._pieces)})")

    def _error(self, how: str) -> Observation:
        mistake, user, t = self._mistake, self._user, self.temperament
        assert mistake is not None
        user.errors_in_row += 1
        if (
            user.affect == "positive"
            and user.errors_in_row >= t.frustration
            and self._rng.random() < t.frustrated
        ):
            # frustration shows a moment later, while the user stops to take in the failure
            self._queued(*[_QUIET] * t.frustration_ticks)
            self._queued(self._affect("negative", f"{user.errors_in_row} errors in a row"))
        facts = {"task-state": mistake.status, "next-move": mistake.fact}
        return Observation(facts, note=f"{how}: {mistake.status}, needs {mistake.fact}")

    def _new_mistake(self, piece: str, *, first: bool) -> _Mistake:
        """A wrong placement of ``piece``: the move that fixes it and the task state it shows as.

        Only a first try can miss the piece itself (``find``): a piece tried again is on the table.
        """
        if self._rng.random() < 0.15:
            problems = LAYOUT_PROBLEMS + (("picture-hidden",) if self._placed == 0 else ())
            return _Mistake(piece, "check", self._rng.choice(problems))
        unfit = {"keep"} if first else {"keep", "find"}
        move = self._rng.choice([m for m in self._moves if m not in unfit])
        target = self._target(piece, self._moves[move])
        status = "error"
        if move == "find":
            status = "missing-piece"
        elif move.startswith("connect") and self._rng.random() < 0.5:
            status = "not-touching"
        return _Mistake(piece, f"{move} {target}" if target else move, status)

    def _target(self, piece: str, takes: str) -> str | None:
        if takes == "nothing":
            return None
        choices = [s for s in self.ontology.symbols(takes) if s not in (piece, "center", "nothing")]
        return self._rng.choice(choices)

    # ---- the user's look and mood ----------------------------------------------------------------------
    def _look(self, where: str) -> Observation:
        return Observation({"gaze": where}, note=f"looks at {where}" if where != "away" else "looks away")

    def _affect(self, valence: str, why: str) -> Observation:
        return Observation({"affect": valence}, note=why)

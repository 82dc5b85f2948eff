"""A simulated tea session: a seeded user who makes a cup of tea step by step, slips, waits and reacts.

:class:`TeaSession` is the tangram :class:`~services.perception.simulated.Session` with the task swapped:
the opening, the warm-up (the introduction), the user's look and mood, idling and how the user hears the
robot are the tangram session's own; what an attempt is and what it shows is the routine's:

- the steps come in the ontology's order (``tea-step`` vocabulary); ``tea-step`` names the step due, an
  attempt at it either does it (the next step is due; ``task-state`` ``on-track``, ``almost-done`` for
  the last two, ``done`` at the end) or slips: ``task-state = error`` with a ``step-fault`` (``skipped``:
  a later step instead; ``twice``: the previous step again) until a further try fixes it;
- a step may need an item that is not at hand (``needed-item = <item> <place>``) until the user fetches it;
- boiling and steeping take time: after those steps ``task-state`` is ``waiting`` for a while, and an
  impatient user may act before the wait is over (``step-fault = too-soon``, the timed step named).

The same seed and the same calls give the same observations. Every value comes from the ontology.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from services.perception.simulated import Observation, Session, Temperament
from shared.messages import StateValue

TIMED = frozenset({"boil-kettle", "steep-tea"})  # steps after which the user must wait
# An item a step needs, and where it is kept when it is not at hand.
NEEDS = {
    "fill-kettle": ("kettle", "counter"),
    "get-cup": ("cup", "cupboard"),
    "add-teabag": ("teabag", "cupboard"),
    "remove-teabag": ("spoon", "drawer"),
    "add-milk": ("milk", "fridge"),
}
ALMOST_DONE = 2  # steps left from which the tea is almost done


@dataclass(frozen=True, slots=True)
class TeaTemperament(Temperament):
    """The tangram user's temperament, and the routine's own chances and lengths."""

    missing: float = 0.25  # a step's item is not at hand on the first try
    wait_ticks: tuple[int, int] = (6, 14)  # ticks the kettle takes to boil, the tea to steep
    impatient: float = 0.06  # per tick of a wait: the user acts before it is over


@dataclass
class TeaSession(Session):
    """One simulated user making one cup of tea; :meth:`step` once per tick."""

    temperament: Temperament = field(default_factory=TeaTemperament)

    def __post_init__(self) -> None:
        super().__post_init__()
        self._steps = list(self.ontology.symbols("tea-step"))
        self._due = 0  # index of the step due
        self._fault: str | None = None  # the slip waiting for a fix
        self._missing: str | None = None  # the step whose item is not at hand
        self._wait_left = 0
        self._checked: set[str] = set()  # steps whose item was looked for already

    @property
    def _tea(self) -> TeaTemperament:
        t = self.temperament
        return t if isinstance(t, TeaTemperament) else TeaTemperament()

    # ---- the introduction and the start: the tangram session's, with the first step due ------------------
    def _opening(self) -> Observation:
        shown = super()._opening()
        if self._started:
            return Observation({**shown.facts, "tea-step": self._steps[0]}, note="the routine begins")
        return shown

    def _warm_up(self) -> Observation | None:
        shown = super()._warm_up()
        if shown is not None and self._started:
            return Observation(
                {**shown.facts, "tea-step": self._steps[0]}, shown.cleared, "the routine begins"
            )
        return shown

    # ---- the routine ---------------------------------------------------------------------------------
    def _act(self) -> Observation | None:
        if self._wait_left and self._started and not self.finished:
            return self._waiting()
        return super()._act()

    def _waiting(self) -> Observation | None:
        self._wait_left -= 1
        timed = self._steps[self._due - 1]
        if self._wait_left == 0:
            return Observation({"task-state": self._status()}, note=f"{timed} is over")
        if self._fault is None and self._rng.random() < self._tea.impatient:
            self._wait_left = 0
            return self._slip("too-soon", timed, f"acts before {timed} is over")
        return None

    def _attempt(self) -> Observation:
        t, user = self._tea, self._user
        helped = user.helped > 0
        user.helped = max(0, user.helped - 1)
        step = self._steps[self._due]
        if self._missing is not None:
            if self._rng.random() < (t.helped_fix if helped else t.fix):
                self._missing = None
                item, _ = NEEDS[step]
                return Observation({"task-state": "on-track"}, ("needed-item",), note=f"fetches the {item}")
            return self._error_shown(
                Observation({"task-state": "error"}, note=f"still looking for the {NEEDS[step][0]}")
            )
        if self._fault is not None:
            if self._rng.random() < (t.helped_fix if helped else t.fix):
                self._fault = None
                facts = {"task-state": self._status(), "tea-step": step}
                return Observation(facts, ("step-fault",), note=f"back on {step}")
            return self._error_shown(Observation({"task-state": "error"}, note="still off the routine"))
        if step in NEEDS and step not in self._checked:
            self._checked.add(step)
            if self._rng.random() < t.missing:
                self._missing = step
                item, place = NEEDS[step]
                facts = {"task-state": "error", "needed-item": f"{item} {place}"}
                return self._error_shown(Observation(facts, note=f"no {item} at hand (in the {place})"))
        if self._rng.random() < t.correct:
            return self._done_step(step)
        fault = "twice" if self._due > 0 and self._rng.random() < 0.4 else "skipped"
        return self._slip(fault, step, f"{fault} instead of {step}")

    def _done_step(self, step: str) -> Observation:
        self._due += 1
        user = self._user
        user.errors_in_row = 0
        if user.affect == "negative":
            self._queued(self._affect("positive", "pleased with the progress"))
        if self._due == len(self._steps):
            self.finished = True
            return Observation({"task-state": "done"}, ("tea-step",), note=f"{step}: the tea is made")
        facts: dict[str, StateValue] = {"tea-step": self._steps[self._due], "task-state": self._status()}
        if step in TIMED:
            low, high = self._tea.wait_ticks
            self._wait_left = self._rng.randint(low, high)
            facts["task-state"] = "waiting"
        return Observation(facts, note=f"{step} done ({self._due}/{len(self._steps)})")

    def _slip(self, fault: str, step: str, note: str) -> Observation:
        self._fault = fault
        facts = {"task-state": "error", "step-fault": fault, "tea-step": step}
        return self._error_shown(Observation(facts, note=note))

    def _error_shown(self, shown: Observation) -> Observation:
        """An error: counted toward the user's frustration, as in the tangram session."""
        user, t = self._user, self.temperament
        user.errors_in_row += 1
        if (
            user.affect == "positive"
            and user.errors_in_row >= t.frustration
            and self._rng.random() < t.frustrated
        ):
            self._queued(*[None] * t.frustration_ticks)
            self._queued(self._affect("negative", f"{user.errors_in_row} errors in a row"))
        return shown

    def _status(self) -> str:
        return "almost-done" if len(self._steps) - self._due <= ALMOST_DONE else "on-track"

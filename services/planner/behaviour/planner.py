"""The behaviour planner: an intent and a state in, a :class:`Behaviour` (the paper's action script and
its trace) out.

A :class:`BehaviourPlanner` loads and compiles the HTN models once; :meth:`~BehaviourPlanner.plan` turns
the state into facts through the ontology, decomposes the intent's task, and renders the primitive steps
as robot actions. :func:`plan_behaviour` does the same with a module-level default planner.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from services.planner.behaviour.diagnosis import unmet
from services.planner.behaviour.errors import BadState, NoBehaviour, UnknownIntent
from services.planner.behaviour.lexicon import Lexicon, load_lexicon
from services.planner.behaviour.models import LEXICON, MODELS, task_domain
from services.planner.behaviour.render import Renderer, StepRenderer
from services.planner.behaviour.script import Behaviour, Symbolic
from services.planner.cache import compiled_planner, load_domain
from services.planner.draws import Draws, Rng
from services.planner.model import Atom, Domain, Param, Subtask
from services.planner.plan import Plan, Status, Step
from shared.messages import Trace
from shared.ontology import Ontology, StateError
from shared.ontology import load as load_ontology

StateFacts = Callable[[Mapping[str, object], str | None], tuple[Atom, ...]]


class BehaviourPlanner:
    """HTN models compiled once, for planning many behaviours fast.

    ``intents`` maps each intent the planner accepts to its HDDL task (by default every ontology intent
    that the model has a task for, under its own name). A model with other predicates or speech (such as
    the imported original) passes ``state_facts`` (state and intent to facts) and a ``renderer``.
    """

    def __init__(
        self,
        domain: Domain,
        ontology: Ontology | None = None,
        lexicon: Lexicon | None = None,
        *,
        intents: Mapping[str, str] | None = None,
        language: str | None = None,
        objects: Iterable[Param] = (),
        state_facts: StateFacts | None = None,
        renderer: StepRenderer | None = None,
    ) -> None:
        self.domain = domain
        self.ontology = ontology or load_ontology()
        self.lexicon = lexicon or load_lexicon()
        self.planner = compiled_planner(domain, objects)
        tasks = {t.name for t in domain.tasks}
        if intents is None:
            intents = {i.name: i.name for i in self.ontology.intents if i.name in tasks}
        self.intents = dict(intents)
        self.needs = {i.name: i.needs for i in self.ontology.intents}
        self._tasks = {name: (Subtask("intent", task),) for name, task in self.intents.items()}
        self._atoms: dict[tuple[str, ...], Atom] = {}
        self._state_facts = state_facts
        self.renderer: StepRenderer = renderer or Renderer(self.ontology, self.lexicon, language)
        self.language = language

    @classmethod
    def load(
        cls,
        paths: Sequence[str | Path] = MODELS,
        lexicon: str | Path | Sequence[str | Path] = LEXICON,
        **kw: Any,
    ) -> BehaviourPlanner:
        return cls(load_domain(*paths), lexicon=load_lexicon(lexicon), **kw)

    @classmethod
    def for_domain(cls, name: str | None = None, **kw: Any) -> BehaviourPlanner:
        """The planner of a task domain of ``hddl/domains.toml`` (None: the default, tangram)."""
        domain = task_domain(name)
        return cls.load(domain.models, domain.lexicons, **kw)

    # -- state --
    def facts(self, state: Mapping[str, object], intent: str | None = None) -> tuple[Atom, ...]:
        """The facts a state stands for; raises BadState naming every value outside the ontology."""
        if self._state_facts is not None:
            return self._state_facts(state, intent)
        try:
            tuples = self.ontology.facts(state)
        except StateError as err:
            raise BadState(err.problems) from None
        missing = [n for n in self.needs.get(intent, ()) if n not in state] if intent else []
        if missing:
            d = self.ontology.descriptor_by_name
            raise BadState(
                [f"'{intent}' needs '{n}' ({self.ontology.describe_values(d[n])})" for n in missing]
            )
        atoms = self._atoms
        out = []
        for t in tuples:
            atom = atoms.get(t)
            if atom is None:
                atom = atoms[t] = Atom(t[0], t[1:])
            out.append(atom)
        return tuple(out)

    def _intent_tasks(self, intent: str) -> tuple[Subtask, ...]:
        """The task network an intent is planned as; raises UnknownIntent with close matches."""
        tasks = self._tasks.get(intent)
        if tasks is None:
            import difflib  # only for a mistyped intent: a planning process never needs it

            close = difflib.get_close_matches(intent, list(self.intents), n=3)
            hint = f"; did you mean {' or '.join(close)}?" if close else f"; known: {', '.join(self.intents)}"
            raise UnknownIntent(f"unknown intent '{intent}'{hint}")
        return tasks

    # -- planning --
    def plan(self, intent: str, state: Mapping[str, object], seed: int | None = None) -> Behaviour:
        """One behaviour: the first applicable methods (``seed=None``) or a choice drawn from ``seed``."""
        tasks = self._intent_tasks(intent)
        facts = self.facts(state, intent)
        if seed is None:
            result = self.planner.solve(facts, tasks)
            rng = None
        else:  # one generator for the method choices and then the wordings
            rng = Draws(seed)
            result = self.planner.solve(facts, tasks, strategy="random", rng=rng)
        if result.status is not Status.SOLVED or result.plan is None:
            raise NoBehaviour(
                intent, self.unmet(intent, facts), "" if result.status is Status.NO_PLAN else result.reason
            )
        return self._behaviour(intent, result.plan, rng)

    def _behaviour(self, intent: str, plan: Plan, rng: Rng | None) -> Behaviour:
        return Behaviour(
            intent, self._describe(intent, plan), self.renderer.render(plan.steps, rng), plan.trace()
        )

    def _describe(self, intent: str, plan: Plan) -> str:
        do_turn = "do-" + self.intents[intent]
        chosen = next((d for d in plan.decompositions if d.task == do_turn), None)
        if chosen is None and plan.decompositions:
            chosen = plan.decompositions[0]
        return f"{intent} by {chosen.method}" if chosen else intent

    def enumerate(self, intent: str, state: Mapping[str, object], limit: int | None = None) -> Iterator[Plan]:
        """Every distinct plan of the intent in this state (every method choice and binding)."""
        return self.planner.enumerate(self.facts(state, intent), self._intent_tasks(intent), limit=limit)

    def behaviour_of_symbolic(self, intent: str, symbolic: Symbolic) -> Behaviour:
        """A symbolic script (from the enumeration) rendered with first wordings; its trace has steps only."""
        steps = tuple(Step(i, name, args) for i, (name, args) in enumerate(symbolic))
        return Behaviour(
            intent, f"{intent} (enumerated)", self.renderer.render(steps, None), Trace(steps=steps)
        )

    def unmet(self, intent: str, facts: Iterable[Atom]) -> list[str]:
        """For each task where decomposition got stuck, every method and the conditions it lacked."""
        return unmet(self.domain, self.intents.get(intent, intent), facts)


_default: BehaviourPlanner | None = None


def default_planner() -> BehaviourPlanner:
    """The tangram models (social library + tangram domain), loaded and compiled on first use."""
    global _default
    if _default is None:
        _default = BehaviourPlanner.load()
    return _default


def plan_behaviour(intent: str, state: Mapping[str, object], seed: int | None = None) -> Behaviour:
    """The behaviour for ``intent`` in ``state`` with the default tangram planner (see BehaviourPlanner.plan)."""
    return default_planner().plan(intent, state, seed)

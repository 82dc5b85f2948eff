"""How much of a task domain's behaviour comes from the shared social library (``hddl/social.hddl``).

Measured on what the planner does, not only on what the files hold. Over the census space
(:func:`~services.planner.behaviour.enumeration.state_space`): the methods some behaviour uses (every
method choice, as the census enumerates them); and, in the behaviour the ``first`` strategy plans for
each state, each method application counted for the file that declares the method, and each robot action
for the file of the method that emitted it. The model's own split (methods and tasks declared per file) comes
with it, so both "how much was written for the task" and "how much of what the robot does it reused" show.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import msgspec

from services.planner.behaviour.enumeration import Enumerator, state_space
from services.planner.behaviour.errors import BehaviourError
from services.planner.behaviour.models import SOCIAL
from services.planner.behaviour.planner import BehaviourPlanner
from services.planner.model import Subtask


class Share(msgspec.Struct):
    """A count split between the library and the rest (the task domain)."""

    library: int = 0
    domain: int = 0

    @property
    def fraction(self) -> float:
        total = self.library + self.domain
        return self.library / total if total else 0.0


class Reuse(msgspec.Struct):
    library: str  # the library's file name
    states: int  # census states planned
    no_behaviour: int  # states without a behaviour (not counted below)
    methods_declared: Share  # methods in each file
    tasks_declared: Share  # tasks with a method in each file
    methods_used: Share  # distinct methods in some behaviour (every method choice)
    applications: Share  # method applications in the `first` behaviour of every state
    actions: Share  # its robot actions, by the file of the method that emitted them
    library_methods_unused: list[str]  # library methods this domain never uses


def reuse(
    bp: BehaviourPlanner, situations: Sequence[Mapping[str, Any]], library: str | Path = SOCIAL
) -> Reuse:
    """The library's share of ``bp``'s models and of the behaviours it plans over the census space."""
    library_name = Path(library).name

    def in_library(method: str) -> bool:
        return Path(by_name[method].pos.file).name == library_name

    by_name = {m.name: m for m in bp.domain.methods}
    declared = Share()
    tasks: dict[bool, set[str]] = {True: set(), False: set()}
    for m in bp.domain.methods:
        lib = in_library(m.name)
        declared.library += lib
        declared.domain += not lib
        tasks[lib].add(m.task)
    applications, actions = Share(), Share()
    states = no_behaviour = 0
    enum = Enumerator(bp)
    for intent, state in state_space(bp, situations):
        states += 1
        enum.plans(intent, state)
        try:
            plan = bp.planner.solve(bp.facts(state, intent), (Subtask("intent", bp.intents[intent]),)).plan
        except BehaviourError:
            plan = None
        if plan is None:
            no_behaviour += 1
            continue
        parent: dict[int, str] = {}
        counted = Counter(in_library(d.method) for d in plan.decompositions)
        applications.library += counted[True]
        applications.domain += counted[False]
        for d in plan.decompositions:
            for child in d.children:
                parent[child] = d.method
        for step in plan.steps:
            lib = in_library(parent[step.id])
            actions.library += lib
            actions.domain += not lib
    used = enum.methods_used()
    return Reuse(
        library=library_name,
        states=states,
        no_behaviour=no_behaviour,
        methods_declared=declared,
        tasks_declared=Share(len(tasks[True]), len(tasks[False])),
        methods_used=Share(sum(map(in_library, used)), sum(not in_library(m) for m in used)),
        applications=applications,
        actions=actions,
        library_methods_unused=sorted(m for m in by_name if in_library(m) and m not in used),
    )

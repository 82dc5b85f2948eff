"""Import stage 2, arities: each task's and predicate's number of arguments, and calls trimmed to it."""

from __future__ import annotations

from collections.abc import Sequence

import msgspec

from services.planner.io.legacy.records import (
    Call,
    LegacyAction,
    LegacyMethod,
    extra_arguments,
    method_vars,
)
from services.planner.io.legacy.report import RepairLog
from services.planner.io.legacy.vocabulary import PRIMITIVES


class Arities(msgspec.Struct):
    """The methods with their heads padded and calls trimmed, and the arities found.

    ``callables`` holds every task's and action's arity, ``tasks`` only the tasks' (a declared action
    is never a task, even when nothing calls it).
    """

    methods: list[LegacyMethod]
    callables: dict[str, int]
    tasks: dict[str, int]
    predicates: dict[str, int]


def fix_arities(
    methods: Sequence[LegacyMethod],
    actions: Sequence[LegacyAction],
    spelling: dict[str, str],
    repairs: RepairLog,
) -> Arities:
    """Arity from method heads (tasks) and declarations (actions); extra call arguments dropped.

    A task takes as many arguments as its widest method head; a task that no method defines, as many as
    it is first called with. ``methods`` define no action (the importer has dropped those that did).
    A narrower head is padded with variables its method ignores: the original bound head variables to
    the call's arguments pairwise and ignored the rest, so a shorter head took any wider call.
    """
    arity = {name: len(params) for name, params in PRIMITIVES.items()}
    for a in actions:
        arity.setdefault(spelling[a.name.lower()], len(a.params))
    actions_only = set(arity)
    widest: dict[str, LegacyMethod] = {}
    for m in methods:
        if len(m.task.args) > arity.get(m.task.name, -1):
            arity[m.task.name] = len(m.task.args)
            widest[m.task.name] = m
    for m in methods:
        for c in m.subtasks:
            arity.setdefault(c.name, len(c.args))
    trimmed = [
        msgspec.structs.replace(
            _padded(m, widest.get(m.task.name, m), repairs),
            subtasks=tuple(_trimmed(c, arity[c.name], repairs) for c in m.subtasks),
        )
        for m in methods
    ]
    predicates: dict[str, int] = {}
    for m in trimmed:
        for c in m.precondition:
            _predicate_use(c, predicates, repairs)
    tasks = {name: n for name, n in arity.items() if name not in actions_only}
    return Arities(trimmed, arity, tasks, predicates)


def _padded(m: LegacyMethod, widest: LegacyMethod, repairs: RepairLog) -> LegacyMethod:
    """``m`` with its head as wide as the task's widest (``widest``'s), padded with fresh variables."""
    have, want = len(m.task.args), len(widest.task.args)
    if have >= want:
        return m
    taken = {*m.params, *method_vars(m)}
    extra: list[str] = []
    for i in range(have, want):
        name, n = f"?arg{i + 1}", 1
        while name in taken:
            n += 1
            name = f"?arg{i + 1}-{n}"
        taken.add(name)
        extra.append(name)
    where = f"{widest.pos.file}:{widest.pos.line}"
    repairs.note(
        "short-head",
        f"task {m.task.name} takes {want} argument(s) (method {widest.name} at {where}) but method "
        f"{m.name} names {have}; padded with {' '.join(extra)}, which it ignores as the original did",
        m.task.pos,
    )
    task = Call(m.task.name, (*m.task.args, *extra), m.task.pos)
    return msgspec.structs.replace(m, task=task, params=(*m.params, *extra))


def _trimmed(call: Call, want: int, repairs: RepairLog) -> Call:
    if len(call.args) > want:
        repairs.append(extra_arguments(call.name, want, call))
        return Call(call.name, call.args[:want], call.pos)
    if len(call.args) < want:
        repairs.note(
            "missing-arguments",
            f"{call.name} takes {want} argument(s) but is given {len(call.args)}",
            call.pos,
        )
    return call


def _predicate_use(atom: Call, predicates: dict[str, int], repairs: RepairLog) -> None:
    known = predicates.get(atom.name)
    if known is None:
        predicates[atom.name] = len(atom.args)
        repairs.note(
            "predicate-inferred",
            f"predicate {atom.name} with {len(atom.args)} argument(s) declared from its use",
            atom.pos,
        )
    elif known != len(atom.args):
        repairs.note(
            "arity-mismatch",
            f"predicate {atom.name} used with {len(atom.args)} argument(s), first with {known}",
            atom.pos,
        )

"""Import stage 2, arities: each task's and predicate's number of arguments, and calls trimmed to it."""

from __future__ import annotations

from collections.abc import Sequence

import msgspec

from services.planner.io.legacy.records import Call, LegacyAction, LegacyMethod, extra_arguments
from services.planner.io.legacy.report import RepairLog
from services.planner.io.legacy.vocabulary import PRIMITIVES


class Arities(msgspec.Struct):
    """The methods with their calls trimmed, and the arities found (callables', predicates')."""

    methods: list[LegacyMethod]
    callables: dict[str, int]
    predicates: dict[str, int]


def fix_arities(
    methods: Sequence[LegacyMethod],
    actions: Sequence[LegacyAction],
    spelling: dict[str, str],
    repairs: RepairLog,
) -> Arities:
    """Arity from method heads (tasks) and declarations (actions); extra call arguments dropped.

    A task takes as many arguments as its widest method head; a task that no method defines, as many as
    it is first called with.
    """
    arity = {name: len(params) for name, params in PRIMITIVES.items()}
    for a in actions:
        arity.setdefault(spelling[a.name.lower()], len(a.params))
    for m in methods:
        arity[m.task.name] = max(arity.get(m.task.name, 0), len(m.task.args))
    for m in methods:
        for c in m.subtasks:
            arity.setdefault(c.name, len(c.args))
    trimmed = [
        msgspec.structs.replace(m, subtasks=tuple(_trimmed(c, arity[c.name], repairs) for c in m.subtasks))
        for m in methods
    ]
    predicates: dict[str, int] = {}
    for m in trimmed:
        for c in m.precondition:
            _predicate_use(c, predicates, repairs)
    return Arities(trimmed, arity, predicates)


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

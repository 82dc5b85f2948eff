"""Import stage 3, types: variables as narrow as their uses allow, task parameters as wide as their methods."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from services.planner.io.legacy.records import LegacyMethod, Term, Words, is_var, method_vars
from services.planner.io.legacy.report import RepairLog
from services.planner.io.legacy.vocabulary import LATTICE, PRIMITIVES, VOCABULARY


class Signatures:
    """The type each argument place of a task or robot action asks for (``object`` past the last)."""

    def __init__(self, task_types: dict[str, list[str]]) -> None:
        self.task_types = task_types

    def slot(self, callee: str, i: int) -> str:
        if callee in PRIMITIVES:
            params = PRIMITIVES[callee]
            return params[i].type if i < len(params) else "object"
        types = self.task_types.get(callee, [])
        return types[i] if i < len(types) else "object"


def infer_types(
    methods: Sequence[LegacyMethod], arity: Mapping[str, int], repairs: RepairLog
) -> tuple[Signatures, dict[str, dict[str, str]]]:
    """The tasks' parameter types, and each method's variable types (by method name).

    Task parameter types start at ``object`` and only narrow, so the loop ends. Conflicts are noted
    once, against the final signatures.
    """
    signatures = Signatures({t: ["object"] * n for t, n in arity.items() if t not in PRIMITIVES})
    while True:
        var_types = {m.name: _var_types(m, signatures) for m in methods}
        narrowed = _task_param_types(methods, signatures.task_types, var_types)
        if narrowed == signatures.task_types:
            break
        signatures = Signatures(narrowed)
    for m in methods:
        _var_types(m, signatures, repairs)
    return signatures, var_types


def _var_types(m: LegacyMethod, signatures: Signatures, repairs: RepairLog | None = None) -> dict[str, str]:
    """Each variable's type: the meet of the places its subtasks pass it to (conflicts noted if asked)."""
    found = {v: "object" for v in method_vars(m)}
    for c in m.subtasks:
        for i, arg in enumerate(c.args):
            if is_var(arg):
                slot = signatures.slot(c.name, i)
                both = LATTICE.meet(found[arg], slot)
                if both is None and repairs is not None:
                    repairs.note(
                        "type-conflict",
                        f"{arg} in {m.name} is used as {found[arg]} and as {slot}; kept {found[arg]}",
                        c.pos,
                    )
                found[arg] = both or found[arg]
    return found


def _task_param_types(
    methods: Sequence[LegacyMethod],
    task_types: dict[str, list[str]],
    var_types: dict[str, dict[str, str]],
) -> dict[str, list[str]]:
    """Each task parameter's type: the join of what its methods' heads take there."""
    out = {t: list(v) for t, v in task_types.items()}
    seen: set[str] = set()
    for m in methods:
        types = [var_types[m.name].get(a, "object") if is_var(a) else _term_type(a) for a in m.task.args]
        current = out[m.task.name]
        for i, t in enumerate(types):
            current[i] = t if m.task.name not in seen else LATTICE.join(current[i], t)
        seen.add(m.task.name)
    return out


def _term_type(arg: Term) -> str:
    if isinstance(arg, Words):
        return "phrase"
    if isinstance(arg, int):
        return "number"
    return VOCABULARY.get(arg, "object")

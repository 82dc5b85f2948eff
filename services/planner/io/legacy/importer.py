"""The import: legacy records through the stages (names, arities, types, constants) into a standard Domain.

Names are unified, methods given unique names and their parameters, tasks and predicates declared from
use, types inferred, quoted strings and integers replaced by constants whose wording the lexicon keeps.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import msgspec

from services.planner.errors import Diagnostic, HddlError
from services.planner.io.legacy.arity import fix_arities
from services.planner.io.legacy.constants import Constants
from services.planner.io.legacy.inference import infer_types
from services.planner.io.legacy.lexicon import Lexicon
from services.planner.io.legacy.names import valid_name
from services.planner.io.legacy.reader import read_legacy_files
from services.planner.io.legacy.records import Call, LegacyMethod, LegacyModel, is_var, method_vars, variables
from services.planner.io.legacy.report import Repair, RepairLog
from services.planner.io.legacy.spelling import unify_names
from services.planner.io.legacy.vocabulary import PRIMITIVES, REQUIREMENTS, TYPES
from services.planner.model import (
    NOWHERE,
    TRUE,
    Action,
    And,
    Atom,
    Domain,
    Method,
    Ordering,
    Param,
    Pos,
    Predicate,
    Subtask,
    Task,
    TaskNetwork,
)


class Imported(msgspec.Struct, frozen=True):
    """The result of an import: the standard domain, its lexicon, every repair, and what was read."""

    domain: Domain
    lexicon: Lexicon
    repairs: tuple[Repair, ...]
    legacy: LegacyModel


def import_legacy(*paths: str | Path, name: str | None = None) -> Imported:
    """Import one or more files of the original's dialect (task-specific files first) as one domain."""
    if not paths:
        raise HddlError(Diagnostic("no model file given"))
    model = read_legacy_files(*paths)
    return import_model(model, name or "-".join(valid_name(Path(p).stem) for p in paths))


def import_model(model: LegacyModel, name: str = "legacy") -> Imported:
    """Turn legacy records (from :func:`read_legacy`) into a standard domain and its lexicon."""
    return _Importer(model, name).run()


class _Importer:
    """Runs the stages over one model, then declares the domain; every repair goes to one log, in order."""

    def __init__(self, model: LegacyModel, name: str) -> None:
        self.model, self.name = model, name
        self.repairs = RepairLog(model.repairs)
        methods, self.spelling = unify_names(model, self.repairs)
        methods = self._not_actions(methods)
        arities = fix_arities(methods, model.actions, self.spelling, self.repairs)
        self.methods, self.pred_arity = arities.methods, arities.predicates
        self.signatures, self.var_types = infer_types(self.methods, arities.tasks, self.repairs)
        self.constants = Constants(self.repairs)
        self.constants.collect(self.methods, self.signatures)

    def _not_actions(self, methods: list[LegacyMethod]) -> list[LegacyMethod]:
        """The methods, less those whose head names an action: a name is an action or a task, never both.

        The original tried its actions before its methods, so a method of an action never ran.
        """
        declared: dict[str, Pos] = {}
        for a in self.model.actions:
            declared.setdefault(self.spelling[a.name.lower()], a.pos)
        kept = []
        for m in methods:
            name = m.task.name
            if name in PRIMITIVES or name in declared:
                where = "one of the robot's actions" if name in PRIMITIVES else "an action"
                pos = declared.get(name, NOWHERE)
                at = f" (declared at {pos.file}:{pos.line})" if pos != NOWHERE else ""
                self.repairs.note(
                    "method-of-action",
                    f"method {m.name} defines {name}, which is {where}{at}; dropped "
                    "(the original ran the action and never tried its methods)",
                    m.pos,
                )
            else:
                kept.append(m)
        return kept

    def run(self) -> Imported:
        # Declared in this order (keyword arguments run left to right), which fixes the report's order.
        domain = Domain(
            name=self.name,
            requirements=REQUIREMENTS,
            types=TYPES,
            constants=self.constants.declared(),
            predicates=self._predicates(),
            tasks=self._tasks(),
            methods=tuple(self._method(m) for m in self.methods),
            actions=self._actions(),
            sources=tuple(dict.fromkeys(m.pos.file for m in self.methods)),
        )
        return Imported(domain, self.constants.lexicon(self.methods), tuple(self.repairs), self.model)

    def _predicates(self) -> tuple[Predicate, ...]:
        return tuple(
            Predicate(name, tuple(Param(f"?arg{i + 1}", "object") for i in range(n)))
            for name, n in self.pred_arity.items()
        )

    def _tasks(self) -> tuple[Task, ...]:
        defined = {m.task.name for m in self.methods}
        heads: dict[str, Call] = {}
        for m in self.methods:
            heads.setdefault(m.task.name, m.task)
        tasks = []
        for name, types in self.signatures.task_types.items():
            if name not in defined:
                self._undefined(name)
            head = heads.get(name)
            # Parameters are named as the first method head names them, where it names a variable.
            names = [
                a if head and is_var(a) else f"?arg{i + 1}"
                for i, a in enumerate(head.args if head else [""] * len(types))
            ]
            tasks.append(
                Task(name, tuple(Param(n, t) for n, t in zip(_unique_vars(names), types, strict=True)))
            )
        for name, head in heads.items():
            self.repairs.note("task-declared", f"task {name} declared from its method heads", head.pos)
        return tuple(tasks)

    def _undefined(self, name: str) -> None:
        # Every task comes from a method head or a call; one that no method defines, from a call.
        first = next((c.pos for m in self.methods for c in m.subtasks if c.name == name), NOWHERE)
        self.repairs.note(
            "undefined-task",
            f"task {name} is not defined by the model (no method); declared so the model is well-formed, plans through it fail",
            first,
        )

    def _actions(self) -> tuple[Action, ...]:
        actions = [Action(name, params) for name, params in PRIMITIVES.items()]
        declared = {a.name.lower(): a.pos for a in self.model.actions}
        for name, params in PRIMITIVES.items():
            shown = " ".join(f"{p.name} - {p.type}" for p in params)
            pos = declared.get(name.lower(), NOWHERE)
            self.repairs.note("action-typed", f"action ({name} {shown}) declared with typed parameters", pos)
        for a in self.model.actions:
            name = self.spelling[a.name.lower()]
            if name not in PRIMITIVES:
                params = tuple(Param(p, "object") for p in _unique_vars(a.params))
                actions.append(Action(name, params, pos=a.pos))
        # The first declaration of a name wins, as it fixed the arity its calls were trimmed to.
        first: dict[str, Action] = {}
        for action in actions:
            first.setdefault(action.name, action)
        return tuple(first.values())

    def _method(self, m: LegacyMethod) -> Method:
        types = self.var_types[m.name]
        params = self._method_params(m)
        slot, constant = self.signatures.slot, self.constants.name
        precondition = tuple(
            Atom(c.name, tuple(constant(a, "object") for a in c.args), c.pos) for c in m.precondition
        )
        subtasks = tuple(
            Subtask(
                f"_t{i}", c.name, tuple(constant(a, slot(c.name, j)) for j, a in enumerate(c.args)), c.pos
            )
            for i, c in enumerate(m.subtasks)
        )
        # The original ran subtasks in the order written: a total order, as a chain.
        chain = tuple(Ordering(a.id, b.id) for a, b in zip(subtasks, subtasks[1:], strict=False))
        return Method(
            m.name,
            tuple(Param(v, types.get(v, "object")) for v in params),
            m.task.name,
            tuple(constant(a, slot(m.task.name, i)) for i, a in enumerate(m.task.args)),
            And(precondition) if precondition else TRUE,
            TaskNetwork(subtasks, chain, TRUE, True),
            m.pos,
        )

    def _method_params(self, m: LegacyMethod) -> tuple[str, ...]:
        """The declared parameters plus every variable the method uses; the unbound ones are noted."""
        used = method_vars(m)
        missing = [v for v in used if v not in m.params]
        if missing:
            self.repairs.note(
                "parameters-filled", f"':parameters' of {m.name} filled with {' '.join(missing)}", m.pos
            )
        bound = set(variables(m.task.args)) | {v for c in m.precondition for v in variables(c.args)}
        for v in used:
            if v not in bound:
                self.repairs.note(
                    "unbound-variable",
                    f"{v} in {m.name} is bound by neither its task nor its precondition",
                    m.pos,
                )
        return tuple(dict.fromkeys((*m.params, *used)))


def _unique_vars(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for n in names:
        out.append(n if n not in out else f"{n}-{len(out) + 1}")
    return out

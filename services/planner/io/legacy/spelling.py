"""Import stage 1, names: one spelling per name, valid HDDL names, and one unique name per method."""

from __future__ import annotations

import msgspec

from services.planner.io.legacy.names import fresh, valid_name
from services.planner.io.legacy.records import Call, LegacyMethod, LegacyModel, Term, is_var
from services.planner.io.legacy.report import RepairLog
from services.planner.io.legacy.vocabulary import PRIMITIVES, VOCABULARY
from services.planner.model import Pos


def unify_names(model: LegacyModel, repairs: RepairLog) -> tuple[list[LegacyMethod], dict[str, str]]:
    """The model's methods respelled and uniquely named, and each callable's spelling by lower-case name."""
    speller = _Speller(model, repairs)
    methods = [speller.respelled(m) for m in model.methods]
    return _uniquely_named(methods, repairs), speller.callables


class _Speller:
    """One spelling per name: the robot's action names, then method heads, then first use.

    The original matched names whatever their case, so each kind of name (callables, predicates,
    constants) keeps the first spelling met and every case variant is noted and unified with it.
    """

    def __init__(self, model: LegacyModel, repairs: RepairLog) -> None:
        self.repairs = repairs
        self.callables: dict[str, str] = {}  # lower-case task or action name → its spelling
        self.preds: dict[str, str] = {}
        self.symbols: dict[str, str] = {}
        for name in (
            *PRIMITIVES,
            *(a.name for a in model.actions),
            *(m.task.name for m in model.methods),
        ):
            self.callables.setdefault(name.lower(), valid_name(name))
        for symbol in VOCABULARY:
            self.symbols.setdefault(symbol.lower(), symbol)

    def respelled(self, m: LegacyMethod) -> LegacyMethod:
        return msgspec.structs.replace(
            m,
            task=self._call(self.callables, m.task, "task or action"),
            precondition=tuple(self._call(self.preds, c, "predicate") for c in m.precondition),
            subtasks=tuple(self._call(self.callables, c, "task or action") for c in m.subtasks),
        )

    def _call(self, table: dict[str, str], call: Call, what: str) -> Call:
        name = self._spell(table, call.name, call.pos, what)
        return Call(name, tuple(self._symbol(a, call.pos) for a in call.args), call.pos)

    def _symbol(self, arg: Term, pos: Pos) -> Term:
        if isinstance(arg, str) and not is_var(arg):
            return self._spell(self.symbols, arg, pos, "constant")
        return arg

    def _spell(self, table: dict[str, str], name: str, pos: Pos, what: str) -> str:
        known = table.setdefault(name.lower(), valid_name(name))
        if known.lower() == name.lower() and known != name:
            self.repairs.note("case-variant", f"{what} '{name}' unified with '{known}'", pos)
        elif known != name:
            self.repairs.note(
                "invalid-name", f"{what} '{name}' is not a valid HDDL name; written '{known}'", pos
            )
        return known


def _uniquely_named(methods: list[LegacyMethod], repairs: RepairLog) -> list[LegacyMethod]:
    """Unique method names; a method repeated word for word (misty.hddl + general.hddl) is kept once.

    Dropping an exact repeat changes nothing under first-applicable choice: the first copy always wins.
    """
    kept: list[LegacyMethod] = []
    earlier: dict[str, list[LegacyMethod]] = {}  # by original name, case folded
    for m in methods:
        namesakes = earlier.setdefault(m.name.lower(), [])
        same = next((e for e in namesakes if _same_body(e, m)), None)
        if same is not None:
            repairs.note(
                "duplicate-method", f"method {m.name} repeats the one at {_where(same.pos)}; dropped", m.pos
            )
            continue
        name = fresh(valid_name(m.name), [k.name for k in kept])
        if namesakes:
            where = _where(namesakes[0].pos)
            repairs.note(
                "duplicate-method", f"second method named {m.name} (first at {where}) renamed {name}", m.pos
            )
        elif name != m.name:
            repairs.note(
                "invalid-name", f"method name '{m.name}' is not a valid HDDL name; renamed {name}", m.pos
            )
        namesakes.append(m)
        kept.append(msgspec.structs.replace(m, name=name))
    return kept


def _same_body(a: LegacyMethod, b: LegacyMethod) -> bool:
    def body(m: LegacyMethod) -> tuple:
        calls = (m.task, *m.precondition, None, *m.subtasks)
        return tuple((c.name, c.args) if c else None for c in calls)

    return body(a) == body(b)


def _where(pos: Pos) -> str:
    return f"{pos.file}:{pos.line}"

"""The decider's rules as data: read ``rules.toml`` and check every name and value against the ontology.

The file holds the level of help a session starts at and how errors and successes move it, what counts as
idle, and an ordered table of situations, each a trigger (a descriptor an update sets, or ``idle``) and the
intent it calls for (see the comments in ``rules.toml``). :func:`load_rules` returns :class:`Rules` with
every value spelled as its ontology symbol, or raises :class:`RulesError` listing every problem, each
naming the rule it is in::

    rules.toml: situation 'error': intent 'instrct' is not in the ontology (known: instruct, inform, ...)

Pure: no bus, no I/O beyond reading the rules and the ontology.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Final

import msgspec

from shared import ontology as onto
from shared.messages import StateValue

RULES_FILE: Final = Path(__file__).with_name("rules.toml")
IDLE: Final = "idle"
"""The trigger of a situation that matches when the user has been idle, not an update."""

COUNTS: Final = ("error", "success", "reset", "none")
"""What a situation does to the level before its intent goes out (see ``cueing.py``)."""
Spelling = str | int


class RulesError(ValueError):
    """A rules file that cannot be used; ``problems`` lists every reason, each naming its rule."""

    def __init__(self, path: str | Path, problems: list[str]) -> None:
        self.path, self.problems = str(path), problems
        super().__init__("\n".join(f"{Path(path).name}: {p}" for p in problems))


# ---- the file's shape --------------------------------------------------------------------------------
class _Strict(msgspec.Struct, frozen=True, forbid_unknown_fields=True, rename="kebab"):
    pass


class _Level(_Strict):
    start: int = 1
    errors_to_step_up: Annotated[int, msgspec.Meta(ge=1)] = 1
    successes_to_step_down: Annotated[int, msgspec.Meta(ge=1)] = 1


class _Timing(_Strict):
    idle_s: Annotated[float, msgspec.Meta(gt=0)] = 15.0
    activity: tuple[str, ...] = ("task-state", "next-move")


class Situation(_Strict):
    """One row of the situation table; after loading, ``values``, ``after`` and ``while_`` hold symbols."""

    name: Annotated[str, msgspec.Meta(min_length=1)]
    on: str
    intent: str
    values: tuple[Spelling, ...] = ()
    after: tuple[Spelling, ...] = ()
    changed: bool = False
    while_: dict[str, tuple[Spelling, ...]] = msgspec.field(default_factory=dict, name="while")
    counts: str = "none"  # one of COUNTS, checked with the ontology names so the error says which
    priority: Annotated[int, msgspec.Meta(ge=0, le=100)] = 0
    cooldown_s: Annotated[float, msgspec.Meta(ge=0)] = 0.0


class _File(_Strict):
    level: dict[str, Any] = {}
    timing: dict[str, Any] = {}
    situation: list[Any] = []


# ---- the checked rules -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Rules:
    """Validated rules: every value an ontology symbol, the levels of help the ontology allows."""

    levels: tuple[int, ...]  # lowest first
    start: int
    errors_to_step_up: int
    successes_to_step_down: int
    idle_s: float
    activity: frozenset[str]
    situations: tuple[Situation, ...]
    spellings: Mapping[str, Mapping[Spelling, str]]  # value descriptor → accepted spelling → symbol
    defaults: Mapping[str, str]  # value descriptor → the symbol of its default

    def symbol(self, descriptor: str, value: StateValue) -> StateValue:
        """``value`` of a value descriptor as its symbol; anything else (a relation, unknown) as given."""
        table = self.spellings.get(descriptor)
        if table is None or not isinstance(value, str | int):
            return value
        return table.get(value, value)


def rules_file(domain: str | None = None) -> Path:
    """The rules of a task domain: ``rules.toml`` for tangram (and None), ``<domain>.rules.toml`` beside it."""
    if domain in (None, "tangram"):
        return RULES_FILE
    path = RULES_FILE.with_name(f"{domain}.rules.toml")
    if not path.is_file():
        known = [
            "tangram",
            *sorted(p.name.removesuffix(".rules.toml") for p in RULES_FILE.parent.glob("*.rules.toml")),
        ]
        raise RulesError(
            path, [f"no decider rules for the task domain '{domain}' (known: {', '.join(known)})"]
        )
    return path


def load_rules(path: str | Path = RULES_FILE, ontology: onto.Ontology | None = None) -> Rules:
    """The rules in ``path``, checked against ``ontology`` (default: the shared one)."""
    ontology = ontology or onto.load()
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise RulesError(path, [f"cannot read: {err}"]) from None
    return parse_rules(data, ontology, path)


def parse_rules(data: Mapping[str, Any], ontology: onto.Ontology, path: str | Path = "rules") -> Rules:
    """The rules a TOML document ``data`` describes; raises :class:`RulesError` naming every problem."""
    problems: list[str] = []
    raw = _convert(data, _File, "the file", problems)
    level = _convert(raw.level if raw else {}, _Level, "[level]", problems)
    timing = _convert(raw.timing if raw else {}, _Timing, "[timing]", problems)
    rows = [_situation(i, row, problems) for i, row in enumerate(raw.situation if raw else [])]
    situations = [s for s in rows if s is not None]
    check = _Checker(ontology, problems)
    if level is not None and level.start not in check.levels:
        problems.append(f"[level] start {level.start} is not a level of help ({check.allowed_levels})")
    if timing is not None:
        for name in timing.activity:
            check.known(name, "[timing] activity")
    if raw is not None and not raw.situation:
        problems.append("no [[situation]]: the decider would never say anything")
    _check_unique(situations, problems)
    checked = tuple(check.situation(s) for s in situations)
    if problems or level is None or timing is None:
        raise RulesError(path, problems)
    return Rules(
        levels=check.levels,
        start=level.start,
        errors_to_step_up=level.errors_to_step_up,
        successes_to_step_down=level.successes_to_step_down,
        idle_s=timing.idle_s,
        activity=frozenset(timing.activity),
        situations=checked,
        spellings=check.spellings,
        defaults=check.defaults,
    )


def _convert(data: Any, kind: type[Any], where: str, problems: list[str]) -> Any:
    try:
        return msgspec.convert(data, kind)
    except msgspec.ValidationError as err:
        problems.append(f"{where}: {err}")
        return None


def _situation(index: int, row: Any, problems: list[str]) -> Situation | None:
    name = row.get("name") if isinstance(row, dict) else None
    where = f"situation {name!r}" if isinstance(name, str) and name else f"situation #{index + 1}"
    return _convert(row, Situation, where, problems)


def _check_unique(situations: list[Situation], problems: list[str]) -> None:
    seen: set[str] = set()
    for s in situations:
        if s.name in seen:
            problems.append(f"situation {s.name!r}: the name is used twice")
        seen.add(s.name)


class _Checker:
    """Checks names and values against the ontology, and spells values as symbols."""

    def __init__(self, ontology: onto.Ontology, problems: list[str]) -> None:
        self.ontology, self.problems = ontology, problems
        self.spellings = _spellings(ontology)
        self.defaults = {
            d.name: self.spellings[d.name][d.default]
            for d in ontology.descriptors
            if d.name in self.spellings and d.default is not None
        }
        help_levels = ontology.vocabulary_by_name[ontology.descriptor_by_name["level"].type or ""]
        self.levels = tuple(sorted(int(v.value) for v in help_levels.values))
        self.allowed_levels = ", ".join(map(str, self.levels))

    def known(self, name: str, where: str) -> onto.Descriptor | None:
        d = self.ontology.descriptor_by_name.get(name)
        if d is None:
            known = ", ".join(self.ontology.descriptor_by_name)
            self.problems.append(f"{where}: unknown state descriptor {name!r} (known: {known})")
        return d

    def situation(self, s: Situation) -> Situation:
        where = f"situation {s.name!r}"
        if s.intent not in self.ontology.intent_by_name:
            known = ", ".join(self.ontology.intent_by_name)
            self.problems.append(f"{where}: intent {s.intent!r} is not in the ontology (known: {known})")
        if s.counts not in COUNTS:
            self.problems.append(f"{where}: counts {s.counts!r} is not one of {', '.join(COUNTS)}")
        values: tuple[Spelling, ...] = ()
        after: tuple[Spelling, ...] = ()
        if s.on == IDLE:
            if s.values or s.after or s.changed:
                self.problems.append(f"{where}: an idle situation takes no `values`, `after` or `changed`")
        elif self.known(s.on, f"{where} on") is not None:
            values = self.values(s.on, s.values, f"{where} values")
            after = self.values(s.on, s.after, f"{where} after")
        while_ = {
            d: self.values(d, vs, f"{where} while")
            for d, vs in s.while_.items()
            if self.known(d, f"{where} while")
        }
        return msgspec.structs.replace(s, values=values, after=after, while_=while_)

    def values(self, name: str, values: tuple[Spelling, ...], where: str) -> tuple[Spelling, ...]:
        """``values`` of the known descriptor ``name`` as symbols; each bad one is a problem at ``where``."""
        table = self.spellings.get(name)
        if table is None:
            if values or where.endswith("while"):
                self.problems.append(f"{where}: {name!r} is a relation, so it cannot be matched by value")
            return ()
        allowed = self.ontology.describe_values(self.ontology.descriptor_by_name[name])
        for v in values:
            if v not in table:
                self.problems.append(f"{where}: {name!r} cannot be {v!r} (allowed: {allowed})")
        return tuple(table[v] for v in values if v in table)


def _spellings(ontology: onto.Ontology) -> dict[str, dict[Spelling, str]]:
    """For each value descriptor, every spelling the ontology accepts (value, its text, symbol) → symbol."""
    table: dict[str, dict[Spelling, str]] = {}
    for d in ontology.descriptors:
        if d.kind != "value" or d.type is None:
            continue
        spelled: dict[Spelling, str] = {}
        for val in ontology.vocabulary_by_name[d.type].values:
            for spelling in (val.value, str(val.value), val.symbol):
                spelled[spelling] = val.symbol
        table[d.name] = spelled
    return table

"""The reactive layer's rules as data: read ``rules.toml`` and check every action and value against the ontology.

Each rule names what fires it (``on``: a change in what the user does, or a timed condition), the
alternatives it may do (ontology actions with their wire arguments), what to do while a script uses a
part it needs (``when-busy``), its rate limit and its refractory time (see the comments in
``rules.toml``). :func:`load_rules` returns :class:`Rules`, or raises :class:`RulesError` listing every
problem, each naming its rule::

    rules.toml: rule 'follow-gaze': LookInDirection direction 'sideways' is not one of center, down, ...

Placeholders stand for what the percept says: ``{looking}`` (where the user looks) and ``{face}`` (the
look direction toward the user's face); each is allowed only where the action takes a look direction.
``"@phrase"`` in ``SayText`` is a phrase of ``hddl/lexicon.toml``, its wordings read here.

Pure: no bus, no I/O beyond reading the rules, the ontology and the lexicon.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Final, Literal

import msgspec

from shared import input_limits
from shared import ontology as onto

RULES_FILE: Final = Path(__file__).with_name("rules.toml")
LEXICON_FILE: Final = Path(__file__).resolve().parents[2] / "hddl" / "lexicon.toml"
TRIGGERS: Final = ("gaze", "mutual-gaze", "speech-pause", "speaking", "idle")
PLACEHOLDERS: Final = {"{looking}": ("gaze",), "{face}": TRIGGERS}  # placeholder → the triggers that fill it
LOOK_VOCABULARY: Final = "look-direction"
ROBOT: Final = "robot"  # the value of ``looking`` when the user looks at the robot

Arg = str | int
Step = tuple[str, tuple[Arg, ...]]  # an action's name and its arguments, placeholders and @phrases kept


class RulesError(ValueError):
    """A rules file that cannot be used; ``problems`` lists every reason, each naming its rule."""

    def __init__(self, path: str | Path, problems: list[str]) -> None:
        self.path, self.problems = str(path), problems
        super().__init__("\n".join(f"{Path(path).name}: {p}" for p in problems))


class _Strict(msgspec.Struct, frozen=True, forbid_unknown_fields=True, rename="kebab"):
    pass


class _Timing(_Strict):
    tick_s: Annotated[float, msgspec.Meta(gt=0, le=5)] = 0.1


class _Rule(_Strict):
    name: Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9\-]{0,63}$")]
    behaviour: Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9\-]{0,63}$")]
    on: str
    do: tuple[tuple[tuple[Arg, ...], ...], ...]
    when_busy: Literal["drop", "hold"] = "drop"
    hold_s: Annotated[float, msgspec.Meta(ge=0, le=60)] = 0.0
    max_per_minute: Annotated[int, msgspec.Meta(ge=1, le=6000)] = 30
    refractory_s: Annotated[float, msgspec.Meta(ge=0)] = 1.0
    priority: Annotated[int, msgspec.Meta(ge=0, le=100)] = 0
    min_speech_s: Annotated[float, msgspec.Meta(ge=0)] = 0.0
    after_s: Annotated[float, msgspec.Meta(gt=0)] | None = None


class _File(_Strict):
    timing: dict[str, Any] = {}
    rule: list[Any] = []


@dataclass(frozen=True, slots=True)
class Rule:
    """One checked rule: ``alternatives`` of steps (placeholders and ``@phrase`` kept, filled per reaction)."""

    name: str
    behaviour: str
    on: str
    alternatives: tuple[tuple[Step, ...], ...]
    when_busy: Literal["drop", "hold"]
    hold_s: float
    max_per_minute: int
    refractory_s: float
    priority: int
    min_speech_s: float
    after_s: float


@dataclass(frozen=True, slots=True)
class Rules:
    """Every rule, checked; the look directions the ontology allows; each phrase's wordings."""

    tick_s: float
    rules: tuple[Rule, ...]
    look_directions: frozenset[str]
    phrases: Mapping[str, tuple[str, ...]]


def load_rules(
    path: str | Path = RULES_FILE, ontology: onto.Ontology | None = None, lexicon: str | Path = LEXICON_FILE
) -> Rules:
    """The rules in ``path``, checked against ``ontology`` (default: the shared one) and the lexicon."""
    problems: list[str] = []
    data, phrases = _read(path, problems), _phrases(lexicon, problems)
    if problems:
        raise RulesError(path, problems)
    return parse_rules(data, ontology or onto.load(), phrases, path)


def parse_rules(
    data: Mapping[str, Any],
    ontology: onto.Ontology,
    phrases: Mapping[str, tuple[str, ...]],
    path: str | Path = "rules",
) -> Rules:
    """The rules a TOML document ``data`` describes; raises :class:`RulesError` naming every problem."""
    problems: list[str] = []
    raw = _convert(data, _File, "the file", problems)
    timing = _convert(raw.timing if raw else {}, _Timing, "[timing]", problems)
    check = _Checker(ontology, phrases, problems)
    rules: list[Rule] = []
    seen: set[str] = set()
    for index, row in enumerate(raw.rule if raw else []):
        name = row.get("name") if isinstance(row, dict) else None
        where = f"rule {name!r}" if isinstance(name, str) and name else f"rule #{index + 1}"
        parsed = _convert(row, _Rule, where, problems)
        if parsed is None:
            continue
        if parsed.name in seen:
            problems.append(f"{where}: the name is used twice")
        seen.add(parsed.name)
        rule = check.rule(parsed, where)
        if rule is not None:
            rules.append(rule)
    if raw is not None and not raw.rule:
        problems.append("no [[rule]]: the reactive layer would never do anything")
    if problems or timing is None:
        raise RulesError(path, problems)
    return Rules(timing.tick_s, tuple(rules), check.looks, phrases)


def _read(path: str | Path, problems: list[str]) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as err:
        problems.append(f"cannot read: {err}")
        return {}


def _phrases(path: str | Path, problems: list[str]) -> dict[str, tuple[str, ...]]:
    """Each phrase of the lexicon and its wordings in the lexicon's default language."""
    data = _read(path, problems)
    language = data.get("lexicon", {}).get("default", "en")
    return {
        name: tuple(entry.get(language, ()))
        for name, entry in data.get("phrase", {}).items()
        if isinstance(entry, dict) and entry.get(language)
    }


def _convert(data: Any, kind: type[Any], where: str, problems: list[str]) -> Any:
    try:
        return msgspec.convert(data, kind)
    except msgspec.ValidationError as err:
        problems.append(f"{where}: {err}")
        return None


class _Checker:
    """Checks a rule's actions against the ontology's actions, vocabularies and the lexicon."""

    def __init__(
        self, ontology: onto.Ontology, phrases: Mapping[str, tuple[str, ...]], problems: list[str]
    ) -> None:
        self.ontology, self.phrases, self.problems = ontology, phrases, problems
        self.actions = {a.name: a for a in ontology.actions}
        self.looks = frozenset(str(v.value) for v in ontology.symbols(LOOK_VOCABULARY).values())

    def rule(self, r: _Rule, where: str) -> Rule | None:
        before = len(self.problems)
        if r.on not in TRIGGERS:
            self.problems.append(f"{where}: on {r.on!r} is not one of {', '.join(TRIGGERS)}")
        if r.on in ("speaking", "idle") and r.after_s is None:
            self.problems.append(f"{where}: a {r.on!r} rule needs `after-s`")
        if r.when_busy == "hold" and r.hold_s <= 0:
            self.problems.append(f"{where}: a held reaction needs `hold-s` above 0")
        if not r.do:
            self.problems.append(f"{where}: `do` has no alternative")
        alternatives = tuple(self.alternative(r, i, alt, where) for i, alt in enumerate(r.do))
        if len(self.problems) > before:
            return None
        return Rule(
            name=r.name,
            behaviour=r.behaviour,
            on=r.on,
            alternatives=alternatives,
            when_busy=r.when_busy,
            hold_s=r.hold_s,
            max_per_minute=r.max_per_minute,
            refractory_s=r.refractory_s,
            priority=r.priority,
            min_speech_s=r.min_speech_s,
            after_s=r.after_s or 0.0,
        )

    def alternative(
        self, r: _Rule, index: int, steps: tuple[tuple[Arg, ...], ...], where: str
    ) -> tuple[Step, ...]:
        where = f"{where} do[{index}]"
        if not steps:
            self.problems.append(f"{where}: no action")
        checked = tuple(self.step(r, step, f"{where}[{k}]") for k, step in enumerate(steps))
        if steps and all(name == "Pause" for name, _ in checked):
            self.problems.append(f"{where}: only Pauses: nothing for the robot to do")
        return checked

    def step(self, r: _Rule, step: tuple[Arg, ...], where: str) -> Step:
        if not step or not isinstance(step[0], str):
            self.problems.append(f"{where}: a step is [action, args...]")
            return ("", ())
        name, args = step[0], step[1:]
        action = self.actions.get(name)
        if action is None:
            self.problems.append(
                f"{where}: {name!r} is not an ontology action (known: {', '.join(self.actions)})"
            )
            return (name, args)
        if len(args) != len(action.args):
            wanted = ", ".join(a.name for a in action.args)
            self.problems.append(
                f"{where}: {name} takes {len(action.args)} argument(s) ({wanted}), got {len(args)}"
            )
            return (name, args)
        params = {p.name: p for p in action.params}
        for wire, value in zip(action.args, args, strict=True):
            self.argument(r, name, wire, params.get(wire.source), value, where)
        return (name, args)

    def argument(
        self, r: _Rule, action: str, wire: onto.WireArg, param: onto.Param | None, value: Arg, where: str
    ) -> None:
        what = f"{where}: {action} {wire.name}"
        if param is None:  # text from the lexicon: a phrase, or words of its own
            if not isinstance(value, str):
                self.problems.append(f"{what} {value!r} must be text or an @phrase")
            elif value.startswith("@"):
                if value[1:] not in self.phrases:
                    self.problems.append(f"{what}: phrase {value[1:]!r} is not in the lexicon")
            elif (problem := input_limits.text_problem(value)) is not None:
                self.problems.append(f"{what} {problem}")
            return
        vocabulary = self.ontology.vocabulary_by_name[param.type]
        if vocabulary.kind == "duration":
            low, high = vocabulary.minimum or 0, vocabulary.maximum or 0
            if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
                self.problems.append(f"{what} {value!r} is not an integer in {low}..{high}")
            return
        if isinstance(value, str) and value in PLACEHOLDERS:
            if r.on not in PLACEHOLDERS[value]:
                self.problems.append(f"{what}: {value} is not known when on = {r.on!r}")
            if LOOK_VOCABULARY not in self.ontology.subtypes(param.type):
                self.problems.append(f"{what}: {value} is a look direction, and {param.type!r} takes none")
            return
        allowed = sorted(str(v.value) for v in self.ontology.symbols(param.type).values())
        if str(value) not in allowed:
            self.problems.append(f"{what} {value!r} is not one of {', '.join(allowed)}")

"""Import stage 4, constants: the robot vocabulary, the models' symbols, and phrase and number constants.

Quoted strings and integers become constants whose wording or value the lexicon keeps, so the standard
domain speaks of ``great-job`` and ``ms300`` where the original wrote ``"Great job"`` and ``300``.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence

from services.planner.io.legacy.inference import Signatures
from services.planner.io.legacy.lexicon import Lexicon, number_kind, number_name
from services.planner.io.legacy.names import fresh, slug
from services.planner.io.legacy.records import LegacyMethod, Term, Words, is_var
from services.planner.io.legacy.report import RepairLog
from services.planner.io.legacy.vocabulary import LATTICE, VOCABULARY
from services.planner.model import Param, Pos

# The names integers take (``ms300``, ``n3``): a phrase never takes one, even before the integer is met.
_NUMBER = re.compile(r"(ms|n)[0-9]+")


class Constants:
    """The domain's constants and their types, built from the methods, with the lexicon of their values."""

    def __init__(self, repairs: RepairLog) -> None:
        self.repairs = repairs
        self.types: dict[str, str] = {}  # constant → type
        self.phrases: dict[str, str] = {}  # the lexicon being built
        self.numbers: dict[str, int] = {}
        self.phrase_of: dict[str, str] = {}  # wording → phrase constant

    def collect(self, methods: Sequence[LegacyMethod], signatures: Signatures) -> None:
        """Symbols first (so phrases never take their names), then phrases and integers, in order of use.

        The whole robot vocabulary is declared, used or not, so that a state may name any of it.
        """
        for symbol in VOCABULARY:
            self.types[symbol] = VOCABULARY[symbol]
        uses = list(_uses(methods, signatures))
        for arg, slot, pos in uses:
            if isinstance(arg, str):
                self._symbol(arg, slot, pos)
        for arg, slot, pos in uses:
            if isinstance(arg, Words):
                self._phrase(arg.text, pos)
            elif isinstance(arg, int):
                self._number(arg, number_kind(slot), pos)

    def name(self, arg: Term, slot: str) -> str:
        """The standard name of a legacy argument (variables stay as they are)."""
        if isinstance(arg, str):
            return arg
        if isinstance(arg, Words):
            return self.phrase_of[arg.text]
        return number_name(arg, number_kind(slot))

    def declared(self) -> tuple[Param, ...]:
        """The robot's vocabulary, then state symbols, phrases, durations and numbers, for a readable file."""
        last = ("phrase", "duration", "number")

        def key(item: tuple[int, tuple[str, str]]) -> tuple[int, int]:
            i, (name, type_) = item
            if type_ not in last:
                return (0, i)
            return (1 + last.index(type_), self.numbers.get(name, i))

        ordered = sorted(enumerate(self.types.items()), key=key)
        return tuple(Param(name, type_) for _, (name, type_) in ordered)

    def lexicon(self, methods: Sequence[LegacyMethod]) -> Lexicon:
        return Lexicon(self.phrases, self.numbers, self._levels(methods))

    def _levels(self, methods: Sequence[LegacyMethod]) -> dict[str, int]:
        """Each phrase's level of help: the one level every method saying it is for, else 0."""
        seen: dict[str, set[int]] = {}
        for m in methods:
            level = _method_level(m)
            for c in m.subtasks:
                for a in c.args:
                    if isinstance(a, Words):
                        seen.setdefault(self.phrase_of[a.text], set()).add(level)
        return {name: next(iter(ls)) if len(ls) == 1 else 0 for name, ls in seen.items()}

    def _symbol(self, symbol: str, slot: str, pos: Pos) -> None:
        known = self.types.get(symbol)
        if known is None:
            # A word outside the robot's vocabulary takes the type its place asks for.
            self.types[symbol] = slot
        elif not LATTICE.leq(known, slot):
            narrowed = LATTICE.meet(known, slot) if symbol not in VOCABULARY else None
            if narrowed:
                self.types[symbol] = narrowed
            else:
                self.repairs.note(
                    "type-mismatch", f"{symbol} (a {known}) is used where a {slot} is expected", pos
                )

    def _phrase(self, text: str, pos: Pos) -> str:
        if text in self.phrase_of:
            return self.phrase_of[text]
        name = slug(text)
        # Names are compared case-insensitively, as everywhere in the import: a parser may fold case,
        # and then "upperLeft" said must not become the direction upperLeft.
        same = [t for c, t in self.types.items() if c.lower() == name]
        if any(t != "phrase" for t in same) or _NUMBER.fullmatch(name):
            # The same word as a symbol (e.g. "left"), or an integer constant's name: keep the two apart.
            name = "say-" + name
        name = fresh(name, self.types)
        self.types[name] = "phrase"
        self.phrase_of[text] = name
        self.phrases[name] = text
        self.repairs.note("phrase", f'"{text}" is the phrase constant {name}', pos)
        return name

    def _number(self, value: int, kind: str, pos: Pos) -> str:
        name = number_name(value, kind)
        if name not in self.types:
            self.types[name] = kind
            self.numbers[name] = value
            self.repairs.note(kind, f"{value} is the {kind} constant {name}", pos)
        return name


def _uses(methods: Sequence[LegacyMethod], signatures: Signatures) -> Iterator[tuple[Term, str, Pos]]:
    """Every constant argument with the type its place asks for (predicate places ask nothing)."""
    slot = signatures.slot
    for m in methods:
        for i, a in enumerate(m.task.args):
            if not is_var(a):
                yield a, slot(m.task.name, i), m.task.pos
        for c in m.precondition:
            yield from ((a, "object", c.pos) for a in c.args if not is_var(a))
        for c in m.subtasks:
            yield from ((a, slot(c.name, i), c.pos) for i, a in enumerate(c.args) if not is_var(a))


def _method_level(m: LegacyMethod) -> int:
    """The level of help a method is for, from its ``(level lN)`` condition (0 when it has none)."""
    levels = {str(c.args[0]) for c in m.precondition if c.name == "level" and len(c.args) == 1}
    only = levels.pop() if len(levels) == 1 else ""
    return int(only[1:]) if re.fullmatch(r"l[1-4]", only) else 0

"""The phrase lexicon: what phrase and number constants stand for, how they are named, and its TOML file."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Sequence

import msgspec

from services.planner.io.legacy.vocabulary import LATTICE


class Lexicon(msgspec.Struct, frozen=True):
    """What the symbolic constants stand for: a phrase's wording, a duration's or number's integer.

    ``levels`` gives a phrase's directness on the level-of-help scale (1..4) when every method that says
    it is for one level, 0 otherwise, as the project lexicon (``hddl/lexicon.toml``) grades its phrases.
    """

    phrases: dict[str, str] = {}
    numbers: dict[str, int] = {}
    levels: dict[str, int] = {}

    def render(self, symbol: str) -> str | int:
        """The original's value of a constant (a phrase's words, ``ms300`` → 300); others stay as they are."""
        if symbol in self.phrases:
            return self.phrases[symbol]
        return self.numbers.get(symbol, symbol)

    def render_step(self, name: str, args: Sequence[str]) -> tuple[str, tuple[str | int, ...]]:
        """A plan step with its arguments rendered as the original wrote them."""
        return name, tuple(self.render(a) for a in args)

    def merged(self, other: Lexicon) -> Lexicon:
        """This lexicon with ``other``'s entries added (``other`` wins where both name a constant)."""
        return Lexicon(
            {**self.phrases, **other.phrases},
            {**self.numbers, **other.numbers},
            {**self.levels, **other.levels},
        )


def number_kind(slot: str) -> str:
    """An integer where a duration is expected is a duration (``ms300``); anywhere else a number (``n3``)."""
    return "duration" if slot != "object" and LATTICE.leq(slot, "duration") else "number"


def number_name(value: int, kind: str) -> str:
    """The constant an integer becomes: ``ms300`` for a duration, ``n3`` for a number."""
    return f"ms{value}" if kind == "duration" else f"n{value}"


def lexicon_toml(lexicon: Lexicon, comment: str = "") -> str:
    """The lexicon in the project lexicon's format (``hddl/lexicon.toml``), plus the integers.

    ``[phrase.NAME]`` with its ``level`` and its one English wording; ``[number]`` gives each duration or
    number constant its integer (the project renders ``ms<N>`` by itself; the table keeps it explicit).
    """
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    parts = [f'{head}\n[lexicon]\ndefault = "en"\n']
    for name, text in lexicon.phrases.items():
        parts.append(
            f"\n[phrase.{name}]\nlevel = {lexicon.levels.get(name, 0)}\nen = [{_toml_string(text)}]\n"
        )
    if lexicon.numbers:
        parts.append("\n[number]\n" + "".join(f"{k} = {v}\n" for k, v in lexicon.numbers.items()))
    return "".join(parts)


def _toml_string(text: str) -> str:
    # A TOML basic string: JSON's escapes (\" \\ \n \uXXXX) are all valid TOML escapes.
    return json.dumps(text, ensure_ascii=False)


def read_lexicon(text: str) -> Lexicon:
    """A lexicon written by :func:`lexicon_toml` (a phrase's first English wording is its wording)."""
    data = tomllib.loads(text)
    entries = data.get("phrase", {})
    return Lexicon(
        {name: entry["en"][0] for name, entry in entries.items()},
        {k: int(v) for k, v in data.get("number", {}).items()},
        {name: int(entry.get("level", 0)) for name, entry in entries.items()},
    )

"""The phrase lexicon: phrase symbols to their wordings per language, term symbols to names (TOML)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import msgspec

from services.planner.behaviour.models import LEXICON
from shared.cache import load_toml


class Phrase(msgspec.Struct, frozen=True):
    level: int
    wordings: dict[str, tuple[str, ...]]


class Lexicon(msgspec.Struct, frozen=True):
    """Phrase symbols to wordings per language, term symbols to names; falls back to ``default``."""

    default: str
    phrases: dict[str, Phrase]
    terms: dict[str, dict[str, str]]

    def wordings(self, phrase: str, a: str, b: str, language: str | None = None) -> tuple[str, ...]:
        """Every way of saying ``phrase`` with its slots filled."""
        entry = self.phrases.get(phrase)
        if entry is None:
            return (phrase,)  # an unknown symbol is said as written (the consistency tests forbid it)
        lang = language or self.default
        texts = entry.wordings.get(lang) or entry.wordings[self.default]
        slot_a, slot_b = self.term(a, lang), self.term(b, lang)
        return tuple(t.replace("{a}", slot_a).replace("{b}", slot_b) for t in texts)

    def term(self, symbol: str, language: str) -> str:
        names = self.terms.get(symbol)
        if names is None:
            return symbol.replace("-", " ")
        return names.get(language, names.get(self.default, symbol))


def load_lexicon(paths: str | Path | Sequence[str | Path] = LEXICON) -> Lexicon:
    """The lexicon of one file, or of several merged in order (a task domain's over the shared one);
    a ValueError names a phrase or term that two files both define."""
    files = [paths] if isinstance(paths, str | Path) else list(paths)
    if not files:
        raise ValueError("no lexicon file given")
    default = ""
    phrases: dict[str, Phrase] = {}
    terms: dict[str, dict[str, str]] = {}
    where: dict[str, str] = {}
    for path in files:
        data = load_toml(path)
        default = default or data.get("lexicon", {}).get("default", "en")
        for name, entry in data.get("phrase", {}).items():
            _once(where, f"phrase {name}", path)
            wordings = {k: tuple(v) for k, v in entry.items() if k != "level"}
            if default not in wordings:
                raise ValueError(f"{path}: phrase {name} has no '{default}' wording")
            phrases[name] = Phrase(int(entry.get("level", 0)), wordings)
        for name, names in data.get("term", {}).items():
            _once(where, f"term {name}", path)
            terms[name] = names
    return Lexicon(default, phrases, terms)


def _once(where: dict[str, str], what: str, path: str | Path) -> None:
    if what in where:
        raise ValueError(f"{path}: {what} is defined in {where[what]} already")
    where[what] = str(path)

"""Names: phrase slugs, valid HDDL names for what the original wrote, fresh names beside taken ones."""

from __future__ import annotations

import re
from collections.abc import Iterable

_NAME = re.compile(r"[a-zA-Z][a-zA-Z0-9_-]*")


def slug(text: str, words: int = 8, width: int = 40) -> str:
    """A readable constant name for a phrase: ``"Great job"`` → ``great-job`` (its first words)."""
    parts = re.findall(r"[a-z0-9]+", text.lower().replace("'", ""))[:words]
    while len(parts) > 3 and len("-".join(parts)) > width:
        parts.pop()
    name = "-".join(parts) or "phrase"
    return name if name[0].isalpha() else "p-" + name


def valid_name(name: str) -> str:
    """``name`` if it is a valid HDDL name, else the nearest one (runs of other characters become ``-``)."""
    if _NAME.fullmatch(name):
        return name
    cleaned = re.sub(r"[^a-zA-Z0-9_-]+", "-", name).strip("-") or "unnamed"
    return cleaned if cleaned[0].isalpha() else "x-" + cleaned


def fresh(wanted: str, taken: Iterable[str]) -> str:
    """``wanted``, or ``wanted-2``, ``wanted-3``… if taken (compared case-insensitively: parsers may fold case)."""
    lower = {t.lower() for t in taken}
    name, n = wanted, 1
    while name.lower() in lower:
        n += 1
        name = f"{wanted}-{n}"
    return name

"""Compose several domain files into one domain: a reusable library plus a task's own file.

Declarations are merged by name. The same declaration twice (same name, same definition) is kept once;
the same name with a different definition is a clash, reported with both places. Methods keep file
order, earlier files first, so the `first` strategy tries them in the order the files were given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from services.planner.errors import Diagnostic, HddlError
from services.planner.model import NOWHERE, Domain


def _same(a: Any, b: Any) -> bool:
    """Equal definitions, ignoring where they were written."""
    return _strip(a) == _strip(b)


def _strip(value: Any) -> Any:
    fields = getattr(value, "__struct_fields__", None)
    if fields is None:
        if isinstance(value, tuple):
            return tuple(_strip(v) for v in value)
        return value
    return (type(value).__name__, *(_strip(getattr(value, f)) for f in fields if f != "pos"))


def _merge(
    kind: str, groups: Sequence[Sequence[Any]], key: Callable[[Any], str]
) -> tuple[tuple, list[Diagnostic]]:
    kept: dict[str, Any] = {}
    clashes: list[Diagnostic] = []
    for group in groups:
        for item in group:
            name = key(item)
            first = kept.get(name)
            if first is None:
                kept[name] = item
            elif not _same(first, item):
                where = getattr(item, "pos", NOWHERE)
                clashes.append(
                    Diagnostic(f"{kind} '{name}' clashes with its definition at {first.pos}", where)
                )
    return tuple(kept.values()), clashes


def compose(domains: Sequence[Domain]) -> Domain:
    """One domain from several; raises HddlError listing every clash."""
    if len(domains) == 1:
        return domains[0]
    merged: dict[str, tuple] = {}
    problems: list[Diagnostic] = []
    by_name = lambda d: d.name  # noqa: E731
    for field, kind in (
        ("types", "type"),
        ("constants", "constant"),
        ("predicates", "predicate"),
        ("tasks", "task"),
        ("methods", "method"),
        ("actions", "action"),
    ):
        merged[field], clashes = _merge(kind, [getattr(d, field) for d in domains], by_name)
        problems.extend(clashes)
    if problems:
        raise HddlError(problems)
    requirements = tuple(dict.fromkeys(r for d in domains for r in d.requirements))
    sources = tuple(s for d in domains for s in d.sources)
    last = domains[-1]
    return Domain(last.name, requirements, sources=sources, pos=last.pos, **merged)

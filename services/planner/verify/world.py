"""The objects of a problem (constants included) and the type hierarchy they live in."""

from __future__ import annotations

from services.planner.model import Domain, Problem
from services.planner.validate import type_names


class World:
    """Which types each object has and which objects each type has, subtypes included."""

    def __init__(self, domain: Domain, problem: Problem) -> None:
        self.parents: dict[str, set[str]] = {}
        for t in domain.types:
            self.parents.setdefault(t.name, set()).update(t.parents)
        self.types_of: dict[str, set[str]] = {}
        for obj in (*domain.constants, *problem.objects):
            self.types_of.setdefault(obj.name, set()).update(type_names(obj.type))
        # Asked for at every argument and quantifier, so each is worked out once per type.
        self._ancestors: dict[str, frozenset[str]] = {}
        self._members: dict[str, tuple[str, ...]] = {}
        self._typed: dict[tuple[str, str], bool] = {}  # (object, type) -> has_type

    def ancestors(self, type_name: str) -> frozenset[str]:
        """``type_name``, every type above it, and ``object`` (the implicit root)."""
        if type_name not in self._ancestors:
            seen, todo = {type_name, "object"}, [type_name]
            while todo:
                for parent in self.parents.get(todo.pop(), ()):
                    if parent not in seen:
                        seen.add(parent)
                        todo.append(parent)
            self._ancestors[type_name] = frozenset(seen)
        return self._ancestors[type_name]

    def has_type(self, obj: str, type_name: str) -> bool:
        """Whether ``obj`` is of ``type_name`` (or of one of its subtypes, or of one of its ``either``
        alternatives)."""
        key = (obj, type_name)
        found = self._typed.get(key)
        if found is None:
            wanted = frozenset(type_names(type_name))
            found = any(not wanted.isdisjoint(self.ancestors(t)) for t in self.types_of.get(obj, ()))
            self._typed[key] = found
        return found

    def members(self, type_name: str) -> tuple[str, ...]:
        """Every object of ``type_name`` (subtypes included), in declaration order."""
        if type_name not in self._members:
            self._members[type_name] = tuple(o for o in self.types_of if self.has_type(o, type_name))
        return self._members[type_name]

    def describe(self, obj: str) -> str:
        """The types ``obj`` is declared with, for messages."""
        return " or ".join(sorted(self.types_of.get(obj, ()))) or "untyped"

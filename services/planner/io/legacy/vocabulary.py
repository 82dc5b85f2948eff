"""The robot vocabulary the original's models use (its README): types, symbols, actions, type lattice."""

from __future__ import annotations

from collections.abc import Sequence

from services.planner.model import Param, TypeDecl

# Types follow the project ontology's names. `left`/`right` are a gaze direction, an arm and a tilt side
# at once, and `default` both an arm pose and an expression: the original used one symbol for each, and
# facts pass them through variables into actions, so they get types with several parents.
TYPES: tuple[TypeDecl, ...] = (
    TypeDecl("phrase"),
    TypeDecl("duration"),
    TypeDecl("number"),
    TypeDecl("point-direction"),
    TypeDecl("look-direction", ("point-direction",)),
    TypeDecl("arm"),
    TypeDecl("tilt-side"),
    TypeDecl("tilt-amount"),
    TypeDecl("emotion"),
    TypeDecl("side", ("look-direction", "arm", "tilt-side")),
    TypeDecl("neutral", ("point-direction", "emotion")),
)

VOCABULARY: dict[str, str] = {
    **dict.fromkeys(
        ("upperLeft", "up", "upperRight", "center", "lowerLeft", "down", "lowerRight"), "look-direction"
    ),
    **dict.fromkeys(("left", "right"), "side"),
    **dict.fromkeys(("upwards", "straightOut", "downwards"), "point-direction"),
    "default": "neutral",
    "both": "arm",
    **dict.fromkeys(("happy", "confused", "thinking", "scared", "terrified", "love", "looking"), "emotion"),
    **dict.fromkeys(("small", "large"), "tilt-amount"),
}

# Anything can be spoken: a phrase says its wording, any other symbol (a piece, a direction) its name.
PRIMITIVES: dict[str, tuple[Param, ...]] = {
    "SayText": (Param("?text", "object"),),
    "PointAt": (Param("?direction", "point-direction"), Param("?arm", "arm")),
    "LookInDirection": (Param("?direction", "look-direction"),),
    "SetEyes": (Param("?emotion", "emotion"),),
    "TiltHead": (Param("?side", "tilt-side"), Param("?amount", "tilt-amount")),
    "Pause": (Param("?milliseconds", "duration"),),
}

REQUIREMENTS = (":typing", ":hierarchy", ":method-preconditions")


class Lattice:
    """The type hierarchy, for the most specific common subtype and the least common supertype."""

    def __init__(self, types: Sequence[TypeDecl]) -> None:
        self.parents = {t.name: t.parents for t in types}
        self.up = {t: self._ancestors(t) for t in ("object", *self.parents)}

    def _ancestors(self, name: str) -> frozenset[str]:
        seen, todo = {name}, [name]
        while todo:
            for p in self.parents.get(todo.pop(), ()):
                if p not in seen:
                    seen.add(p)
                    todo.append(p)
        return frozenset(seen | {"object"})

    def _above(self, name: str) -> frozenset[str] | set[str]:
        # An undeclared type is a leaf right under object.
        return self.up.get(name, {name, "object"})

    def leq(self, sub: str, sup: str) -> bool:
        return sup in self._above(sub)

    def meet(self, a: str, b: str) -> str | None:
        """The most specific type both allow, or None when no declared type is under both."""
        if self.leq(a, b):
            return a
        if self.leq(b, a):
            return b
        common = [t for t in self.up if self.leq(t, a) and self.leq(t, b)]
        top = [t for t in common if not any(u != t and self.leq(t, u) for u in common)]
        return top[0] if len(top) == 1 else None

    def join(self, a: str, b: str) -> str:
        """The least type above both, or object when there is no single one."""
        common = self._above(a) & self._above(b)
        low = [t for t in common if not any(u != t and self.leq(u, t) for u in common)]
        return low[0] if len(low) == 1 else "object"


LATTICE = Lattice(TYPES)

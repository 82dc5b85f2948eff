"""Diagnostics: every problem with a model or plan, named by place, and the one error type that carries them."""

from __future__ import annotations

import msgspec

from services.planner.model import NOWHERE, Pos


class Diagnostic(msgspec.Struct, frozen=True):
    """One problem: where it is, what it is, and (for syntax errors) the offending line with a caret."""

    message: str
    pos: Pos = NOWHERE
    excerpt: str = ""

    def __str__(self) -> str:
        text = f"{self.pos}: {self.message}" if self.pos.line else f"{self.pos.file}: {self.message}"
        return f"{text}\n{self.excerpt}" if self.excerpt else text


class HddlError(Exception):
    """A model that cannot be used; ``diagnostics`` lists every problem found, in source order."""

    def __init__(self, diagnostics: list[Diagnostic] | Diagnostic) -> None:
        if isinstance(diagnostics, Diagnostic):
            diagnostics = [diagnostics]
        self.diagnostics = list(diagnostics)
        super().__init__("\n".join(str(d) for d in self.diagnostics))


def excerpt(text: str, line: int, column: int) -> str:
    """The source line ``line`` with a caret under ``column`` (both 1-based)."""
    lines = text.splitlines()
    if not 1 <= line <= len(lines):
        return ""
    src = lines[line - 1].expandtabs(1)
    return f"    {src}\n    {' ' * max(column - 1, 0)}^"

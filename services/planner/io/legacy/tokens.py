"""The dialect's tokenizer: tokens, nested lists with positions, top-level forms with headings dropped.

The lark grammar stays standard; this small tokenizer takes what the original's forgiving reader took:
quoted strings, bare integers, any run of other characters as a word.
"""

from __future__ import annotations

import bisect
import re
from collections.abc import Iterator
from typing import NamedTuple

from services.planner.errors import Diagnostic, HddlError, excerpt
from services.planner.io.legacy.report import RepairLog
from services.planner.model import Pos

_TOKEN = re.compile(
    r'(?P<space>\s+)|(?P<comment>;[^\n]*)|(?P<open>\()|(?P<close>\))|(?P<string>"[^"]*")|(?P<bad>")|(?P<word>[^\s()";]+)'
)


class Tok(NamedTuple):
    """A token: ``kind`` is word, var, int or string (a string's text without its quotes), or ( and )."""

    kind: str
    text: str
    pos: Pos


class Group(NamedTuple):
    """A parenthesised list of tokens and lists, at the position of its ``(``."""

    items: list[Tok | Group]
    pos: Pos


Node = Tok | Group


class Source:
    """A file's text with a way to turn offsets into positions."""

    def __init__(self, text: str, file: str) -> None:
        self.text, self.file = text, file
        self._starts = [0] + [m.end() for m in re.finditer("\n", text)]

    def pos(self, offset: int) -> Pos:
        line = bisect.bisect_right(self._starts, offset)
        return Pos(self.file, line, offset - self._starts[line - 1] + 1)

    def error(self, message: str, offset: int) -> HddlError:
        pos = self.pos(offset)
        return HddlError(Diagnostic(message, pos, excerpt(self.text, pos.line, pos.column)))


def _tokens(src: Source) -> Iterator[Tok]:
    for m in _TOKEN.finditer(src.text):
        kind = m.lastgroup
        if kind in ("space", "comment"):
            continue
        if kind == "bad":
            raise src.error("unterminated string", m.start())
        text = m.group()
        if kind == "string":
            yield Tok("string", text[1:-1], src.pos(m.start()))
        elif kind == "word":
            yield Tok(_word_kind(text), text, src.pos(m.start()))
        else:
            yield Tok(text, text, src.pos(m.start()))


def _word_kind(text: str) -> str:
    if text.startswith("?"):
        return "var"
    return "int" if text.isdigit() else "word"


def top_level(src: Source, repairs: RepairLog) -> list[Node]:
    """Every top-level item: lists, and the words the original wrote between them."""
    stack: list[Group] = []
    items: list[Node] = []
    for tok in _tokens(src):
        if tok.kind == "(":
            stack.append(Group([], tok.pos))
        elif tok.kind == ")":
            if not stack:
                repairs.note("stray-paren", "unmatched ')' dropped", tok.pos)
                continue
            done = stack.pop()
            (stack[-1].items if stack else items).append(done)
        else:
            (stack[-1].items if stack else items).append(tok)
    if stack:
        raise HddlError(Diagnostic("'(' is never closed", stack[-1].pos))
    return items


def forms(src: Source, repairs: RepairLog) -> list[Group]:
    """The top-level forms; the free-text headings between them (``7 WARM UP (RAPPORT);``) are dropped.

    A heading is every top-level item on a line that holds a bare word, lists included.
    """
    items = top_level(src, repairs)
    heading_lines = {i.pos.line for i in items if isinstance(i, Tok)}
    headings: dict[int, list[Node]] = {}
    found: list[Group] = []
    for item in items:
        if item.pos.line in heading_lines and not _is_form(item):
            headings.setdefault(item.pos.line, []).append(item)
        else:
            found.append(item)  # type: ignore[arg-type]  # only lists start a line without words
    for parts in headings.values():
        text = " ".join(flat(p) for p in parts)
        repairs.note("heading", f'free-text heading "{text}" dropped', parts[0].pos)
    return found


def _is_form(node: Node) -> bool:
    name = head(node)
    return name is not None and name.lower() in (":method", ":action", "define")


def word(node: Node) -> str | None:
    """A bare word's text (not a variable, integer or string), else None."""
    return node.text if isinstance(node, Tok) and node.kind == "word" else None


def head(node: Node) -> str | None:
    """The word a list starts with (``:method``, ``and``, a call's name), else None."""
    return word(node.items[0]) if isinstance(node, Group) and node.items else None


def is_keyword(node: Node) -> bool:
    return isinstance(node, Tok) and node.text.startswith(":")


def flat(node: Node) -> str:
    """A node written back as text, for messages."""
    return node.text if isinstance(node, Tok) else "(" + " ".join(flat(i) for i in node.items) + ")"

"""The dialect reader: a file's forms into legacy records as the original meant them, repairing only syntax.

Headings, keyword typos, a missing ``and`` and unquoted speech are repaired. An empty ``:precondition()``
is read as empty: the original read the subtasks below it as preconditions, which is why, as published,
it found no plan for its own scenarios.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

from services.planner.errors import Diagnostic, HddlError
from services.planner.io.legacy.records import Call, LegacyAction, LegacyMethod, LegacyModel, Term, Words
from services.planner.io.legacy.report import RepairLog
from services.planner.io.legacy.tokens import (
    Group,
    Node,
    Source,
    Tok,
    flat,
    forms,
    head,
    is_keyword,
    top_level,
    word,
)
from services.planner.io.parser import read_text
from services.planner.model import NOWHERE, Pos

_KEYWORDS = {
    ":parameters",
    ":task",
    ":precondition",
    ":ordered-subtasks",
    ":ordered-tasks",
    ":subtasks",
    ":tasks",
    ":effect",
}

# Calls whose words are speech: bare words there are one unquoted sentence, not several arguments.
_SPEECH = {"saytext", "saytextandpause"}

# A form's ``:keyword value`` pairs, each with the keyword's position; a keyword may stand without value.
Fields = dict[str, tuple[Node | None, Pos]]


class _Reader:
    """Reads one file's forms into legacy records, collecting the syntax repairs."""

    def __init__(self, src: Source) -> None:
        self.src = src
        self.repairs = RepairLog()
        self.methods: list[LegacyMethod] = []
        self.actions: list[LegacyAction] = []

    def read(self) -> LegacyModel:
        for form in forms(self.src, self.repairs):
            self._form(form)
        return LegacyModel(tuple(self.methods), tuple(self.actions), tuple(self.repairs))

    def note(self, kind: str, message: str, pos: Pos) -> None:
        self.repairs.note(kind, message, pos)

    def _form(self, form: Group) -> None:
        name = head(form)
        key = name.lower() if name else ""
        if key in (":method", ":action"):
            named = self._named(form, key[1:])
            if named is not None:
                read = self._method if key == ":method" else self._action
                read(form, *named)
        elif key == "define":
            for item in form.items[1:]:
                if isinstance(item, Group):
                    self._form(item)
        elif key not in ("domain", ":requirements", ":types", ":predicates", ":constants"):
            self.note(
                "unknown-form", f"form '({name or '…'} …)' is not a method or action; dropped", form.pos
            )

    # --- keywords ---------------------------------------------------------------------------------

    def _named(self, form: Group, what: str) -> tuple[str, Fields] | None:
        """A method's or action's name and fields, or None (noted) when it has no name."""
        name = word(form.items[1]) if len(form.items) > 1 else None
        if name is None:
            self.note("unknown-form", f"{what} without a name dropped", form.pos)
            return None
        return name, self._fields(form.items[2:])

    def _fields(self, items: Sequence[Node]) -> Fields:
        """``:keyword value`` pairs; keyword typos (``::ordered-subtasks``, ``:precondition:``) fixed."""
        fields: Fields = {}
        i = 0
        while i < len(items):
            item = items[i]
            if not (isinstance(item, Tok) and item.text.startswith(":")):
                self.note("stray-item", "item outside any keyword dropped", item.pos)
                i += 1
                continue
            key = self._keyword(item)
            value = items[i + 1] if i + 1 < len(items) and not is_keyword(items[i + 1]) else None
            if key:
                fields[key] = (value, item.pos)
            i += 2 if value is not None else 1
        return fields

    def _keyword(self, tok: Tok) -> str | None:
        key = ":" + tok.text.strip(":").lower()
        if key not in _KEYWORDS:
            self.note("unknown-keyword", f"unknown keyword '{tok.text}' and its value dropped", tok.pos)
            return None
        if tok.text.lower() != key:
            self.note("keyword-typo", f"'{tok.text}' read as '{key}'", tok.pos)
        return {":ordered-tasks": ":ordered-subtasks", ":tasks": ":subtasks"}.get(key, key)

    # --- methods and actions ----------------------------------------------------------------------

    def _method(self, form: Group, name: str, fields: Fields) -> None:
        task = self._task(fields, name, form.pos)
        if task is None:
            return
        self.methods.append(
            LegacyMethod(
                name,
                self._params(fields),
                task,
                self._precondition(fields, name),
                self._subtasks(fields, name),
                form.items[1].pos,
            )
        )

    def _task(self, fields: Fields, name: str, pos: Pos) -> Call | None:
        node, _ = fields.get(":task", (None, pos))
        task = self._call(node) if isinstance(node, Group) else None
        if task is None:
            self.note("unknown-form", f"method {name} has no ':task'; dropped", pos)
        return task

    def _params(self, fields: Fields) -> tuple[str, ...]:
        node, _ = fields.get(":parameters", (None, NOWHERE))
        if not isinstance(node, Group):
            return ()
        # Types are ignored here: the importer infers them from use.
        return tuple(t.text for t in node.items if isinstance(t, Tok) and t.kind == "var")

    def _action(self, form: Group, name: str, fields: Fields) -> None:
        for key in (":precondition", ":effect"):
            node, pos = fields.get(key, (None, NOWHERE))
            if isinstance(node, Group) and node.items:
                self.note(
                    "action-body", f"{key} of action {name} dropped (the robot's actions have none)", pos
                )
        self.actions.append(LegacyAction(name, self._params(fields), form.items[1].pos))

    # --- conditions and subtasks ------------------------------------------------------------------

    def _precondition(self, fields: Fields, method: str) -> tuple[Call, ...]:
        node, pos = fields.get(":precondition", (None, NOWHERE))
        if node is None:
            return ()
        if isinstance(node, Group) and not node.items:
            self.note(
                "empty-precondition",
                f"empty ':precondition()' of {method} read as no condition "
                "(the original read the subtasks below it as preconditions, so the method never applied)",
                pos,
            )
            return ()
        return tuple(self._conditions(node, method))

    def _conditions(self, node: Node, method: str) -> Iterator[Call]:
        if not isinstance(node, Group):
            self.note("stray-item", f"precondition of {method} is not a list; dropped", node.pos)
            return
        # Without `and`, only a list of lists is a conjunction: `(p a)` is one condition.
        bare = all(isinstance(i, Group) for i in node.items)
        missing = f"precondition of {method} lists conditions without 'and'; read as 'and'"
        for part in self._conjuncts(node, bare, missing):
            yield from self._condition(part, method)

    def _condition(self, node: Node, method: str) -> Iterator[Call]:
        name = head(node)
        if name and name.lower() == "not":
            self.note(
                "negative-condition",
                f"negative condition in {method} dropped (the original tested positive atoms only)",
                node.pos,
            )
            return
        call = self._call(node) if isinstance(node, Group) else None
        if call is None:
            self.note("stray-item", f"unreadable condition in {method} dropped", node.pos)
        else:
            yield call

    def _subtasks(self, fields: Fields, method: str) -> tuple[Call, ...]:
        if ":subtasks" in fields:
            node, pos = fields[":subtasks"]
            self.note("unordered-subtasks", f"':subtasks' of {method} read in the order written", pos)
        else:
            node, pos = fields.get(":ordered-subtasks", (None, NOWHERE))
        if not isinstance(node, Group) or not node.items:
            return ()
        # A list not starting with a word is a sequence of subtasks, whatever its items are.
        missing = f"subtasks of {method} listed without 'and'; read in order"
        calls = (self._subtask(p) for p in self._conjuncts(node, True, missing))
        return tuple(c for c in calls if c is not None)

    def _conjuncts(self, node: Group, bare: bool, missing: str) -> Sequence[Node]:
        """The parts of ``(and …)``; with ``bare``, a list not starting with a word is one too (noted)."""
        name = head(node)
        if name and name.lower() == "and":
            return node.items[1:]
        if name is None and bare:
            self.note("missing-and", missing, node.pos)
            return node.items
        return [node]

    def _subtask(self, node: Node) -> Call | None:
        # `(id (name args))` is standard HDDL; the dialect never names subtasks, but a mixed file might.
        if isinstance(node, Group) and len(node.items) == 2 and isinstance(node.items[1], Group):
            node = node.items[1]
        call = self._call(node) if isinstance(node, Group) else None
        if call is None:
            self.note("stray-item", "unreadable subtask dropped", node.pos)
        return call

    def _call(self, node: Group) -> Call | None:
        """A list read as ``(name args…)``, or None when it does not start with a name."""
        name = head(node)
        if name is None:
            return None
        toks = [i for i in node.items[1:] if isinstance(i, Tok)]
        if len(toks) < len(node.items) - 1:
            self.note("stray-item", f"nested list in ({name} …) dropped", node.pos)
        if name.lower() in _SPEECH and len(toks) > 1 and all(t.kind == "word" for t in toks):
            text = " ".join(t.text for t in toks)
            self.note("unquoted-text", f'unquoted words in ({name} …) read as one phrase "{text}"', node.pos)
            return Call(name, (Words(text),), node.pos)
        return Call(name, tuple(_term(t) for t in toks), node.items[0].pos)


def _term(tok: Tok) -> Term:
    if tok.kind == "string":
        return Words(tok.text)
    if tok.kind == "int":
        return int(tok.text)
    return tok.text


def read_legacy(text: str, file: str = "<string>") -> LegacyModel:
    """Read one file of the original's dialect, repairing its syntax; raises HddlError if it cannot."""
    return _Reader(Source(text, file)).read()


def read_legacy_files(*paths: str | Path) -> LegacyModel:
    """Read several files as one model, methods in the order the files are given."""
    parts = [read_legacy(read_text(p), str(p)) for p in paths]
    return LegacyModel(
        tuple(m for p in parts for m in p.methods),
        tuple(a for p in parts for a in p.actions),
        tuple(r for p in parts for r in p.repairs),
    )


def read_calls(text: str, file: str, expected: str = "a fact such as (level l2)") -> list[Call]:
    """The lists of a state or request text, read as calls (``expected`` says what one is, for errors).

    Its syntax repairs are not kept: a state or request is checked against the model instead.
    """
    reader = _Reader(Source(text, file))
    calls = []
    for item in top_level(reader.src, reader.repairs):
        call = reader._call(item) if isinstance(item, Group) else None
        if call is None:
            raise HddlError(Diagnostic(f"expected {expected}, found '{flat(item)}'", item.pos))
        calls.append(call)
    return calls

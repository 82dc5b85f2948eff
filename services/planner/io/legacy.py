"""Import the original sarBehaviorGen models (a loose HDDL dialect) as a standard Domain plus a phrase lexicon.

The original system (Wilson & Yang, HRI 2024) read its models with a forgiving Pyhop-style reader: no
declarations, free-text headings between methods, quoted strings and integers as arguments, keyword typos,
names in mixed case. This module has its own small tokenizer for that dialect (the lark grammar stays
standard) and works in two stages:

1. :func:`read_legacy` reads a file into :class:`LegacyMethod` / :class:`LegacyAction` records as the
   original meant them, repairing only syntax (headings, keyword typos, a missing ``and``, unquoted speech).
   An empty ``:precondition()`` is read as empty: the original read the subtasks below it as preconditions,
   which is why, as published, it found no plan for its own scenarios.
2. :func:`import_legacy` turns those records into a typed standard :class:`Domain`: names unified, methods
   given unique names and their parameters, tasks and predicates declared from use, types inferred, quoted
   strings and integers replaced by constants whose wording the :class:`Lexicon` keeps.

:func:`legacy_problem` turns a state and a request written the original's way into a standard problem.
Every repair is a :class:`Repair` naming file:line and what was done.
"""

from __future__ import annotations

import bisect
import difflib
import json
import re
import tomllib
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

import msgspec

from services.planner.errors import Diagnostic, HddlError, excerpt
from services.planner.model import (
    NOWHERE,
    TRUE,
    Action,
    And,
    Atom,
    Domain,
    Method,
    Ordering,
    Param,
    Pos,
    Predicate,
    Problem,
    Subtask,
    Task,
    TaskNetwork,
    TypeDecl,
)

# --- the robot vocabulary the original's models use (its README) -------------------------------------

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

# Calls whose words are speech: bare words there are one unquoted sentence, not several arguments.
_SPEECH = {"saytext", "saytextandpause"}
_NAME = re.compile(r"[a-zA-Z][a-zA-Z0-9_-]*")


# --- records ----------------------------------------------------------------------------------------


class Words(msgspec.Struct, frozen=True):
    """A quoted string of the original (what the robot says, or a piece such as "small blue triangle")."""

    text: str


# A legacy argument: a symbol or ?variable (str), an integer, or quoted words.
Term = str | int | Words


class Call(msgspec.Struct, frozen=True):
    """``(name args…)``: a subtask, a task head or a precondition atom."""

    name: str
    args: tuple[Term, ...] = ()
    pos: Pos = NOWHERE


class LegacyMethod(msgspec.Struct, frozen=True):
    name: str
    params: tuple[str, ...]
    task: Call
    precondition: tuple[Call, ...] = ()
    subtasks: tuple[Call, ...] = ()
    pos: Pos = NOWHERE


class LegacyAction(msgspec.Struct, frozen=True):
    name: str
    params: tuple[str, ...] = ()
    pos: Pos = NOWHERE


class Repair(msgspec.Struct, frozen=True):
    """One thing the importer changed or inferred, where, and why."""

    kind: str
    message: str
    pos: Pos = NOWHERE

    def __str__(self) -> str:
        if self.pos == NOWHERE:
            return self.message
        where = f"{self.pos.file}:{self.pos.line}" if self.pos.line else self.pos.file
        return f"{where}: {self.message}"


class LegacyModel(msgspec.Struct, frozen=True):
    """What :func:`read_legacy` read: methods in file order, declared actions, syntax repairs."""

    methods: tuple[LegacyMethod, ...] = ()
    actions: tuple[LegacyAction, ...] = ()
    repairs: tuple[Repair, ...] = ()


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
        return name, tuple(self.render(a) for a in args)

    def merged(self, other: Lexicon) -> Lexicon:
        return Lexicon(
            {**self.phrases, **other.phrases},
            {**self.numbers, **other.numbers},
            {**self.levels, **other.levels},
        )


class Imported(msgspec.Struct, frozen=True):
    """The result of an import: the standard domain, its lexicon, every repair, and what was read."""

    domain: Domain
    lexicon: Lexicon
    repairs: tuple[Repair, ...]
    legacy: LegacyModel


class Scenario(msgspec.Struct, frozen=True):
    """A request in the original's form as a standard problem, with the lexicon of its new phrases."""

    problem: Problem
    lexicon: Lexicon
    repairs: tuple[Repair, ...] = ()


# --- tokens and lists -------------------------------------------------------------------------------

_TOKEN = re.compile(
    r'(?P<space>\s+)|(?P<comment>;[^\n]*)|(?P<open>\()|(?P<close>\))|(?P<string>"[^"]*")|(?P<bad>")|(?P<word>[^\s()";]+)'
)


class _Tok(NamedTuple):
    kind: str  # word, var, int, string
    text: str
    pos: Pos


class _List(NamedTuple):
    items: list[_Tok | _List]
    pos: Pos


_Node = _Tok | _List


class _Source:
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


def _tokens(src: _Source) -> Iterator[_Tok]:
    for m in _TOKEN.finditer(src.text):
        kind = m.lastgroup
        if kind in ("space", "comment"):
            continue
        if kind == "bad":
            raise src.error("unterminated string", m.start())
        text = m.group()
        if kind == "string":
            yield _Tok("string", text[1:-1], src.pos(m.start()))
        elif kind == "word":
            yield _Tok(_word_kind(text), text, src.pos(m.start()))
        else:
            yield _Tok(text, text, src.pos(m.start()))


def _word_kind(text: str) -> str:
    if text.startswith("?"):
        return "var"
    return "int" if text.isdigit() else "word"


def _top_level(src: _Source, repairs: list[Repair]) -> list[_Node]:
    """Every top-level item: lists, and the words the original wrote between them."""
    stack: list[_List] = []
    items: list[_Node] = []
    for tok in _tokens(src):
        if tok.kind == "(":
            stack.append(_List([], tok.pos))
        elif tok.kind == ")":
            if not stack:
                repairs.append(Repair("stray-paren", "unmatched ')' dropped", tok.pos))
                continue
            done = stack.pop()
            (stack[-1].items if stack else items).append(done)
        else:
            (stack[-1].items if stack else items).append(tok)
    if stack:
        raise HddlError(Diagnostic("'(' is never closed", stack[-1].pos))
    return items


def _forms(src: _Source, repairs: list[Repair]) -> list[_List]:
    """The top-level forms; the free-text headings between them (``7 WARM UP (RAPPORT);``) are dropped.

    A heading is every top-level item on a line that holds a bare word, lists included.
    """
    items = _top_level(src, repairs)
    heading_lines = {i.pos.line for i in items if isinstance(i, _Tok)}
    headings: dict[int, list[_Node]] = {}
    forms: list[_List] = []
    for item in items:
        if item.pos.line in heading_lines and not _is_form(item):
            headings.setdefault(item.pos.line, []).append(item)
        else:
            forms.append(item)  # type: ignore[arg-type]  # only lists start a line without words
    for parts in headings.values():
        text = " ".join(_flat(p) for p in parts)
        repairs.append(Repair("heading", f'free-text heading "{text}" dropped', parts[0].pos))
    return forms


def _is_form(node: _Node) -> bool:
    head = _word(node.items[0]) if isinstance(node, _List) and node.items else None
    return bool(head) and head.lower() in (":method", ":action", "define")


def _flat(node: _Node) -> str:
    return node.text if isinstance(node, _Tok) else "(" + " ".join(_flat(i) for i in node.items) + ")"


# --- reading the dialect ----------------------------------------------------------------------------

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


class _Reader:
    """Reads one file's forms into legacy records, collecting the syntax repairs."""

    def __init__(self, src: _Source) -> None:
        self.src = src
        self.repairs: list[Repair] = []
        self.methods: list[LegacyMethod] = []
        self.actions: list[LegacyAction] = []

    def read(self) -> LegacyModel:
        for form in _forms(self.src, self.repairs):
            self._form(form)
        return LegacyModel(tuple(self.methods), tuple(self.actions), tuple(self.repairs))

    def note(self, kind: str, message: str, pos: Pos) -> None:
        self.repairs.append(Repair(kind, message, pos))

    def _form(self, form: _List) -> None:
        head = _word(form.items[0]) if form.items else None
        key = head.lower() if head else ""
        if key == ":method":
            self._method(form)
        elif key == ":action":
            self._action(form)
        elif key == "define":
            for item in form.items[1:]:
                if isinstance(item, _List):
                    self._form(item)
        elif key not in ("domain", ":requirements", ":types", ":predicates", ":constants"):
            self.note(
                "unknown-form", f"form '({head or '…'} …)' is not a method or action; dropped", form.pos
            )

    def _named(self, form: _List, what: str) -> tuple[str, dict[str, tuple[_Node | None, Pos]]] | None:
        name = _word(form.items[1]) if len(form.items) > 1 else None
        if name is None:
            self.note("unknown-form", f"{what} without a name dropped", form.pos)
            return None
        return name, self._fields(form.items[2:])

    def _fields(self, items: Sequence[_Node]) -> dict[str, tuple[_Node | None, Pos]]:
        """``:keyword value`` pairs; keyword typos (``::ordered-subtasks``, ``:precondition:``) fixed."""
        fields: dict[str, tuple[_Node | None, Pos]] = {}
        i = 0
        while i < len(items):
            item = items[i]
            if not (isinstance(item, _Tok) and item.text.startswith(":")):
                self.note("stray-item", "item outside any keyword dropped", item.pos)
                i += 1
                continue
            key = self._keyword(item)
            value = items[i + 1] if i + 1 < len(items) and not _is_keyword(items[i + 1]) else None
            if key:
                fields[key] = (value, item.pos)
            i += 2 if value is not None else 1
        return fields

    def _keyword(self, tok: _Tok) -> str | None:
        key = ":" + tok.text.strip(":").lower()
        if key not in _KEYWORDS:
            self.note("unknown-keyword", f"unknown keyword '{tok.text}' and its value dropped", tok.pos)
            return None
        if tok.text.lower() != key:
            self.note("keyword-typo", f"'{tok.text}' read as '{key}'", tok.pos)
        return {":ordered-tasks": ":ordered-subtasks", ":tasks": ":subtasks"}.get(key, key)

    def _method(self, form: _List) -> None:
        named = self._named(form, "method")
        if named is None:
            return
        name, fields = named
        head = self._head(fields, name, form.pos)
        if head is None:
            return
        self.methods.append(
            LegacyMethod(
                name,
                self._params(fields),
                head,
                self._precondition(fields, name),
                self._subtasks(fields, name),
                form.items[1].pos,
            )
        )

    def _head(self, fields: dict, name: str, pos: Pos) -> Call | None:
        node, _ = fields.get(":task", (None, pos))
        head = self._call(node) if isinstance(node, _List) else None
        if head is None:
            self.note("unknown-form", f"method {name} has no ':task'; dropped", pos)
        return head

    def _params(self, fields: dict) -> tuple[str, ...]:
        node, _ = fields.get(":parameters", (None, NOWHERE))
        if not isinstance(node, _List):
            return ()
        # Types are ignored here: the importer infers them from use.
        return tuple(t.text for t in node.items if isinstance(t, _Tok) and t.kind == "var")

    def _precondition(self, fields: dict, method: str) -> tuple[Call, ...]:
        node, pos = fields.get(":precondition", (None, NOWHERE))
        if node is None:
            return ()
        if isinstance(node, _List) and not node.items:
            self.note(
                "empty-precondition",
                f"empty ':precondition()' of {method} read as no condition "
                "(the original read the subtasks below it as preconditions, so the method never applied)",
                pos,
            )
            return ()
        return tuple(self._conditions(node, method))

    def _conditions(self, node: _Node, method: str) -> Iterator[Call]:
        if not isinstance(node, _List):
            self.note("stray-item", f"precondition of {method} is not a list; dropped", node.pos)
            return
        head = _word(node.items[0]) if node.items else None
        if head and head.lower() == "and":
            parts = node.items[1:]
        elif head is None and all(isinstance(i, _List) for i in node.items):
            self.note(
                "missing-and",
                f"precondition of {method} lists conditions without 'and'; read as 'and'",
                node.pos,
            )
            parts = node.items
        else:
            parts = [node]
        for part in parts:
            yield from self._condition(part, method)

    def _condition(self, node: _Node, method: str) -> Iterator[Call]:
        head = _word(node.items[0]) if isinstance(node, _List) and node.items else None
        if head and head.lower() == "not":
            self.note(
                "negative-condition",
                f"negative condition in {method} dropped (the original tested positive atoms only)",
                node.pos,
            )
            return
        call = self._call(node) if isinstance(node, _List) else None
        if call is None:
            self.note("stray-item", f"unreadable condition in {method} dropped", node.pos)
        else:
            yield call

    def _subtasks(self, fields: dict, method: str) -> tuple[Call, ...]:
        if ":subtasks" in fields:
            node, pos = fields[":subtasks"]
            self.note("unordered-subtasks", f"':subtasks' of {method} read in the order written", pos)
        else:
            node, pos = fields.get(":ordered-subtasks", (None, NOWHERE))
        if not isinstance(node, _List) or not node.items:
            return ()
        head = _word(node.items[0])
        if head and head.lower() == "and":
            parts = node.items[1:]
        elif head is None:
            self.note("missing-and", f"subtasks of {method} listed without 'and'; read in order", node.pos)
            parts = node.items
        else:
            parts = [node]
        calls = (self._subtask(p) for p in parts)
        return tuple(c for c in calls if c is not None)

    def _subtask(self, node: _Node) -> Call | None:
        # `(id (name args))` is standard HDDL; the dialect never names subtasks, but a mixed file might.
        if isinstance(node, _List) and len(node.items) == 2 and isinstance(node.items[1], _List):
            node = node.items[1]
        call = self._call(node) if isinstance(node, _List) else None
        if call is None:
            self.note("stray-item", "unreadable subtask dropped", node.pos)
        return call

    def _call(self, node: _List) -> Call | None:
        name = _word(node.items[0]) if node.items else None
        if name is None:
            return None
        toks = [i for i in node.items[1:] if isinstance(i, _Tok)]
        if len(toks) < len(node.items) - 1:
            self.note("stray-item", f"nested list in ({name} …) dropped", node.pos)
        if name.lower() in _SPEECH and len(toks) > 1 and all(t.kind == "word" for t in toks):
            text = " ".join(t.text for t in toks)
            self.note("unquoted-text", f'unquoted words in ({name} …) read as one phrase "{text}"', node.pos)
            return Call(name, (Words(text),), node.pos)
        return Call(name, tuple(_term(t) for t in toks), node.items[0].pos)

    def _action(self, form: _List) -> None:
        named = self._named(form, "action")
        if named is None:
            return
        name, fields = named
        for key in (":precondition", ":effect"):
            node, pos = fields.get(key, (None, NOWHERE))
            if isinstance(node, _List) and node.items:
                self.note(
                    "action-body", f"{key} of action {name} dropped (the robot's actions have none)", pos
                )
        self.actions.append(LegacyAction(name, self._params(fields), form.items[1].pos))


def _word(node: _Node) -> str | None:
    return node.text if isinstance(node, _Tok) and node.kind == "word" else None


def _is_keyword(node: _Node) -> bool:
    return isinstance(node, _Tok) and node.text.startswith(":")


def _term(tok: _Tok) -> Term:
    if tok.kind == "string":
        return Words(tok.text)
    if tok.kind == "int":
        return int(tok.text)
    return tok.text


def read_legacy(text: str, file: str = "<string>") -> LegacyModel:
    """Read one file of the original's dialect, repairing its syntax; raises HddlError if it cannot."""
    return _Reader(_Source(text, file)).read()


def read_legacy_files(*paths: str | Path) -> LegacyModel:
    """Read several files as one model, methods in the order the files are given."""
    parts = [read_legacy(_read(p), str(p)) for p in paths]
    return LegacyModel(
        tuple(m for p in parts for m in p.methods),
        tuple(a for p in parts for a in p.actions),
        tuple(r for p in parts for r in p.repairs),
    )


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise HddlError(Diagnostic(f"cannot read file: {reason}", Pos(str(path)))) from None


# --- types ------------------------------------------------------------------------------------------


class _Lattice:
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

    def leq(self, sub: str, sup: str) -> bool:
        return sup in self.up.get(sub, {sub, "object"})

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
        common = self.up.get(a, {a, "object"}) & self.up.get(b, {b, "object"})
        low = [t for t in common if not any(u != t and self.leq(u, t) for u in common)]
        return low[0] if len(low) == 1 else "object"


LATTICE = _Lattice(TYPES)


# --- naming -----------------------------------------------------------------------------------------


def slug(text: str, words: int = 8, width: int = 40) -> str:
    """A readable constant name for a phrase: ``"Great job"`` → ``great-job`` (its first words)."""
    parts = re.findall(r"[a-z0-9]+", text.lower().replace("'", ""))[:words]
    while len(parts) > 3 and len("-".join(parts)) > width:
        parts.pop()
    name = "-".join(parts) or "phrase"
    return name if name[0].isalpha() else "p-" + name


def _valid_name(name: str) -> str:
    if _NAME.fullmatch(name):
        return name
    cleaned = re.sub(r"[^a-zA-Z0-9_-]+", "-", name).strip("-") or "unnamed"
    return cleaned if cleaned[0].isalpha() else "x-" + cleaned


def _fresh(wanted: str, taken: Iterable[str]) -> str:
    """``wanted``, or ``wanted-2``, ``wanted-3``… if taken (compared case-insensitively: parsers may fold case)."""
    lower = {t.lower() for t in taken}
    name, n = wanted, 1
    while name.lower() in lower:
        n += 1
        name = f"{wanted}-{n}"
    return name


# --- the import -------------------------------------------------------------------------------------


class _Importer:
    """Turns legacy records into a standard domain, one concern per step, recording every repair."""

    def __init__(self, model: LegacyModel, name: str) -> None:
        self.model, self.name = model, name
        self.repairs: list[Repair] = list(model.repairs)
        self.methods = list(model.methods)
        self.spelling: dict[str, str] = {}  # lower-case callable (task or action) name → its spelling
        self.preds: dict[str, str] = {}
        self.symbols: dict[str, str] = {}
        self.arity: dict[str, int] = {}
        self.pred_arity: dict[str, int] = {}
        self.task_types: dict[str, list[str]] = {}
        self.var_types: dict[str, dict[str, str]] = {}
        self.constants: dict[str, str] = {}  # constant → type
        self.phrases: dict[str, str] = {}  # the lexicon being built
        self.numbers: dict[str, int] = {}
        self.phrase_of: dict[str, str] = {}  # wording → phrase constant

    def note(self, kind: str, message: str, pos: Pos = NOWHERE) -> None:
        self.repairs.append(Repair(kind, message, pos))

    def run(self) -> Imported:
        self._unify_names()
        self._rename_methods()
        self._fix_arities()
        self._infer_types()
        self._collect_constants()
        domain = Domain(
            name=self.name,
            requirements=REQUIREMENTS,
            types=TYPES,
            constants=self._ordered_constants(),
            predicates=self._predicates(),
            tasks=self._tasks(),
            methods=tuple(self._method(m) for m in self.methods),
            actions=self._actions(),
            sources=tuple(dict.fromkeys(m.pos.file for m in self.methods)),
        )
        lexicon = Lexicon(self.phrases, self.numbers, self._phrase_levels())
        return Imported(domain, lexicon, tuple(self.repairs), self.model)

    # --- names ------------------------------------------------------------------------------------

    def _unify_names(self) -> None:
        """One spelling per name: the robot's action names, then method heads, then first use."""
        for name in (
            *PRIMITIVES,
            *(a.name for a in self.model.actions),
            *(m.task.name for m in self.methods),
        ):
            self.spelling.setdefault(name.lower(), _valid_name(name))
        for symbol in VOCABULARY:
            self.symbols.setdefault(symbol.lower(), symbol)
        self.methods = [self._respelled(m) for m in self.methods]

    def _respelled(self, m: LegacyMethod) -> LegacyMethod:
        return msgspec.structs.replace(
            m,
            task=self._callable(m.task),
            precondition=tuple(self._atom(c) for c in m.precondition),
            subtasks=tuple(self._callable(c) for c in m.subtasks),
        )

    def _callable(self, call: Call) -> Call:
        name = self._spell(self.spelling, call.name, call.pos, "task or action")
        return Call(name, tuple(self._symbol(a, call.pos) for a in call.args), call.pos)

    def _atom(self, call: Call) -> Call:
        name = self._spell(self.preds, call.name, call.pos, "predicate")
        return Call(name, tuple(self._symbol(a, call.pos) for a in call.args), call.pos)

    def _symbol(self, arg: Term, pos: Pos) -> Term:
        if isinstance(arg, str) and not arg.startswith("?"):
            return self._spell(self.symbols, arg, pos, "constant")
        return arg

    def _spell(self, table: dict[str, str], name: str, pos: Pos, what: str) -> str:
        known = table.setdefault(name.lower(), _valid_name(name))
        if known.lower() == name.lower() and known != name:
            self.note("case-variant", f"{what} '{name}' unified with '{known}'", pos)
        elif known != name:
            self.note("invalid-name", f"{what} '{name}' is not a valid HDDL name; written '{known}'", pos)
        return known

    def _rename_methods(self) -> None:
        """Unique method names; a method repeated word for word (misty.hddl + general.hddl) is kept once.

        Dropping an exact repeat changes nothing under first-applicable choice: the first copy always wins.
        """
        kept: list[LegacyMethod] = []
        earlier: dict[str, list[LegacyMethod]] = {}  # by original name, case folded
        for m in self.methods:
            namesakes = earlier.setdefault(m.name.lower(), [])
            same = next((e for e in namesakes if _same_body(e, m)), None)
            if same is not None:
                self.note(
                    "duplicate-method",
                    f"method {m.name} repeats the one at {_where(same.pos)}; dropped",
                    m.pos,
                )
                continue
            name = _fresh(_valid_name(m.name), [k.name for k in kept])
            if namesakes:
                where = _where(namesakes[0].pos)
                self.note(
                    "duplicate-method",
                    f"second method named {m.name} (first at {where}) renamed {name}",
                    m.pos,
                )
            elif name != m.name:
                self.note(
                    "invalid-name", f"method name '{m.name}' is not a valid HDDL name; renamed {name}", m.pos
                )
            namesakes.append(m)
            kept.append(msgspec.structs.replace(m, name=name))
        self.methods = kept

    # --- arities ----------------------------------------------------------------------------------

    def _fix_arities(self) -> None:
        """Arity from method heads (tasks) and declarations (actions); extra call arguments dropped."""
        for name, params in PRIMITIVES.items():
            self.arity[name] = len(params)
        for a in self.model.actions:
            self.arity.setdefault(self.spelling[a.name.lower()], len(a.params))
        for m in self.methods:
            self.arity[m.task.name] = max(self.arity.get(m.task.name, 0), len(m.task.args))
        for m in self.methods:
            for c in m.subtasks:
                self.arity.setdefault(c.name, len(c.args))  # a task no method defines: as first called
        self.methods = [
            msgspec.structs.replace(m, subtasks=tuple(self._trimmed(c) for c in m.subtasks))
            for m in self.methods
        ]
        for m in self.methods:
            for c in m.precondition:
                self._predicate_use(c)

    def _trimmed(self, call: Call) -> Call:
        want = self.arity[call.name]
        if len(call.args) > want:
            extra = " ".join(_show(a) for a in call.args[want:])
            self.note(
                "extra-arguments",
                f"{call.name} takes {want} argument(s); extra '{extra}' dropped (the original ignored them)",
                call.pos,
            )
            return Call(call.name, call.args[:want], call.pos)
        if len(call.args) < want:
            self.note(
                "missing-arguments",
                f"{call.name} takes {want} argument(s) but is given {len(call.args)}",
                call.pos,
            )
        return call

    def _predicate_use(self, atom: Call) -> None:
        known = self.pred_arity.get(atom.name)
        if known is None:
            self.pred_arity[atom.name] = len(atom.args)
            self.note(
                "predicate-inferred",
                f"predicate {atom.name} with {len(atom.args)} argument(s) declared from its use",
                atom.pos,
            )
        elif known != len(atom.args):
            self.note(
                "arity-mismatch",
                f"predicate {atom.name} used with {len(atom.args)} argument(s), first with {known}",
                atom.pos,
            )

    # --- types ------------------------------------------------------------------------------------

    def _slot(self, callee: str, i: int) -> str:
        if callee in PRIMITIVES:
            params = PRIMITIVES[callee]
            return params[i].type if i < len(params) else "object"
        types = self.task_types.get(callee, [])
        return types[i] if i < len(types) else "object"

    def _infer_types(self) -> None:
        """Variables take the most specific type their uses allow; task parameters the widest their methods take.

        Task parameter types start at ``object`` and only narrow, so the loop ends.
        """
        self.task_types = {t: ["object"] * n for t, n in self.arity.items() if t not in PRIMITIVES}
        while True:
            self.var_types = {m.name: self._method_var_types(m) for m in self.methods}
            narrowed = self._task_param_types()
            if narrowed == self.task_types:
                break
            self.task_types = narrowed
        for m in self.methods:
            self._method_var_types(m, report=True)

    def _method_var_types(self, m: LegacyMethod, report: bool = False) -> dict[str, str]:
        found = {v: "object" for v in _method_vars(m)}
        for c in m.subtasks:
            for i, arg in enumerate(c.args):
                if isinstance(arg, str) and arg.startswith("?"):
                    slot = self._slot(c.name, i)
                    both = LATTICE.meet(found[arg], slot)
                    if both is None and report:
                        self.note(
                            "type-conflict",
                            f"{arg} in {m.name} is used as {found[arg]} and as {slot}; kept {found[arg]}",
                            c.pos,
                        )
                    found[arg] = both or found[arg]
        return found

    def _task_param_types(self) -> dict[str, list[str]]:
        out = {t: list(v) for t, v in self.task_types.items()}
        seen: set[str] = set()
        for m in self.methods:
            types = [
                self.var_types[m.name].get(a, "object") if _is_var(a) else self._term_type(a)
                for a in m.task.args
            ]
            current = out[m.task.name]
            for i, t in enumerate(types):
                current[i] = t if m.task.name not in seen else LATTICE.join(current[i], t)
            seen.add(m.task.name)
        return out

    def _term_type(self, arg: Term) -> str:
        if isinstance(arg, Words):
            return "phrase"
        if isinstance(arg, int):
            return "number"
        return VOCABULARY.get(arg, "object")

    # --- constants and the lexicon ----------------------------------------------------------------

    def _collect_constants(self) -> None:
        """Symbols first (so phrases never take their names), then phrases and integers, in order of use.

        The whole robot vocabulary is declared, used or not, so that a state may name any of it.
        """
        for symbol in VOCABULARY:
            self.constants[symbol] = VOCABULARY[symbol]
        uses = list(self._constant_uses())
        for arg, slot, pos in uses:
            if isinstance(arg, str):
                self._symbol_constant(arg, slot, pos)
        for arg, slot, pos in uses:
            if not isinstance(arg, str):
                self._value_constant(arg, slot, pos)

    def _phrase_levels(self) -> dict[str, int]:
        """Each phrase's level of help: the one level every method saying it is for, else 0."""
        seen: dict[str, set[int]] = {}
        for m in self.methods:
            level = _method_level(m)
            for c in m.subtasks:
                for a in c.args:
                    if isinstance(a, Words):
                        seen.setdefault(self.phrase_of[a.text], set()).add(level)
        return {name: next(iter(ls)) if len(ls) == 1 else 0 for name, ls in seen.items()}

    def _constant_uses(self) -> Iterator[tuple[Term, str, Pos]]:
        """Every constant argument with the type its place asks for (predicate places ask nothing)."""
        for m in self.methods:
            for i, a in enumerate(m.task.args):
                if not _is_var(a):
                    yield a, self._slot(m.task.name, i), m.task.pos
            for c in m.precondition:
                yield from ((a, "object", c.pos) for a in c.args if not _is_var(a))
            for c in m.subtasks:
                yield from ((a, self._slot(c.name, i), c.pos) for i, a in enumerate(c.args) if not _is_var(a))

    def _symbol_constant(self, symbol: str, slot: str, pos: Pos) -> None:
        known = self.constants.get(symbol)
        if known is None:
            # A word outside the robot's vocabulary takes the type its place asks for.
            self.constants[symbol] = slot
        elif not LATTICE.leq(known, slot):
            narrowed = LATTICE.meet(known, slot) if symbol not in VOCABULARY else None
            if narrowed:
                self.constants[symbol] = narrowed
            else:
                self.note("type-mismatch", f"{symbol} (a {known}) is used where a {slot} is expected", pos)

    def _value_constant(self, value: Words | int, slot: str, pos: Pos) -> str:
        if isinstance(value, Words):
            return self._phrase(value.text, pos)
        return self._number(value, _number_kind(slot), pos)

    def _phrase(self, text: str, pos: Pos) -> str:
        if text in self.phrase_of:
            return self.phrase_of[text]
        name = slug(text)
        if self.constants.get(name, "phrase") != "phrase":
            name = "say-" + name  # the same word as a symbol (e.g. "left"): keep the two apart
        base, n = name, 1
        while name in self.constants:
            n += 1
            name = f"{base}-{n}"
        self.constants[name] = "phrase"
        self.phrase_of[text] = name
        self.phrases[name] = text
        self.note("phrase", f'"{text}" is the phrase constant {name}', pos)
        return name

    def _number(self, value: int, kind: str, pos: Pos) -> str:
        name = _number_name(value, kind)
        if name not in self.constants:
            self.constants[name] = kind
            self.numbers[name] = value
            self.note(kind, f"{value} is the {kind} constant {name}", pos)
        return name

    def _constant(self, arg: Term, slot: str) -> str:
        """The standard name of a legacy argument (variables stay as they are)."""
        if isinstance(arg, str):
            return arg
        if isinstance(arg, Words):
            return self.phrase_of[arg.text]
        return _number_name(arg, _number_kind(slot))

    # --- declarations -----------------------------------------------------------------------------

    def _ordered_constants(self) -> tuple[Param, ...]:
        """The robot's vocabulary, then state symbols, phrases, durations and numbers, for a readable file."""
        last = ("phrase", "duration", "number")

        def key(item: tuple[int, tuple[str, str]]) -> tuple[int, int]:
            i, (name, type_) = item
            if type_ not in last:
                return (0, i)
            return (1 + last.index(type_), self.numbers.get(name, i))

        ordered = sorted(enumerate(self.constants.items()), key=key)
        return tuple(Param(name, type_) for _, (name, type_) in ordered)

    def _predicates(self) -> tuple[Predicate, ...]:
        return tuple(
            Predicate(name, tuple(Param(f"?arg{i + 1}", "object") for i in range(n)))
            for name, n in self.pred_arity.items()
        )

    def _tasks(self) -> tuple[Task, ...]:
        defined = {m.task.name for m in self.methods}
        heads: dict[str, Call] = {}
        for m in self.methods:
            heads.setdefault(m.task.name, m.task)
        tasks = []
        for name, types in self.task_types.items():
            if name not in defined:
                self._undefined(name)
            head = heads.get(name)
            names = [
                a if head and _is_var(a) else f"?arg{i + 1}"
                for i, a in enumerate(head.args if head else [""] * len(types))
            ]
            tasks.append(
                Task(name, tuple(Param(n, t) for n, t in zip(_unique_vars(names), types, strict=True)))
            )
        for name, head in heads.items():
            self.note("task-declared", f"task {name} declared from its method heads", head.pos)
        return tuple(tasks)

    def _undefined(self, name: str) -> None:
        first = next(c.pos for m in self.methods for c in m.subtasks if c.name == name)
        self.note(
            "undefined-task",
            f"task {name} is not defined by the model (no method); declared so the model is well-formed, plans through it fail",
            first,
        )

    def _actions(self) -> tuple[Action, ...]:
        actions = [Action(name, params) for name, params in PRIMITIVES.items()]
        declared = {a.name.lower(): a.pos for a in self.model.actions}
        for name, params in PRIMITIVES.items():
            shown = " ".join(f"{p.name} - {p.type}" for p in params)
            pos = declared.get(name.lower(), NOWHERE)
            self.note("action-typed", f"action ({name} {shown}) declared with typed parameters", pos)
        for a in self.model.actions:
            name = self.spelling[a.name.lower()]
            if name not in PRIMITIVES:
                actions.append(Action(name, tuple(Param(p, "object") for p in a.params)))
        return tuple(dict((a.name, a) for a in actions).values())

    def _method(self, m: LegacyMethod) -> Method:
        types = self.var_types[m.name]
        params = self._method_params(m)
        precondition = tuple(
            Atom(c.name, tuple(self._constant(a, "object") for a in c.args), c.pos) for c in m.precondition
        )
        subtasks = tuple(
            Subtask(
                f"_t{i}",
                c.name,
                tuple(self._constant(a, self._slot(c.name, j)) for j, a in enumerate(c.args)),
                c.pos,
            )
            for i, c in enumerate(m.subtasks)
        )
        chain = tuple(Ordering(a.id, b.id) for a, b in zip(subtasks, subtasks[1:], strict=False))
        return Method(
            m.name,
            tuple(Param(v, types.get(v, "object")) for v in params),
            m.task.name,
            tuple(self._constant(a, self._slot(m.task.name, i)) for i, a in enumerate(m.task.args)),
            And(precondition) if precondition else TRUE,
            TaskNetwork(subtasks, chain, TRUE, True),
            m.pos,
        )

    def _method_params(self, m: LegacyMethod) -> tuple[str, ...]:
        used = _method_vars(m)
        missing = [v for v in used if v not in m.params]
        if missing:
            self.note(
                "parameters-filled", f"':parameters' of {m.name} filled with {' '.join(missing)}", m.pos
            )
        bound = set(_vars(m.task.args)) | {v for c in m.precondition for v in _vars(c.args)}
        for v in used:
            if v not in bound:
                self.note(
                    "unbound-variable",
                    f"{v} in {m.name} is bound by neither its task nor its precondition",
                    m.pos,
                )
        return tuple(dict.fromkeys((*m.params, *used)))


def _same_body(a: LegacyMethod, b: LegacyMethod) -> bool:
    def body(m: LegacyMethod) -> tuple:
        calls = (m.task, *m.precondition, None, *m.subtasks)
        return tuple((c.name, c.args) if c else None for c in calls)

    return body(a) == body(b)


def _where(pos: Pos) -> str:
    return f"{pos.file}:{pos.line}"


def _method_level(m: LegacyMethod) -> int:
    """The level of help a method is for, from its ``(level lN)`` condition (0 when it has none)."""
    levels = {str(c.args[0]) for c in m.precondition if c.name == "level" and len(c.args) == 1}
    only = levels.pop() if len(levels) == 1 else ""
    return int(only[1:]) if re.fullmatch(r"l[1-4]", only) else 0


def _number_kind(slot: str) -> str:
    """An integer where a duration is expected is a duration (``ms300``); anywhere else a number (``n3``)."""
    return "duration" if slot != "object" and LATTICE.leq(slot, "duration") else "number"


def _number_name(value: int, kind: str) -> str:
    return f"ms{value}" if kind == "duration" else f"n{value}"


def _is_var(arg: Term) -> bool:
    return isinstance(arg, str) and arg.startswith("?")


def _vars(args: Iterable[Term]) -> list[str]:
    return [a for a in args if isinstance(a, str) and a.startswith("?")]


def _method_vars(m: LegacyMethod) -> list[str]:
    calls = (m.task, *m.precondition, *m.subtasks)
    return list(dict.fromkeys(v for c in calls for v in _vars(c.args)))


def _unique_vars(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for n in names:
        out.append(n if n not in out else f"{n}-{len(out) + 1}")
    return out


def _show(arg: Term) -> str:
    return f'"{arg.text}"' if isinstance(arg, Words) else str(arg)


def import_legacy(*paths: str | Path, name: str | None = None) -> Imported:
    """Import one or more files of the original's dialect (task-specific files first) as one domain."""
    if not paths:
        raise HddlError(Diagnostic("no model file given"))
    model = read_legacy_files(*paths)
    return import_model(model, name or "-".join(_valid_name(Path(p).stem) for p in paths))


def import_model(model: LegacyModel, name: str = "legacy") -> Imported:
    """Turn legacy records (from :func:`read_legacy`) into a standard domain and its lexicon."""
    return _Importer(model, name).run()


# --- requests in the original's form ----------------------------------------------------------------


class _ProblemBuilder:
    """Turns the original's state facts and request into a problem over an imported domain."""

    def __init__(self, imported: Imported) -> None:
        self.imported = imported
        domain = imported.domain
        self.preds = {p.name.lower(): p for p in domain.predicates}
        self.tasks = {t.name.lower(): t for t in domain.tasks}
        self.actions = {a.name.lower(): a for a in domain.actions}
        self.defined = {m.task.lower() for m in domain.methods} | set(self.actions)
        self.constants = {c.name.lower(): c.name for c in domain.constants}
        self.phrase_of = {text: name for name, text in imported.lexicon.phrases.items()}
        self.objects: dict[str, str] = {}
        self.phrases: dict[str, str] = {}
        self.numbers: dict[str, int] = {}
        self.repairs: list[Repair] = []

    def build(self, facts: str, request: str, name: str) -> Scenario:
        task = self._request(request)
        init = tuple(dict.fromkeys(a for a in map(self._fact, _calls(facts, "<facts>")) if a is not None))
        problem = Problem(
            name=name,
            domain=self.imported.domain.name,
            objects=tuple(Param(o, t) for o, t in self.objects.items()),
            htn=TaskNetwork((task,), (), TRUE, True),
            init=init,
        )
        return Scenario(problem, Lexicon(self.phrases, self.numbers), tuple(self.repairs))

    def _request(self, text: str) -> Subtask:
        calls = _calls(text if text.lstrip().startswith("(") else f"({text})", "<request>")
        if len(calls) != 1:
            raise HddlError(Diagnostic(f"expected one task to plan, found {len(calls)}", Pos("<request>")))
        call = calls[0]
        if call.name.lower() not in self.defined:
            raise HddlError(Diagnostic(undefined_task_message(call.name, self.imported.domain), call.pos))
        signature = self.tasks.get(call.name.lower()) or self.actions[call.name.lower()]
        params = signature.params
        if len(call.args) < len(params):
            raise HddlError(
                Diagnostic(
                    f"task {signature.name} takes {len(params)} argument(s), {len(call.args)} given", call.pos
                )
            )
        if len(call.args) > len(params):
            extra = " ".join(_show(a) for a in call.args[len(params) :])
            self.repairs.append(
                Repair(
                    "extra-arguments",
                    f"{signature.name} takes {len(params)} argument(s); extra '{extra}' dropped (the original ignored them)",
                    call.pos,
                )
            )
        args = tuple(self._arg(a, p.type) for a, p in zip(call.args, params, strict=False))
        return Subtask("_t0", signature.name, args, call.pos)

    def _fact(self, call: Call) -> Atom | None:
        pred = self.preds.get(call.name.lower())
        shown = "(" + " ".join([call.name, *(_show(a) for a in call.args)]) + ")"
        if pred is None:
            self.repairs.append(
                Repair("fact-ignored", f"the model never tests '{call.name}'; fact {shown} dropped", call.pos)
            )
            return None
        if len(pred.params) != len(call.args):
            self.repairs.append(
                Repair(
                    "fact-ignored",
                    f"{pred.name} takes {len(pred.params)} argument(s); fact {shown} dropped",
                    call.pos,
                )
            )
            return None
        return Atom(pred.name, tuple(self._arg(a, "object") for a in call.args), call.pos)

    def _arg(self, arg: Term, slot: str) -> str:
        if isinstance(arg, Words):
            return self._phrase(arg.text)
        if isinstance(arg, int):
            kind = _number_kind(slot)
            return self._known(_number_name(arg, kind), kind, number=arg)
        if arg.startswith("?"):
            raise HddlError(
                Diagnostic(f"a state or request names constants, not variables: {arg}", Pos("<facts>"))
            )
        return self._known(_valid_name(arg), slot)

    def _known(self, name: str, type_: str, number: int | None = None) -> str:
        found = self.constants.get(name.lower())
        if found is not None:
            return found
        if name not in self.objects:
            self.objects[name] = type_
            if number is not None:
                self.numbers[name] = number
        return name

    def _phrase(self, text: str) -> str:
        found = self.phrase_of.get(text)
        if found is None:
            found = self.phrase_of[text] = _fresh(slug(text), set(self.constants) | set(self.objects))
            self.objects[found] = "phrase"
            self.phrases[found] = text
        return found


def _calls(text: str, file: str) -> list[Call]:
    """The lists of a state or request text, read as calls."""
    reader = _Reader(_Source(text, file))
    calls = []
    for item in _top_level(reader.src, reader.repairs):
        call = reader._call(item) if isinstance(item, _List) else None
        if call is None:
            raise HddlError(
                Diagnostic(f"expected a fact such as (level l2), found '{_flat(item)}'", item.pos)
            )
        calls.append(call)
    return calls


def undefined_task_message(name: str, domain: Domain) -> str:
    """``task correct is not defined by the model``, with what the model has that comes close."""
    message = f"task {name} is not defined by the model"
    defined = sorted({m.task for m in domain.methods})
    close = difflib.get_close_matches(name.lower(), [t.lower() for t in defined], n=2, cutoff=0.75)
    hints = [f"did you mean {next(t for t in defined if t.lower() == c)}?" for c in close]
    for m in domain.methods:
        if m.name.lower().replace("-", "") == name.lower().replace("-", ""):
            hints.append(f"{m.name} is a method of {m.task}")
            break
    used = _condition_using(name, domain)
    if used:
        hints.append(f"{used[0]} is a condition of method {used[1]} (task {used[2]})")
    return message + (f" ({'; '.join(hints)})" if hints else f"; it defines {', '.join(defined)}")


def _condition_using(symbol: str, domain: Domain) -> tuple[str, str, str] | None:
    for m in domain.methods:
        for atom in m.precondition.args if isinstance(m.precondition, And) else ():
            if isinstance(atom, Atom) and symbol.lower() in (a.lower() for a in atom.args):
                return str(atom), m.name, m.task
    return None


def legacy_problem(imported: Imported, facts: str, task: str, name: str = "scenario") -> Scenario:
    """A standard problem from the original's state facts and request.

    ``facts`` is written the original's way, e.g. ``(needsToBe "small blue triangle" spin right) (level l4)``;
    ``task`` is ``instruct misty`` or ``(instruct misty)``. Facts the model never tests are dropped and extra
    task arguments ignored, as the original did, each noted as a repair; quoted words new to the model
    become phrase objects whose wording the scenario's lexicon keeps. A task the model does not define is
    an HddlError saying so.
    """
    return _ProblemBuilder(imported).build(facts, task, name)


# --- the report and the lexicon file ----------------------------------------------------------------

KINDS: dict[str, str] = {
    "heading": "free-text headings between methods dropped",
    "keyword-typo": "keyword typos fixed (::ordered-subtasks, :precondition:)",
    "empty-precondition": "empty :precondition() read as empty (the original read the subtasks as preconditions)",
    "missing-and": "condition or subtask lists without 'and' read as conjunctions",
    "unquoted-text": "unquoted speech read as one phrase",
    "negative-condition": "negative conditions dropped (the original tested positive atoms only)",
    "case-variant": "names in mixed case unified",
    "invalid-name": "names that are not valid HDDL renamed",
    "duplicate-method": "duplicate method names renamed",
    "parameters-filled": "method :parameters filled with the variables actually used",
    "extra-arguments": "extra task arguments dropped (the original ignored them)",
    "missing-arguments": "calls with too few arguments (left for the validator to reject)",
    "unbound-variable": "variables bound by neither the task nor the precondition",
    "predicate-inferred": "predicates declared from their use, with their arity",
    "arity-mismatch": "predicates used with different arities",
    "task-declared": "tasks declared from their method heads",
    "undefined-task": "tasks called but defined by no method",
    "action-typed": "primitive actions declared with typed parameters",
    "phrase": "quoted strings turned into phrase constants (see the lexicon)",
    "duration": "integers where a duration is expected turned into duration constants",
    "number": "other integers turned into number constants",
    "type-conflict": "variables used with incompatible types",
    "type-mismatch": "constants used where another type is expected",
    "fact-ignored": "state facts the model never tests dropped",
    "unknown-form": "top-level forms that are not methods or actions dropped",
    "unknown-keyword": "unknown keywords dropped",
    "stray-item": "unreadable items dropped",
    "stray-paren": "unmatched parentheses dropped",
    "unordered-subtasks": ":subtasks read in the order written",
    "action-body": "action preconditions or effects dropped",
}


def counts(repairs: Iterable[Repair]) -> dict[str, int]:
    """How many repairs of each kind, in order of first appearance."""
    out: dict[str, int] = {}
    for r in repairs:
        out[r.kind] = out.get(r.kind, 0) + 1
    return out


def format_report(repairs: Sequence[Repair], *, details: bool = True) -> str:
    """The repair report: a count per kind, then (with ``details``) every repair with its file:line."""
    tally = counts(repairs)
    width = max((len(k) for k in tally), default=0)
    lines = [f"{len(repairs)} repairs of {len(tally)} kinds:"]
    lines += [f"  {kind:<{width}} {n:>4}  {KINDS.get(kind, '')}" for kind, n in tally.items()]
    if details:
        for kind in tally:
            lines.append(f"\n{kind}:")
            lines += [f"  {r}" for r in repairs if r.kind == kind]
    return "\n".join(lines) + "\n"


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

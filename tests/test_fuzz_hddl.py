"""Fuzzing the HDDL reader (``services/planner/io/parser.py``) and the validator behind ``sar check``:
random token soups, and the project's models (``hddl/``) and a few IPC 2020 files mutated (slices dropped,
doubled or moved, tokens put in, parentheses nested deep). Whatever the text, ``parse`` gives a model or
an ``HddlError`` whose every diagnostic names the file and is short, and ``validate`` of what parses gives
diagnostics, never an exception; no hang, bounded memory (``tests/fuzzing.py``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.planner.behaviour.models import MODELS, PROBLEMS, SOCIAL
from services.planner.errors import HddlError
from services.planner.io.compose import compose
from services.planner.io.parser import parse
from services.planner.model import Domain, Problem
from services.planner.validate import validate
from shared.input_limits import MAX_HDDL_DEPTH
from tests.conftest import IPC2020
from tests.fuzzing import LONG, SHORT, bounded

FILE = "fuzzed.hddl"
DIAGNOSTIC_CHARS = 600  # the message, the place and a cut excerpt

KEYWORDS = [
    "define", "domain", "problem", ":domain", ":requirements", ":types", ":constants", ":predicates",
    ":task", ":method", ":action", ":parameters", ":precondition", ":effect", ":subtasks",
    ":ordered-subtasks", ":ordering", ":constraints", ":htn", ":objects", ":init", ":goal", "and", "or",
    "not", "imply", "exists", "forall", "when", "=", "<", "either", "object", "-", ":typing",
    ":hierarchy", ":negative-preconditions", "sortof",
]  # fmt: skip
tokens = (
    st.sampled_from(["(", ")", "(", ")", *KEYWORDS, "?x", "?y", "t1", "a", "b", "; comment\n", "\n"])
    | st.from_regex(r"\A[?a-zA-Z][a-zA-Z0-9_-]{0,8}\Z")
    | st.text(max_size=4)
)
soups = st.lists(tokens, max_size=200).map(" ".join)


def _sources() -> list[tuple[str, str]]:
    """The project's domains and problems, and small IPC 2020 files when the shared data is there."""
    files = [*MODELS, *sorted(PROBLEMS.glob("*.hddl"))]
    if IPC2020.is_dir():
        small = sorted(p for p in IPC2020.rglob("*.hddl") if p.stat().st_size < 20_000)
        files += small[:: max(1, len(small) // 12)]
    return [(p.name, p.read_text()) for p in files]


SOURCES = _sources()
parse("(define (domain warm))")  # the parser's tables are built once, outside any example's bounds


@st.composite
def mutated_models(draw: st.DrawFn, sources: list[tuple[str, str]] | None = None) -> str:
    """A real model with one to three changes: a slice dropped, doubled or moved, a token put in, a
    stretch wrapped in parentheses (now and then past the nesting limit)."""
    _, text = draw(st.sampled_from(sources or SOURCES))
    for _ in range(draw(st.integers(1, 3))):
        n = len(text)
        start = draw(st.integers(0, n))
        end = draw(st.integers(start, min(n, start + 400)))
        change = draw(st.sampled_from(["drop", "double", "move", "insert", "wrap"]))
        if change == "drop":
            text = text[:start] + text[end:]
        elif change == "double":
            text = text[:end] + text[start:end] + text[end:]
        elif change == "move":
            piece, rest = text[start:end], text[:start] + text[end:]
            at = draw(st.integers(0, len(rest)))
            text = rest[:at] + piece + rest[at:]
        elif change == "insert":
            text = text[:start] + " " + draw(tokens) + " " + text[start:]
        else:
            depth = draw(st.integers(1, 2 * MAX_HDDL_DEPTH))
            text = text[:start] + "(and " * depth + text[start:end] + ")" * depth + text[end:]
    return text


def check(text: str) -> None:
    with bounded():
        try:
            model = parse(text, FILE)
        except HddlError as err:
            assert err.diagnostics
            for d in err.diagnostics:
                assert d.pos.file == FILE and len(str(d)) < DIAGNOSTIC_CHARS, str(d)[:1000]
            return
        assert isinstance(model, Domain | Problem)
        if isinstance(model, Domain):
            for d in validate(model):
                assert d.message and len(str(d)) < DIAGNOSTIC_CHARS, str(d)[:1000]


@SHORT
@given(text=soups)
def test_token_soups_parse_or_fail_with_diagnostics(text: str) -> None:
    check(text)


@SHORT
@given(text=st.text(max_size=3000))
def test_any_text_parses_or_fails_with_diagnostics(text: str) -> None:
    check(text)


@SHORT
@given(text=mutated_models())
def test_mutated_models_parse_or_fail_with_diagnostics(text: str) -> None:
    check(text)


@pytest.mark.slow
@pytest.mark.fuzz
@LONG
@given(text=mutated_models() | soups)
def test_mutated_models_long_run(text: str) -> None:
    check(text)


def test_the_sources_include_the_projects_models() -> None:
    names = {name for name, _ in SOURCES}
    assert {p.name for p in MODELS} <= names and any(n.endswith(".hddl") for n in names)
    assert all(isinstance(parse(text, name), Domain | Problem) for name, text in SOURCES)


def test_a_mutated_problem_against_its_domain_validates_without_exceptions() -> None:
    domain = compose([parse(Path(m).read_text(), m.name) for m in MODELS])
    # The default task's problems and the social library's: another task's name a domain of their own.
    mine = {domain.name, parse(SOCIAL.read_text(), SOCIAL.name).name}
    problems = [(p.name, p.read_text()) for p in sorted(PROBLEMS.glob("*.hddl"))]
    problems = [(name, text) for name, text in problems if parse(text, name).domain in mine]
    assert problems and all(
        not validate(domain, parse(text, name)) for name, text in problems
    )  # valid unmutated

    @SHORT
    @given(text=mutated_models(problems))
    def against(text: str) -> None:
        with bounded():
            try:
                model = parse(text, FILE)
            except HddlError:
                return
            if isinstance(model, Problem):
                assert all(d.message for d in validate(domain, model))

    against()


@pytest.mark.parametrize(
    "text",
    [
        ";" * 32 + "\n",  # atheris: every split of the run into comments was tried (minutes)
        "(define (domain d)" + ";" * 40 + "\n (:types a - ",
        # hypothesis: an init section with an atom left open backtracked through every whitespace split
        "(define (problem p) (:domain e) (:init\n"
        + "        (above f0 f1)\n" * 30
        + "  (above f3 f(and 4)\n))",
    ],
    ids=["semicolons", "semicolons-in-a-domain", "open-init-atom"],
)
def test_what_the_fuzzers_found_is_answered_at_once(text: str) -> None:
    with bounded(seconds=1.0):
        check(text)

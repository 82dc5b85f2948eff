"""Validation: every kind of semantic error, reported all at once with file:line:column, and composition."""

from __future__ import annotations

import pytest

from sar.cli import main
from services.planner.errors import HddlError
from services.planner.io.compose import compose
from services.planner.io.parser import load_domain, parse_domain, parse_problem
from services.planner.validate import validate

GOOD = """(define (domain d)
  (:types truck - vehicle place)
  (:constants depot - place)
  (:predicates (at ?v - vehicle ?p - place))
  (:task move :parameters (?v - vehicle ?p - place))
  (:method m :parameters (?v - vehicle ?p ?q - place) :task (move ?v ?p)
    :precondition (and (at ?v ?q) (not (= ?p ?q)))
    :subtasks (and (a (drive ?v ?q ?p)) (b (drive ?v ?p depot))) :ordering (< a b))
  (:action drive :parameters (?v - vehicle ?from ?to - place)
    :precondition (at ?v ?from) :effect (and (not (at ?v ?from)) (at ?v ?to))))
"""


def messages(domain_text: str, problem_text: str | None = None) -> list[str]:
    domain = parse_domain(domain_text, "d.hddl")
    problem = parse_problem(problem_text, "p.hddl") if problem_text else None
    return [str(d) for d in validate(domain, problem)]


def test_a_good_model_has_no_errors() -> None:
    problem = "(define (problem p) (:domain d) (:objects t - truck home - place) (:htn :subtasks (move t home)) (:init (at t depot)))"
    assert messages(GOOD, problem) == []


BAD = """(define (domain d)
  (:types truck - vehicle)
  (:predicates (at ?v - vehicle ?p - place) (at ?x))
  (:task move :parameters (?v - vehicle))
  (:task move)
  (:method m :parameters (?v - vehicle ?v) :task (move ?v ?w)
    :precondition (and (at ?v) (here ?v) (at ?v home))
    :subtasks (and (a (drive ?v)) (a (fly ?v)) (b (drive ?v ?z)))
    :ordering (and (< a c) (< b b)))
  (:method m2 :parameters () :task (drive) :subtasks ())
  (:method m3 :parameters () :task (go) :subtasks (and (x (noop)) (y (noop))) :ordering (and (< x y) (< y x)))
  (:action drive :parameters (?v - vehicle ?to - place) :effect (forall (?k - key) (at ?k ?to)))
  (:action noop))
"""


def test_every_error_is_reported_at_once() -> None:
    assert messages(BAD) == [
        "d.hddl:3:33: undeclared type 'place' in predicate 'at'",
        "d.hddl:3:46: duplicate predicate 'at' (first at d.hddl:3:17)",
        "d.hddl:5:10: duplicate task or action 'move' (first at d.hddl:4:10)",
        "d.hddl:6:12: task 'move' takes 1 argument(s), given 2 in method 'm'",
        "d.hddl:6:12: variable '?w' is used in the task of method 'm' but not bound",
        "d.hddl:6:40: duplicate parameter '?v' in method 'm' (first at d.hddl:6:27)",
        "d.hddl:7:24: predicate 'at' takes 2 argument(s), given 1 in the precondition of method 'm'",
        "d.hddl:7:32: undeclared predicate 'here' in the precondition of method 'm'",
        "d.hddl:7:42: undeclared constant 'home' in the precondition of method 'm'",
        "d.hddl:8:20: 'drive' takes 2 argument(s), given 1 in method 'm'",
        "d.hddl:8:35: duplicate subtask id 'a' in method 'm' (first at d.hddl:8:20)",
        "d.hddl:8:35: undeclared task or action 'fly' in method 'm'",
        "d.hddl:8:48: variable '?z' is used in method 'm' but not bound",
        "d.hddl:9:23: ordering names unknown subtask id 'c' in method 'm'",
        "d.hddl:10:12: method 'm2' refines 'drive', which is an action, not a compound task",
        "d.hddl:11:12: method 'm3' refines undeclared task 'go'",
        "d.hddl:11:97: the ordering of method 'm3' is cyclic",
        "d.hddl:12:44: undeclared type 'place' in action 'drive'",
        "d.hddl:12:74: undeclared type 'key' in action 'drive'",
    ]


BAD_PROBLEM = """(define (problem p) (:domain d)
  (:objects t - truck t - truck home - town depot - vehicle)
  (:htn :parameters (?x - place) :ordered-subtasks (and (move t ?y) (move t moon)))
  (:init (at t home) (near t) (at t))
  (:goal (at t nowhere)))"""


def test_problem_errors() -> None:
    assert messages(GOOD, BAD_PROBLEM) == [
        "p.hddl:2:23: duplicate object 't' (first at p.hddl:2:13)",
        "p.hddl:2:33: undeclared type 'town' in object 'home'",
        "p.hddl:2:45: duplicate object 'depot' (first at d.hddl:3:15)",
        "p.hddl:3:57: variable '?y' is used in the initial task network but not bound",
        "p.hddl:3:69: undeclared object or constant 'moon' in the initial task network",
        "p.hddl:4:22: undeclared predicate 'near' in :init",
        "p.hddl:4:31: predicate 'at' takes 2 argument(s), given 1 in :init",
        "p.hddl:5:10: undeclared object or constant 'nowhere' in :goal",
    ]


def test_cyclic_type_hierarchy() -> None:
    assert messages("(define (domain d) (:types a - b b - a))") == [
        "d.hddl:1:28: type 'a' is its own ancestor",
        "d.hddl:1:34: type 'b' is its own ancestor",
    ]


def test_composition_keeps_identical_declarations_and_reports_clashes(tmp_path) -> None:
    library = tmp_path / "library.hddl"
    library.write_text("(define (domain lib) (:predicates (p ?x)) (:task greet) (:action wave))")
    task = tmp_path / "task.hddl"
    task.write_text(
        "(define (domain task) (:predicates (p ?x) (q)) (:task greet) (:method m :parameters () :task (greet) :subtasks (wave)) (:action wave))"
    )
    domain = load_domain(library, task)
    assert domain.name == "task"
    assert [p.name for p in domain.predicates] == ["p", "q"]
    assert [t.name for t in domain.tasks] == ["greet"]
    assert validate(domain) == []

    clash = tmp_path / "clash.hddl"
    clash.write_text("(define (domain c)\n (:predicates (p ?x ?y))\n (:action wave :parameters (?a)))")
    with pytest.raises(HddlError) as err:
        load_domain(library, clash)
    assert str(err.value) == (
        f"{clash}:2:16: predicate 'p' clashes with its definition at {library}:1:36\n"
        f"{clash}:3:11: action 'wave' clashes with its definition at {library}:1:66"
    )


def test_compose_of_one_domain_is_itself() -> None:
    d = parse_domain(GOOD)
    assert compose([d]) is d


def test_sar_check_lists_every_error_and_exits_2(tmp_path, capsys) -> None:
    f = tmp_path / "bad.hddl"
    f.write_text(
        "(define (domain d) (:predicates (p ?x)) (:action a :precondition (q)) (:action b :effect (p)))"
    )
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"error: {f}:1:66: undeclared predicate 'q' in the precondition of action 'a'" in err
    assert f"error: {f}:1:90: predicate 'p' takes 1 argument(s), given 0 in the effect of action 'b'" in err
    assert "2 error(s) in 1 file(s)" in err


def test_sar_check_accepts_a_good_model(tmp_path, capsys) -> None:
    d, p = tmp_path / "d.hddl", tmp_path / "p.hddl"
    d.write_text(GOOD)
    p.write_text(
        "(define (problem p) (:domain d) (:objects t - truck) (:htn :subtasks (move t depot)) (:init))"
    )
    assert main(["check", str(d), str(p)]) == 0
    assert capsys.readouterr().out == "ok: domain 'd' (1 tasks, 1 methods, 1 actions) and 1 problem(s)\n"


def test_sar_check_reports_a_syntax_error_with_a_caret(tmp_path, capsys) -> None:
    f = tmp_path / "broken.hddl"
    f.write_text(
        "(define (domain d)\n  (:task move :parameters (?v))\n  (:method m :parameters (?v)\n    :task (move ?v))\n    :subtasks ())\n"
    )
    assert main(["check", str(f)]) == 2
    assert capsys.readouterr().err == (
        f"error: {f}:5:5: syntax error: unexpected ':subtasks'; expected '(' or ')'\n"
        "        :subtasks ())\n"
        "        ^\n"
        "1 error(s) in 1 file(s)\n"
    )

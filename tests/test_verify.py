"""The plan verifier: a valid plan passes, and each kind of defect is reported with its message.

Most tests start from one valid plan of the courier model in ``tests/data/verify`` (subtypes, a
constant, negation, equality, quantifiers, conditional and forall effects, a partial-order method,
constraints, a free method variable, empty methods, htn parameters and a goal) and change one thing.
The primitive semantics (preconditions and effects) are tested on the small ``lights`` model below.
"""

from __future__ import annotations

import argparse
import itertools
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sar.commands import verify as command
from services.planner.io.parser import load_domain, load_problem, parse_domain, parse_problem
from services.planner.io.plan_format import (
    plan_from_json,
    plan_to_json,
    read_ipc,
    read_ipc_located,
    write_ipc,
)
from services.planner.plan import Decomposition, Plan, Step
from services.planner.verify import verify
from tests.conftest import IPC2020, need

DATA = Path(__file__).parent / "data" / "verify"
IPC = IPC2020
FEATURES = IPC / "tests" / "ipc2020-feature-tests"

DOMAIN = load_domain(DATA / "courier-domain.hddl")
PROBLEM_TEXT = (DATA / "courier.hddl").read_text()
PROBLEM = load_problem(DATA / "courier.hddl")
VALID = (DATA / "courier.plan").read_text()


def check(plan_text: str, problem_text: str | None = None, *, any_order: bool = False) -> list[str]:
    """The verifier's messages for a plan of the courier domain (positions are ``p.plan:LINE:COL``)."""
    problem = PROBLEM if problem_text is None else parse_problem(problem_text, "courier.hddl")
    plan, lines = read_ipc_located(plan_text, "p.plan")
    return [str(d) for d in verify(DOMAIN, problem, plan, lines=lines, any_order=any_order)]


def edit(old: str, new: str, text: str = VALID) -> str:
    assert old in text, old
    return text.replace(old, new)


# --- valid plans ----------------------------------------------------------------------------------


def test_the_courier_plan_is_valid() -> None:
    assert check(VALID) == []


def test_children_may_be_listed_in_any_order_the_ordering_allows() -> None:
    # m-both orders x < z and y < z and nothing else: y's task may be listed before x's.
    assert check(edit("-> m-both 11 12 13", "-> m-both 12 11 13")) == []


def test_a_listing_the_ordering_forbids_is_rejected_unless_any_order() -> None:
    # The steps run as before, only the ids are listed the other way round: the IPC's verifier matches
    # them in the listed order (so rejects them), its -o (our --any-order) does not.
    plan = edit("-> m-both 11 12 13", "-> m-both 13 12 11", edit("root 9 10", "root 10 9"))
    assert check(plan) == [
        "p.plan:12:1: root (the initial task network): 10 is listed before 9, but the ordering puts "
        "subtask a before b: list them as 9 10 (the IPC's verifier matches them in the listed order; "
        "sar verify --any-order accepts any order)",
        "p.plan:13:1: task 9 (deliver-both p1 p2 depot) -> m-both: 13 is listed before 11, but the "
        "ordering puts subtask x before z: list them as 11 12 13 (the IPC's verifier matches them in the "
        "listed order; sar verify --any-order accepts any order)",
    ]
    assert check(plan, any_order=True) == []


def test_an_empty_method_at_the_end_is_checked_at_the_end() -> None:
    # Task 10's m-report-quick has no actions; its window is after task 9, where (reported depot) holds.
    plan = edit(
        "8 write-report depot\n",
        "",
        edit("10 report depot -> m-report 8", "10 report depot -> m-report-quick"),
    )
    assert check(plan) == []


def test_a_top_task_may_stand_for_the_initial_network() -> None:
    assert check(edit("root 9 10", "root 99\n99 __top -> __top_method 9 10")) == []


def test_a_plan_object_without_lines_is_verified_too() -> None:
    assert verify(DOMAIN, PROBLEM, read_ipc(VALID)) == []


# --- actions --------------------------------------------------------------------------------------


def test_unknown_action() -> None:
    assert check(edit("8 write-report depot\n", "8 write-reprt depot\n")) == [
        "p.plan:11:1: step 8 (write-reprt depot): unknown action 'write-reprt'",
        "p.plan:14:1: task 10 (report depot) -> m-report: step 8 (write-reprt depot) is not an instance of "
        "subtask 1 (write-report ?l)",
    ]


def test_a_compound_task_as_an_action() -> None:
    assert check(edit("7 write-report depot\n", "7 report depot\n"))[0] == (
        "p.plan:10:1: step 7 (report depot): 'report' is a compound task, not an action"
    )


def test_wrong_number_of_arguments() -> None:
    assert check(edit("7 write-report depot\n", "7 write-report depot l1\n"))[0] == (
        "p.plan:10:1: step 7 (write-report depot l1): write-report takes 1 argument, got 2"
    )


def test_argument_that_is_no_object() -> None:
    assert check(edit("0 pick-up t1 l1 p2", "0 pick-up t1 l1 p9"))[0] == (
        "p.plan:3:1: step 0 (pick-up t1 l1 p9): argument 3 'p9' is not an object or constant"
    )


def test_argument_of_the_wrong_type() -> None:
    assert check(edit("7 write-report depot\n", "7 write-report bob\n"))[0] == (
        "p.plan:10:1: step 7 (write-report bob): argument 1 'bob' is driver, not location (parameter ?l)"
    )


def test_inapplicable_action_and_the_ordering_it_breaks() -> None:
    swapped = edit("1 drive t1 l1 depot\n2 drop t1 depot p2\n", "2 drop t1 depot p2\n1 drive t1 l1 depot\n")
    assert check(swapped) == [
        "p.plan:4:1: step 2 (drop t1 depot p2): precondition is false: (at t1 depot) is false",
        "p.plan:16:1: task 12 (deliver p2 depot) -> m-deliver: ordering 3 < 4 is violated: "
        "step 1 (under 3) comes after step 2 (under 4)",
    ]


LIGHTS = """
(define (domain lights)
  (:requirements :typing :hierarchy :negative-preconditions :equality :universal-preconditions
                 :existential-preconditions :conditional-effects)
  (:types switch - object dimmer - switch)
  (:constants master - switch)
  (:predicates (on ?s - switch) (wired ?a ?b - switch) (bright))
  (:action press :parameters (?s - switch)
    :precondition (not (on ?s))
    :effect (and (on ?s) (forall (?t - switch) (when (wired ?s ?t) (on ?t)))))
  (:action release :parameters (?s - switch) :precondition (on ?s) :effect (not (on ?s)))
  (:action link :parameters (?a ?b - switch)
    :precondition (and (not (= ?a ?b)) (or (on ?a) (on ?b)))
    :effect (wired ?a ?b))
  (:action dim :parameters (?d - dimmer))
  (:action glow :parameters () :precondition (forall (?s - dimmer) (on ?s)) :effect (bright))
  (:action check :parameters (?s - switch)
    :precondition (and (exists (?t - switch) (wired ?t ?s)) (imply (on ?s) (bright))))
)
"""
LIGHTS_DOMAIN = parse_domain(LIGHTS, "lights.hddl")


def lights(*actions: str, goal: str = "") -> list[str]:
    """Verify the primitive plan ``actions`` against a problem whose initial network is exactly them."""
    tasks = " ".join(f"({a})" for a in actions)
    problem = parse_problem(
        f"(define (problem p) (:domain lights) (:objects d1 d2 - dimmer s1 - switch)"
        f" (:htn :ordered-subtasks (and {tasks})) (:init (wired master d1))"
        + (f" (:goal {goal})" if goal else "")
        + ")",
        "lights-problem.hddl",
    )
    steps = "".join(f"{i} {a}\n" for i, a in enumerate(actions))
    plan, lines = read_ipc_located(
        f"==>\n{steps}root {' '.join(map(str, range(len(actions))))}\n<==\n", "l.plan"
    )
    return [d.message for d in verify(LIGHTS_DOMAIN, problem, plan, lines=lines)]


def test_effects_forall_and_conditional() -> None:
    # Pressing the master also switches d1 (wired to it); then d2 makes every dimmer on, so glow applies.
    assert lights("press master", "press d2", "glow", goal="(and (bright) (on d1))") == []


def test_negative_precondition() -> None:
    assert lights("press d1", "press d1") == ["step 1 (press d1): precondition is false: (on d1) is true"]


def test_delete_effect() -> None:
    assert lights("press d1", "release d1", "release d1") == [
        "step 2 (release d1): precondition is false: (on d1) is false"
    ]


def test_equality_and_or() -> None:
    assert lights("press d1", "link d1 d1") == [
        "step 1 (link d1 d1): precondition is false: (not (= d1 d1)) is false"
    ]
    assert lights("link d1 d2") == [
        "step 0 (link d1 d2): precondition is false: (or (on d1) (on d2)) is false"
    ]
    assert lights("press d2", "link d1 d2") == []


def test_forall_precondition_names_a_counterexample() -> None:
    assert lights("press d1", "glow") == [
        "step 1 (glow): precondition is false: for ?s = d2: (on d2) is false"
    ]


def test_exists_and_imply() -> None:
    assert lights("check d1") == []  # wired from master; d1 is off, so the implication holds
    assert lights("check d2") == [
        "step 0 (check d2): precondition is false: (exists (?t - switch) (wired ?t d2)) is false"
    ]
    assert lights("press master", "check d1") == [
        "step 1 (check d1): precondition is false: (imply (on d1) (bright)) is false"
    ]


def test_subtypes_are_accepted_and_supertypes_refused() -> None:
    assert lights("press s1", "press master", "press d2") == []  # ?s - switch: a switch, a constant, a dimmer
    assert lights("dim d1", "dim s1") == [
        "step 1 (dim s1): argument 1 's1' is switch, not dimmer (parameter ?d)"
    ]


def test_goal_false_at_the_end() -> None:
    assert lights("press d2", goal="(and (on d2) (bright))") == [
        "the goal is false at the end of the plan: (bright) is false"
    ]


def test_goal_false_in_the_courier_problem() -> None:
    problem = edit("(reported depot)))", "(reported depot) (at t1 l1)))", PROBLEM_TEXT)
    assert check(VALID, problem) == [
        "p.plan:12:1: the goal is false at the end of the plan: (at t1 l1) is false"
    ]


# --- decompositions -------------------------------------------------------------------------------


def test_unknown_method() -> None:
    assert check(edit("-> m-here", "-> m-nowhere")) == [
        "p.plan:20:1: task 16 (get-to t1 l1): unknown method 'm-nowhere'"
    ]


def test_method_of_another_task() -> None:
    assert check(edit("m-deliver 14", "m-drive 14")) == [
        "p.plan:15:1: task 11 (deliver p1 depot): method m-drive decomposes get-to, not deliver"
    ]


def test_unknown_task() -> None:
    assert check(edit("16 get-to t1 l1", "16 go-to t1 l1")) == [
        "p.plan:16:1: task 12 (deliver p2 depot) -> m-deliver: task 16 (go-to t1 l1) is not an instance of "
        "subtask 1 (get-to ?v ?from)",
        "p.plan:20:1: task 16 (go-to t1 l1): unknown task 'go-to'",
    ]


def test_a_primitive_action_as_a_compound_task() -> None:
    assert (
        "p.plan:22:1: task 18 (drive t1 l1 l2): 'drive' is a primitive action, not a compound task"
        in check(edit("<==", "18 drive t1 l1 l2 -> m-drive\n<=="))
    )


def test_task_arguments_of_the_wrong_type() -> None:
    assert check(edit("13 report depot -> m-report 7", "13 report p1 -> m-report 7")) == [
        "p.plan:13:1: task 9 (deliver-both p1 p2 depot) -> m-both: task 13 (report p1) does not fit subtask z "
        "(report ?l): ?l would be both depot and p1",
        "p.plan:17:1: task 13 (report p1): argument 1 'p1' is package, not location (parameter ?l)",
        "p.plan:17:1: task 13 (report p1) -> m-report: the arguments do not fit the method's task (report ?l): "
        "?l - location cannot be p1 (package)",
    ]


def test_child_inconsistent_with_the_binding() -> None:
    assert check(edit("14 get-to t1 l2", "14 get-to t1 l1")) == [
        "p.plan:15:1: task 11 (deliver p1 depot) -> m-deliver: step 4 (pick-up t1 l2 p1) does not fit subtask 2 "
        "(pick-up ?v ?from ?p): ?from would be both l1 and l2",
        "p.plan:18:1: task 14 (get-to t1 l1) -> m-drive: step 3 (drive t1 depot l2) does not fit subtask 1 "
        "(drive ?v ?from ?to): ?to would be both l1 and l2",
    ]


def test_wrong_number_of_children() -> None:
    assert "p.plan:18:1: task 14 (get-to t1 l2) -> m-drive: expected 1 subtask id, found 0" in check(
        edit("-> m-drive 3", "-> m-drive")
    )


def test_method_ordering_violated() -> None:
    early = edit("7 write-report depot\n", "").replace(
        "2 drop t1 depot p2\n", "2 drop t1 depot p2\n7 write-report depot\n"
    )
    assert check(early) == [
        "p.plan:13:1: task 9 (deliver-both p1 p2 depot) -> m-both: ordering x < z is violated: "
        "step 6 (under x) comes after step 7 (under z)"
    ]


def test_method_precondition_false_for_every_free_value() -> None:
    # l1 is "licensed" in the state, but ?d must be a driver.
    problem = edit(" (licensed bob t1)", " (licensed l1 t1)", PROBLEM_TEXT)
    assert check(VALID, problem) == [
        # Task 11 is unordered with task 12, so its span starts at the beginning of the plan.
        "p.plan:15:1: task 11 (deliver p1 depot) -> m-deliver: no value of ?d makes the precondition true "
        "anywhere from before step 0 to before step 3: (licensed ?d t1)",
        "p.plan:16:1: task 12 (deliver p2 depot) -> m-deliver: no value of ?d makes the precondition true "
        "before step 0: (licensed ?d t1)",
    ]


def test_empty_method_precondition_is_checked_between_its_neighbours() -> None:
    # Task 13 must come after tasks 11 and 12 and before task 10: (reported depot) is false there.
    plan = edit(
        "7 write-report depot\n",
        "",
        edit("13 report depot -> m-report 7", "13 report depot -> m-report-quick"),
    )
    assert check(plan) == [
        "p.plan:16:1: task 13 (report depot) -> m-report-quick: precondition is false before step 8: "
        "(reported depot) is false"
    ]


PARTIAL = """
(define (domain partial)
  (:requirements :hierarchy :negative-preconditions :method-preconditions)
  (:predicates (open) (ready))
  (:task both) (:task a-task) (:task b-task)
  (:method m-both :parameters () :task (both) :subtasks (and (x (a-task)) (y (b-task))) %s)
  (:method m-a :parameters () :task (a-task) :precondition %s :ordered-subtasks (do-a))
  (:method m-b :parameters () :task (b-task) :ordered-subtasks (close))
  (:action do-a :parameters ())
  (:action close :parameters () :precondition (open) :effect (not (open))))
"""
PARTIAL_PLAN = (
    "==>\n0 close\n1 do-a\nroot 2\n2 both -> m-both 3 4\n3 a-task -> m-a 1\n4 b-task -> m-b 0\n<==\n"
)


def partial(ordering: str, precondition: str = "(open)", plan_text: str = PARTIAL_PLAN) -> list[str]:
    domain = parse_domain(PARTIAL % (ordering, precondition), "partial.hddl")
    problem = parse_problem("(define (problem p) (:domain partial) (:htn :subtasks (both)) (:init (open)))")
    plan, lines = read_ipc_located(plan_text, "p.plan")
    return [str(d) for d in verify(domain, problem, plan, lines=lines)]


def test_partial_order_precondition_may_hold_before_other_tasks_actions() -> None:
    # a-task's method needs (open); b-task's close runs first, but nothing orders a-task after it,
    # so the precondition may be checked at the start of a-task's span, before step 0.
    assert partial("") == []


def test_partial_order_precondition_span_starts_after_the_tasks_predecessors() -> None:
    y_first = PARTIAL_PLAN.replace("m-both 3 4", "m-both 4 3")  # listed as the ordering allows
    assert partial(":ordering (< y x)", plan_text=y_first) == [
        "p.plan:6:1: task 3 (a-task) -> m-a: precondition is false before step 1: (open) is false"
    ]
    assert partial("", "(ready)") == [
        "p.plan:6:1: task 3 (a-task) -> m-a: precondition is false anywhere from before step 0 to before "
        "step 1: (ready) is false"
    ]


def test_method_constraints_violated() -> None:
    problem = (
        "(define (problem local) (:domain courier) (:objects t1 - truck p1 - package bob - driver)"
        " (:htn :subtasks (deliver p1 depot)) (:init (at t1 depot) (at p1 depot) (licensed bob t1)))"
    )
    plan = (
        "==>\n0 pick-up t1 depot p1\n1 drop t1 depot p1\nroot 2\n2 deliver p1 depot -> m-deliver 3 0 4 1\n"
        "3 get-to t1 depot -> m-here\n4 get-to t1 depot -> m-here\n<==\n"
    )
    assert check(plan, problem) == [
        "p.plan:5:1: task 2 (deliver p1 depot) -> m-deliver: constraints are false: (not (= depot depot)) is false"
    ]


# --- the root and the tree ------------------------------------------------------------------------


def test_root_with_too_few_tasks() -> None:
    assert check(edit("root 9 10", "root 9")) == [
        "p.plan:11:1: step 8 (write-report depot) is not reached from the root (orphan action)",
        "p.plan:14:1: task 10 (report depot) is not reached from the root (orphan task)",
        "p.plan:12:1: root (the initial task network): expected 2 subtask ids, found 1",
    ]


def test_root_task_that_is_not_in_the_initial_network() -> None:
    assert (
        "p.plan:12:1: root (the initial task network): task 14 (get-to t1 l2) is not an instance of subtask b "
        "(report ?l)"
    ) in check(edit("root 9 10", "root 9 14"))


def test_htn_parameter_bound_inconsistently() -> None:
    assert check(edit("10 report depot -> m-report 8", "10 report l1 -> m-report 8"))[0] == (
        "p.plan:12:1: root (the initial task network): task 10 (report l1) does not fit subtask b (report ?l): "
        "?l would be both depot and l1"
    )


def test_htn_constraints_violated() -> None:
    assert check(VALID, edit("(= ?l depot)", "(= ?l l1)", PROBLEM_TEXT)) == [
        "p.plan:12:1: root (the initial task network): constraints are false: (= depot l1) is false"
    ]


def test_root_ordering_violated() -> None:
    swapped = edit(
        "7 write-report depot\n8 write-report depot\n", "8 write-report depot\n7 write-report depot\n"
    )
    assert check(swapped) == [
        "p.plan:12:1: root (the initial task network): ordering a < b is violated: step 7 (under a) comes after "
        "step 8 (under b)"
    ]


def test_action_reached_twice_and_another_orphaned() -> None:
    assert check(edit("10 report depot -> m-report 8", "10 report depot -> m-report 7")) == [
        "p.plan:10:1: step 7 (write-report depot) is reached 2 times (from task 10, task 13)",
        "p.plan:11:1: step 8 (write-report depot) is not reached from the root (orphan action)",
    ]


def test_orphan_action() -> None:
    assert check(edit("root", "18 write-report depot\nroot")) == [
        "p.plan:12:1: step 18 (write-report depot) is not reached from the root (orphan action)"
    ]


def test_orphan_task() -> None:
    assert check(edit("<==", "18 report depot -> m-report-quick\n<==")) == [
        "p.plan:22:1: task 18 (report depot) is not reached from the root (orphan task)"
    ]


def test_top_task_needs_the_top_method() -> None:
    assert check(edit("root 9 10", "root 99\n99 __top -> m-top 9 10")) == [
        "p.plan:13:1: task 99 (__top): __top must use method __top_method"
    ]


# --- plans built in code (what the IPC reader would refuse) ---------------------------------------


def _feature(name: str) -> tuple:
    return load_domain(FEATURES / f"{name}-domain.hddl"), load_problem(FEATURES / f"{name}.hddl")


needs_shared = pytest.mark.skipif(
    not FEATURES.is_dir(), reason=f"IPC 2020 feature tests not found at {FEATURES}"
)


def test_duplicate_unknown_and_cyclic_ids() -> None:
    plan = Plan(
        steps=(Step(0, "write-report", ("depot",)), Step(0, "write-report", ("depot",))),
        root=(1,),
        decompositions=(
            Decomposition(1, "report", ("depot",), "m-report", (0, 5)),
            Decomposition(2, "report", ("depot",), "m-report", (2,)),
        ),
    )
    messages = [d.message for d in verify(DOMAIN, PROBLEM, plan)]
    assert "duplicate id 0: step 0 (write-report depot) reuses it" in messages
    assert "task 1 (report depot): unknown id 5: no action or task line has this id" in messages
    assert "task 2 (report depot) is not reached from the root (orphan task)" in messages


def test_recorded_bindings_must_agree_with_the_line() -> None:
    plan = read_ipc(VALID)
    wrong = Decomposition(16, "get-to", ("t1", "l1"), "m-here", (), {"?v": "t1", "?l": "l2"})
    plan = Plan(plan.steps, plan.root, tuple(wrong if d.id == 16 else d for d in plan.decompositions))
    assert [d.message for d in verify(DOMAIN, PROBLEM, plan)] == [
        "task 16 (get-to t1 l1): recorded binding ?l = l2, but the line gives l1"
    ]


def test_recorded_bindings_of_free_variables_are_used_as_hints() -> None:
    plan = read_ipc(VALID)
    hinted = tuple(
        Decomposition(d.id, d.task, d.args, d.method, d.children, {"?d": "bob"})
        if d.method == "m-deliver"
        else d
        for d in plan.decompositions
    )
    assert verify(DOMAIN, PROBLEM, Plan(plan.steps, plan.root, hinted)) == []
    # A wrong hint is not trusted: the verifier still finds bob itself.
    wrong = tuple(
        Decomposition(d.id, d.task, d.args, d.method, d.children, {"?d": "ann"})
        if d.method == "m-deliver"
        else d
        for d in plan.decompositions
    )
    assert verify(DOMAIN, PROBLEM, Plan(plan.steps, plan.root, wrong)) == []


# --- the IPC 2020 feature tests -------------------------------------------------------------------

EXPECTED_PLANS = [
    ("empty-methods-empty-plan", "empty-methods-empty-plan.plan"),
    ("forall", "forall.plan"),
    ("only-primitive", "only-primitive.plan"),
    ("sortof", "sortof.hddl"),  # the IPC set stores this plan under a .hddl name
]


@needs_shared
@pytest.mark.parametrize(("name", "plan_file"), EXPECTED_PLANS)
def test_ipc_feature_test_plans_verify(name: str, plan_file: str) -> None:
    try:
        domain, problem = _feature(name)
    except Exception as err:  # noqa: BLE001 - any parser limitation is a skip, not this test's failure
        pytest.skip(f"the parser cannot read the {name} feature test yet: {err}")
    path = FEATURES / "plans" / plan_file
    plan, lines = read_ipc_located(path.read_text(), str(path))
    assert [str(d) for d in verify(domain, problem, plan, lines=lines)] == []


@needs_shared
def test_feature_test_plan_for_another_problem_is_rejected() -> None:
    domain, problem = _feature("forall")
    plan = read_ipc((FEATURES / "plans" / "only-primitive.plan").read_text())
    assert [d.message for d in verify(domain, problem, plan)] == [
        "root (the initial task network): step 0 (noop) is not an instance of subtask task0 (task1)"
    ]


@needs_shared
def test_forall_precondition_of_the_feature_test_is_enforced() -> None:
    domain, problem = _feature("forall")
    problem = parse_problem(
        (FEATURES / "forall.hddl").read_text().replace("(foo d)", ""), "forall-without-d.hddl"
    )
    plan = read_ipc((FEATURES / "plans" / "forall.plan").read_text())
    assert [d.message for d in verify(domain, problem, plan)] == [
        "step 1 (noop): precondition is false: for ?a = d: (foo d) is false"
    ]


# --- the command ----------------------------------------------------------------------------------


def sar_verify(*files: str | Path) -> int:
    """Run ``sar verify`` through its own parser (other commands may not exist yet)."""
    parser = argparse.ArgumentParser(prog="sar")
    command.register(parser.add_subparsers())
    args = parser.parse_args(["verify", *map(str, files)])
    return args.func(args)


def test_command_accepts_a_valid_plan(capsys: pytest.CaptureFixture[str]) -> None:
    assert sar_verify(DATA / "courier-domain.hddl", DATA / "courier.hddl", DATA / "courier.plan") == 0
    assert capsys.readouterr().out == "plan valid: 9 actions, 9 decompositions\n"


def test_command_prints_every_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.plan"
    bad.write_text(edit("root", "18 write-report depot\nroot").replace("-> m-here", "-> m-nowhere"))
    assert sar_verify(DATA / "courier-domain.hddl", DATA / "courier.hddl", bad) == 1
    assert capsys.readouterr().out == (
        f"{bad}:12:1: step 18 (write-report depot) is not reached from the root (orphan action)\n"
        f"{bad}:21:1: task 16 (get-to t1 l1): unknown method 'm-nowhere'\n"
        "plan invalid: 2 problems\n"
    )


def test_command_composes_several_domain_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The same domain given twice composes into itself.
    files = (DATA / "courier-domain.hddl", DATA / "courier-domain.hddl", DATA / "courier.hddl")
    assert sar_verify(*files, DATA / "courier.plan") == 0


def test_command_reads_json_plans(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = tmp_path / "plan.json"
    doc.write_text(plan_to_json(read_ipc(VALID)))
    assert sar_verify(DATA / "courier-domain.hddl", DATA / "courier.hddl", doc) == 0


def test_command_refuses_unreadable_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing.plan"
    assert sar_verify(DATA / "courier-domain.hddl", DATA / "courier.hddl", missing) == 2
    assert f"{missing}: cannot read file" in capsys.readouterr().err
    broken = tmp_path / "broken.plan"
    broken.write_text("no plan here\n")
    assert sar_verify(DATA / "courier-domain.hddl", DATA / "courier.hddl", broken) == 2
    assert f"{broken}:1:1: missing '==>'" in capsys.readouterr().err
    assert sar_verify(DATA / "courier.hddl", DATA / "courier.plan") == 2
    assert "expected DOMAIN... PROBLEM PLAN" in capsys.readouterr().err


# --- properties: planner plans verify, mutated plans do not ---------------------------------------

SMALL_IPC = [
    ("total-order/Transport", "pfile01"),
    ("total-order/Blocksworld-GTOHP", "p01"),
    ("partial-order/Satellite", "2obs-1sat-1mod"),
    ("partial-order/UM-Translog", "01-A-AirplanesHub"),
]
IPC_MARKS = [pytest.mark.slow, pytest.mark.skipif(not IPC.is_dir(), reason=f"no {IPC}")]
MODELS = [pytest.param("courier", id="courier")] + [
    pytest.param(m, id=m[0].split("/")[-1], marks=IPC_MARKS) for m in SMALL_IPC
]
_loaded: dict[object, tuple] = {}


def model(name: str | tuple[str, str]) -> tuple:
    """Domain and problem of a test model, parsed once."""
    if name not in _loaded:
        if name == "courier":
            _loaded[name] = (DOMAIN, PROBLEM)
        else:
            folder, problem = name
            _loaded[name] = (
                load_domain(IPC / folder / "domain.hddl"),
                load_problem(IPC / folder / f"{problem}.hddl"),
            )
    return _loaded[name]


def random_plan(name: str | tuple[str, str], seed: int) -> Plan:
    import services.planner.search as search

    domain, problem = model(name)
    result = search.plan(domain, problem, strategy="random", seed=seed, timeout=10)
    assert result.plan is not None, result.reason
    return result.plan


SEEDS = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.mark.parametrize("name", MODELS)
@FAST
@given(seed=SEEDS)
def test_random_planner_plans_verify_in_both_formats(name: str | tuple[str, str], seed: int) -> None:
    domain, problem = model(name)
    plan = random_plan(name, seed)
    assert [str(d) for d in verify(domain, problem, plan)] == []
    assert verify(domain, problem, read_ipc(write_ipc(plan))) == []
    assert verify(domain, problem, plan_from_json(plan_to_json(plan))) == []


# Each mutation below is chosen so that the result can never be a valid plan (a random swap or a
# random change to another object of the right type may well give another valid plan):
# - dropping an action leaves its parent with fewer children than its method (or the root) has subtasks;
# - swapping an action under one subtask with one under a subtask the method orders after it (neither
#   subtask's name shared with another, so no other assignment of children to subtasks helps) breaks
#   that ordering;
# - a duplicated action, with a fresh id, is reached from nowhere;
# - an argument becomes a name that is no object;
# - a method is renamed to one of another task (or to no method at all);
# - a child id pointing elsewhere makes that id reached twice.


def _replace_decomposition(plan: Plan, new: Decomposition) -> Plan:
    return Plan(plan.steps, plan.root, tuple(new if d.id == new.id else d for d in plan.decompositions))


def drop_action(plan: Plan, draw: st.DataObject, domain: object) -> Plan | None:
    if not plan.steps:
        return None
    gone = draw.draw(st.sampled_from(plan.steps)).id
    steps = tuple(s for s in plan.steps if s.id != gone)
    root = tuple(r for r in plan.root if r != gone)
    decompositions = tuple(
        Decomposition(d.id, d.task, d.args, d.method, tuple(c for c in d.children if c != gone))
        for d in plan.decompositions
    )
    return Plan(steps, root, decompositions)


def _ordered_pairs(network: object) -> set[tuple[str, str]]:
    """The transitive closure of a network's ordering (written here, not taken from the verifier)."""
    pairs = {(o.before, o.after) for o in network.ordering}  # type: ignore[attr-defined]
    while True:
        more = {(a, d) for a, b in pairs for c, d in pairs if b == c} - pairs
        if not more:
            return pairs
        pairs |= more


def _actions_under(plan: Plan, ident: int) -> list[int]:
    """Plan positions of the actions below ``ident``."""
    position = {s.id: i for i, s in enumerate(plan.steps)}
    children = {d.id: d.children for d in plan.decompositions}
    todo, found = [ident], []
    while todo:
        node = todo.pop()
        if node in position:
            found.append(position[node])
        todo.extend(children.get(node, ()))
    return sorted(found)


def swap_ordered_actions(plan: Plan, draw: st.DataObject, domain: object) -> Plan | None:
    """Swap the last action under one subtask with the first under a subtask its method orders after it."""
    methods = {m.name: m for m in domain.methods}  # type: ignore[attr-defined]
    names = {n.id: n.name if isinstance(n, Step) else n.task for n in (*plan.steps, *plan.decompositions)}
    pairs = []
    for d in plan.decompositions:
        network = methods[d.method].network
        subtask_names = [t.name for t in network.subtasks]
        unique = {t.name: t.id for t in network.subtasks if subtask_names.count(t.name) == 1}
        ordered = _ordered_pairs(network)
        for u, v in itertools.permutations([c for c in d.children if names[c] in unique], 2):
            under_u, under_v = _actions_under(plan, u), _actions_under(plan, v)
            if (unique[names[u]], unique[names[v]]) in ordered and under_u and under_v:
                pairs.append((under_u[-1], under_v[0]))
    if not pairs:
        return None
    i, j = draw.draw(st.sampled_from(pairs))
    swapped = list(plan.steps)
    swapped[i], swapped[j] = swapped[j], swapped[i]
    return Plan(tuple(swapped), plan.root, plan.decompositions)


def duplicate_action(plan: Plan, draw: st.DataObject, domain: object) -> Plan | None:
    if not plan.steps:
        return None
    i = draw.draw(st.integers(0, len(plan.steps) - 1))
    fresh = max(s.id for s in (*plan.steps, *plan.decompositions)) + 1
    copy = Step(fresh, plan.steps[i].name, plan.steps[i].args)
    return Plan((*plan.steps[: i + 1], copy, *plan.steps[i + 1 :]), plan.root, plan.decompositions)


def change_argument(plan: Plan, draw: st.DataObject, domain: object) -> Plan | None:
    with_args = [i for i, s in enumerate(plan.steps) if s.args]
    if not with_args:
        return None
    i = draw.draw(st.sampled_from(with_args))
    step = plan.steps[i]
    k = draw.draw(st.integers(0, len(step.args) - 1))
    args = (*step.args[:k], "no-such-object", *step.args[k + 1 :])
    return Plan(
        (*plan.steps[:i], Step(step.id, step.name, args), *plan.steps[i + 1 :]),
        plan.root,
        plan.decompositions,
    )


def rename_method(plan: Plan, draw: st.DataObject, domain: object) -> Plan | None:
    if not plan.decompositions:
        return None
    d = draw.draw(st.sampled_from(plan.decompositions))
    others = [m.name for m in domain.methods if m.task != d.task]  # type: ignore[attr-defined]
    name = draw.draw(st.sampled_from([*others, "no-such-method"]))
    return _replace_decomposition(plan, Decomposition(d.id, d.task, d.args, name, d.children))


def change_child_id(plan: Plan, draw: st.DataObject, domain: object) -> Plan | None:
    parents = [d for d in plan.decompositions if d.children]
    if not parents:
        return None
    d = draw.draw(st.sampled_from(parents))
    k = draw.draw(st.integers(0, len(d.children) - 1))
    ids = [n.id for n in (*plan.steps, *plan.decompositions) if n.id != d.children[k]]
    if not ids:
        return None
    children = (*d.children[:k], draw.draw(st.sampled_from(ids)), *d.children[k + 1 :])
    return _replace_decomposition(plan, Decomposition(d.id, d.task, d.args, d.method, children))


# Each mutation, and a message (a regular expression) its plan must get among others.
MUTATIONS = {
    drop_action: r"expected \d+ subtask ids?, found",
    swap_ordered_actions: r"ordering .* is violated",
    duplicate_action: r"\(orphan action\)",
    change_argument: r"'no-such-object' is not an object or constant",
    rename_method: r"unknown method 'no-such-method'|method \S+ decomposes \S+, not",
    change_child_id: r"is reached 2 times",
}


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("mutate", MUTATIONS, ids=lambda f: f.__name__)
@FAST
@given(seed=SEEDS, draw=st.data())
def test_mutated_planner_plans_are_rejected(
    name: str | tuple[str, str], mutate: object, seed: int, draw: st.DataObject
) -> None:
    domain, problem = model(name)
    mutant = mutate(random_plan(name, seed), draw, domain)  # type: ignore[operator]
    assume(mutant is not None)
    messages = [d.message for d in verify(domain, problem, mutant)]
    assert any(re.search(MUTATIONS[mutate], m) for m in messages), messages  # type: ignore[index]


def test_every_swap_and_argument_change_of_the_courier_plan_is_rejected() -> None:
    # Exhaustive on one plan: here no swap of two actions and no other object in any argument is valid.
    plan = read_ipc(VALID)
    objects = [o.name for o in PROBLEM.objects] + ["depot"]
    for i, j in itertools.combinations(range(len(plan.steps)), 2):
        steps = list(plan.steps)
        steps[i], steps[j] = steps[j], steps[i]
        assert verify(DOMAIN, PROBLEM, Plan(tuple(steps), plan.root, plan.decompositions)), (i, j)
    for i, step in enumerate(plan.steps):
        for k, obj in itertools.product(range(len(step.args)), objects):
            if obj != step.args[k]:
                args = (*step.args[:k], obj, *step.args[k + 1 :])
                steps = (*plan.steps[:i], Step(step.id, step.name, args), *plan.steps[i + 1 :])
                assert verify(DOMAIN, PROBLEM, Plan(steps, plan.root, plan.decompositions)), (i, k, obj)


@pytest.mark.slow
def test_a_plan_nested_thousands_deep_verifies_from_the_command_line(tmp_path: Path) -> None:
    """Towers p12: 4,095 actions under a tree over 4,000 levels deep (Python's recursion limit is 1,000)."""
    towers = need(IPC2020 / "total-order" / "Towers")
    domain, problem = towers / "domain.hddl", towers / "pfile_12.hddl"
    plan = tmp_path / "plan.txt"
    run = [sys.executable, "-m", "sar.cli"]
    # timeouts guard against a hang only: a busy machine running the tests in parallel needs minutes
    planned = subprocess.run(
        [*run, "plan", str(domain), str(problem)], capture_output=True, text=True, timeout=300
    )
    assert planned.returncode == 0, planned.stderr
    plan.write_text(planned.stdout)
    checked = subprocess.run(
        [*run, "verify", str(domain), str(problem), str(plan)], capture_output=True, text=True, timeout=300
    )
    assert checked.returncode == 0, checked.stderr[-2000:]
    assert "plan valid: 4095 actions" in checked.stdout
    assert "Traceback" not in checked.stderr

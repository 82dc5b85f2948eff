"""The planner's later search modes given a time limit: depth first with methods cheapest first
(``services/planner/choice.py``) and best-first search (``services/planner/bestfirst.py``): what they
find that depth first in file order does not, and that their plans verify.

Models are small inline HDDL texts; every plan is checked by the project's verifier in its strict mode.
"""

from __future__ import annotations

import time

from services.planner.choice import cheapest_first, first, reorders
from services.planner.io.parser import parse_domain, parse_problem
from services.planner.limits import Run
from services.planner.plan import Status
from services.planner.search import DEPTH_FIRST_SHARE, FILE_ORDER_SHARE, Planner, plan
from services.planner.verify import verify

# ``count`` has two recursive methods first, each marking the step it takes and spoiling ``clean``, and
# a one-action way out last. Depth first takes the file order: down the recursion, where every leaf
# fails ``check``, over 2**N different states (N steps, two marks each) before it comes back to ``done``
# at the top. The task-decomposition-graph estimate sees that ``done`` needs one action and each
# recursive method at least two, so best-first search takes ``done`` first.
TRAP = """
(define (domain trap) (:requirements :typing :hierarchy :negative-preconditions :method-preconditions)
  (:types step)
  (:predicates (next ?a ?b - step) (marked-a ?s - step) (marked-b ?s - step) (clean))
  (:task count :parameters (?s - step))
  (:method up-a :parameters (?s ?t - step) :task (count ?s)
    :precondition (next ?s ?t) :ordered-subtasks (and (mark-a ?s) (count ?t)))
  (:method up-b :parameters (?s ?t - step) :task (count ?s)
    :precondition (next ?s ?t) :ordered-subtasks (and (mark-b ?s) (count ?t)))
  (:method done :parameters (?s - step) :task (count ?s) :ordered-subtasks (and (finish ?s)))
  (:action mark-a :parameters (?s - step) :effect (and (marked-a ?s) (not (clean))))
  (:action mark-b :parameters (?s - step) :effect (and (marked-b ?s) (not (clean))))
  (:action finish :parameters (?s - step))
  (:action check :parameters () :precondition (clean)))
"""
STEPS = 30


def trap_problem(n: int = STEPS) -> str:
    steps = " ".join(f"s{i}" for i in range(n))
    chain = " ".join(f"(next s{i} s{i + 1})" for i in range(n - 1))
    return (
        f"(define (problem p) (:domain trap) (:objects {steps} - step)"
        f" (:htn :ordered-subtasks (and (count s0) (check))) (:init (clean) {chain}))"
    )


def test_cheapest_first_depth_first_finds_the_plan_file_order_buries():
    domain, problem = parse_domain(TRAP), parse_problem(trap_problem())
    timeout = 4.0
    start = time.perf_counter()
    result = plan(domain, problem, timeout=timeout)
    elapsed = time.perf_counter() - start
    assert result.status is Status.SOLVED, result.reason
    assert [" ".join((s.name, *s.args)) for s in result.plan.steps] == ["finish s0", "check"]
    assert [d.method for d in result.plan.decompositions] == ["done"]
    assert verify(domain, problem, result.plan) == []
    # File order had its share and found nothing (2**29 leaves); the cheapest-first order (``done``
    # needs one action, each recursive method at least two) found it at once, before best first.
    assert FILE_ORDER_SHARE * timeout * 0.9 <= elapsed < DEPTH_FIRST_SHARE * timeout


def test_cheapest_first_moves_the_way_out_of_a_recursion_first():
    domain, problem = parse_domain(TRAP), parse_problem(trap_problem(4))
    prog = Planner(domain, problem.objects).program(True)
    prog.state.reset([(a.predicate, a.args) for a in problem.init])
    count = prog.tasks["count"]
    assert reorders(prog)
    assert [m.method.name for m, _ in first(count, ("s0",))] == ["up-a", "up-b", "done"]
    assert [m.method.name for m, _ in cheapest_first(prog)(count, ("s0",))] == ["done", "up-a", "up-b"]
    assert not reorders(Planner(parse_domain(_done_first(TRAP)), problem.objects).program(True))


def _done_first(text: str) -> str:
    """TRAP with its ``done`` method declared first: then file order is already cheapest first."""
    start = text.index("  (:method done")
    end = text.index("\n", start) + 1
    done = text[start:end]
    rest = text[:start] + text[end:]
    at = rest.index("  (:method up-a")
    return rest[:at] + done + rest[at:]


def test_best_first_alone_finds_the_plan_depth_first_search_buries():
    domain, problem = parse_domain(TRAP), parse_problem(trap_problem())
    planner = Planner(domain, problem.objects)
    found = planner._best_first(
        problem.init, problem.htn, Run(2.0, None), problem.goal, problem.htn_params, None
    )
    assert found is not None
    assert [" ".join((s.name, *s.args)) for s in found.steps] == ["finish s0", "check"]


def test_without_a_timeout_only_depth_first_runs():
    # The same model with a small chain: depth first alone exhausts the recursion and backtracks to
    # ``done``; its plan is the one best first would find too.
    domain = parse_domain(TRAP)
    problem = parse_problem(trap_problem(4))
    result = plan(domain, problem)
    assert result.status is Status.SOLVED, result.reason
    assert [s.name for s in result.plan.steps] == ["finish", "check"]
    assert verify(domain, problem, result.plan) == []

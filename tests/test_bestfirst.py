"""Best-first search, the planner's second mode (``services/planner/bestfirst.py``): what it finds that
depth-first search does not within a time limit, and that its plans verify.

Models are small inline HDDL texts; every plan is checked by the project's verifier in its strict mode.
"""

from __future__ import annotations

import time

from services.planner.io.parser import parse_domain, parse_problem
from services.planner.plan import Status
from services.planner.search import DEPTH_FIRST_SHARE, plan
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


def test_best_first_finds_the_plan_depth_first_search_buries():
    domain, problem = parse_domain(TRAP), parse_problem(trap_problem())
    timeout = 2.0
    start = time.perf_counter()
    result = plan(domain, problem, timeout=timeout)
    elapsed = time.perf_counter() - start
    assert result.status is Status.SOLVED, result.reason
    assert [" ".join((s.name, *s.args)) for s in result.plan.steps] == ["finish s0", "check"]
    assert [d.method for d in result.plan.decompositions] == ["done"]
    assert verify(domain, problem, result.plan) == []
    # Depth first had its share of the limit and found nothing (2**29 leaves); best first took over.
    assert DEPTH_FIRST_SHARE * timeout * 0.9 <= elapsed < timeout + 1.0


def test_without_a_timeout_only_depth_first_runs():
    # The same model with a small chain: depth first alone exhausts the recursion and backtracks to
    # ``done``; its plan is the one best first would find too.
    domain = parse_domain(TRAP)
    problem = parse_problem(trap_problem(4))
    result = plan(domain, problem)
    assert result.status is Status.SOLVED, result.reason
    assert [s.name for s in result.plan.steps] == ["finish", "check"]
    assert verify(domain, problem, result.plan) == []

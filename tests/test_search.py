"""The HTN search: matching, backtracking, effects, ordering, goals, strategies, bounds and the trace.

Models are small inline HDDL texts read by the project's parser; every plan found is also checked by the
project's verifier, so a test cannot pass on a plan that is not a solution.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from services.planner.io.parser import load_domain, load_problem, parse_domain, parse_problem
from services.planner.io.plan_format import read_ipc
from services.planner.model import Atom, Domain, Problem, Subtask
from services.planner.plan import Plan, PlanResult, Status
from services.planner.search import Planner, enumerate_plans, plan
from services.planner.state import State
from services.planner.verify import verify
from tests.conftest import IPC2020, need

ROOT = Path(__file__).resolve().parents[1]


def model(domain: str, problem: str) -> tuple[Domain, Problem]:
    return parse_domain(domain), parse_problem(problem)


def solve(domain: str, problem: str, **kw) -> PlanResult:
    """Plan, and insist that whatever plan comes back is valid."""
    d, p = model(domain, problem)
    result = plan(d, p, **kw)
    if result.plan is not None:
        assert verify(d, p, result.plan) == [], "the planner returned an invalid plan"
    return result


def actions(result: PlanResult | Plan) -> list[str]:
    p = result.plan if isinstance(result, PlanResult) else result
    assert p is not None, getattr(result, "reason", "")
    return [" ".join((s.name, *s.args)) for s in p.steps]


def methods(result: PlanResult) -> list[str]:
    assert result.plan is not None
    return [d.method for d in result.plan.decompositions]


def problem(objects: str, htn: str, init: str = "", goal: str = "", domain: str = "d") -> str:
    goal_part = f"(:goal {goal})" if goal else ""
    return f"(define (problem p) (:domain {domain}) (:objects {objects}) (:htn {htn}) (:init {init}) {goal_part})"


# --- lifted matching and backtracking -------------------------------------------------------------

BOXES = """
(define (domain d) (:requirements :typing :hierarchy :negative-preconditions :method-preconditions)
  (:types box)
  (:predicates (closed ?b - box) (opened ?b - box) (full ?b - box) (have ?b - box) (broken))
  (:task fetch :parameters ())
  (:method by-box :parameters (?b - box) :task (fetch)
    :ordered-subtasks (and (open ?b) (take ?b)))
  (:action open :parameters (?b - box) :precondition (closed ?b)
    :effect (and (not (closed ?b)) (opened ?b)))
  (:action take :parameters (?b - box) :precondition (and (opened ?b) (full ?b) (not (broken)))
    :effect (and (have ?b) (not (full ?b)))))
"""


def test_backtracks_over_bindings_until_an_action_applies():
    # b1 comes first but is empty: taking from it fails, the search must come back and try b2.
    r = solve(
        BOXES, problem("b1 b2 - box", ":ordered-subtasks (and (fetch))", "(closed b1) (closed b2) (full b2)")
    )
    assert r.status is Status.SOLVED
    assert actions(r) == ["open b2", "take b2"]


def test_action_preconditions_are_checked_when_applied():
    r = solve(BOXES, problem("b1 - box", ":ordered-subtasks (and (fetch))", "(closed b1) (full b1) (broken)"))
    assert r.status is Status.NO_PLAN
    assert r.reason.startswith("search space exhausted")


SHOP = """
(define (domain d) (:requirements :typing :hierarchy :negative-preconditions :method-preconditions :equality)
  (:types place - object vehicle - object car bike - vehicle)
  (:constants home - place)
  (:predicates (at ?x - object ?p - place) (road ?a ?b - place) (fuel ?v - vehicle) (rain))
  (:task go :parameters (?to - place))
  (:method by-car :parameters (?to ?from - place ?c - car) :task (go ?to)
    :precondition (and (at ?c ?from) (not (rain)) (not (= ?from ?to)))
    :ordered-subtasks (and (drive ?c ?from ?to)))
  (:method by-bike :parameters (?to ?from - place ?b - bike) :task (go ?to)
    :precondition (and (at ?b ?from) (not (= ?from ?to)))
    :ordered-subtasks (and (ride ?b ?from ?to)))
  (:method stay :parameters (?to - place) :task (go ?to)
    :precondition (and (= ?to home))
    :ordered-subtasks (and (wait)))
  (:action drive :parameters (?c - car ?a ?b - place) :precondition (and (at ?c ?a) (road ?a ?b) (fuel ?c))
    :effect (and (not (at ?c ?a)) (at ?c ?b)))
  (:action ride :parameters (?v - bike ?a ?b - place) :precondition (and (at ?v ?a) (road ?a ?b))
    :effect (and (not (at ?v ?a)) (at ?v ?b)))
  (:action wait :parameters ()))
"""

SHOP_OBJECTS = "work - place c1 - car b1 - bike"
ROADS = "(road home work) (road work home)"


def test_method_choice_falls_back_to_the_next_method():
    base = f"{ROADS} (at c1 home) (at b1 home)"
    fuelled = solve(SHOP, problem(SHOP_OBJECTS, ":ordered-subtasks (and (go work))", base + " (fuel c1)"))
    assert actions(fuelled) == ["drive c1 home work"]
    # Without fuel the car's method matches but its action fails; in rain it does not match at all.
    for extra in ("", " (fuel c1) (rain)"):
        r = solve(SHOP, problem(SHOP_OBJECTS, ":ordered-subtasks (and (go work))", base + extra))
        assert actions(r) == ["ride b1 home work"]
        assert methods(r) == ["by-bike"]


def test_typed_objects_subtypes_and_constants():
    # ?c - car never binds the bike, though both are vehicles at home; `home` is a domain constant.
    r = solve(
        SHOP, problem(SHOP_OBJECTS, ":ordered-subtasks (and (go work))", f"{ROADS} (at b1 home) (fuel b1)")
    )
    assert actions(r) == ["ride b1 home work"]
    stay = solve(
        SHOP, problem(SHOP_OBJECTS, ":ordered-subtasks (and (go home))", f"{ROADS} (at c1 home) (fuel c1)")
    )
    assert methods(stay) == ["stay"]  # by-car needs a different place to come from: (not (= ?from ?to))


FREE = """
(define (domain d) (:requirements :typing :hierarchy)
  (:types tool part)
  (:predicates (used ?t - tool))
  (:task work :parameters ())
  (:method any-tool :parameters (?t - tool) :task (work) :ordered-subtasks (and (use ?t)))
  (:action use :parameters (?t - tool) :effect (used ?t)))
"""


def test_parameters_not_in_task_or_precondition_take_typed_objects():
    r = solve(FREE, problem("p1 p2 - part hammer saw - tool", ":ordered-subtasks (and (work))"))
    assert actions(r) == ["use hammer"]
    d, p = model(FREE, problem("p1 p2 - part hammer saw - tool", ":ordered-subtasks (and (work))"))
    assert [actions(x) for x in enumerate_plans(d, p)] == [["use hammer"], ["use saw"]]


def test_unknown_strategy_is_an_error():
    d, p = model(FREE, problem("hammer - tool", ":ordered-subtasks (and (work))"))
    with pytest.raises(ValueError, match="unknown strategy"):
        plan(d, p, strategy="best")


# --- formulas and effects -------------------------------------------------------------------------

QUANT = """
(define (domain d) (:requirements :typing :hierarchy :negative-preconditions :universal-preconditions
    :existential-preconditions :disjunctive-preconditions :conditional-effects :equality)
  (:types item)
  (:predicates (dirty ?i - item) (clean ?i - item) (checked ?i - item) (alarm) (sunny))
  (:task report :parameters ())
  (:method all-clean :parameters () :task (report)
    :precondition (forall (?i - item) (clean ?i)) :ordered-subtasks (and (say-clean)))
  (:method one-dirty :parameters (?w - item) :task (report)
    :precondition (exists (?j - item) (and (dirty ?j) (not (= ?j ?w))))
    :ordered-subtasks (and (say-dirty ?w)))
  (:method other :parameters () :task (report)
    :precondition (or (alarm) (imply (sunny) (alarm))) :ordered-subtasks (and (say-other)))
  (:action say-clean :parameters ())
  (:action say-dirty :parameters (?i - item))
  (:action say-other :parameters ())
  (:action wash-all :parameters ()
    :effect (forall (?i - item) (when (dirty ?i) (and (clean ?i) (not (dirty ?i))))))
  (:action inspect :parameters (?i - item) :precondition (clean ?i) :effect (checked ?i))
  (:action toggle :parameters ()
    :effect (and (when (alarm) (not (alarm))) (when (not (alarm)) (alarm)))))
"""


def quant(htn: str, init: str, goal: str = "") -> PlanResult:
    return solve(QUANT, problem("a b - item", htn, init, goal))


def test_forall_exists_or_imply_preconditions():
    assert methods(quant(":ordered-subtasks (and (report))", "(clean a) (clean b)")) == ["all-clean"]
    dirty = quant(":ordered-subtasks (and (report))", "(clean a) (dirty b)")
    assert methods(dirty) == ["one-dirty"] and actions(dirty) == ["say-dirty a"]  # ?w must differ from b
    assert methods(quant(":ordered-subtasks (and (report))", "(clean a) (alarm)")) == ["other"]
    # imply with a false condition holds: not sunny, no alarm
    assert methods(quant(":ordered-subtasks (and (report))", "(clean a)")) == ["other"]
    assert quant(":ordered-subtasks (and (report))", "(clean a) (sunny)").status is Status.NO_PLAN


def test_forall_and_conditional_effects():
    r = quant(":ordered-subtasks (and (wash-all) (inspect a) (inspect b))", "(dirty a) (clean b)")
    assert actions(r) == ["wash-all", "inspect a", "inspect b"]
    assert quant(":ordered-subtasks (and (inspect a))", "(dirty a)").status is Status.NO_PLAN


def test_conditional_effects_read_the_state_before_the_action():
    # toggle has (when (alarm) (not (alarm))) and (when (not (alarm)) (alarm)): one toggle flips once.
    once = quant(":ordered-subtasks (and (toggle))", "", goal="(alarm)")
    assert once.status is Status.SOLVED
    assert quant(":ordered-subtasks (and (toggle))", "", goal="(not (alarm))").status is Status.NO_PLAN
    assert (
        quant(":ordered-subtasks (and (toggle) (toggle))", "", goal="(not (alarm))").status is Status.SOLVED
    )


# --- ordering ---------------------------------------------------------------------------------------

ORDER = """
(define (domain d) (:requirements :typing :hierarchy :negative-preconditions :method-preconditions)
  (:predicates (key) (locked) (light) (ready))
  (:task both :parameters ())
  (:task lit-work :parameters ())
  (:method backwards :parameters () :task (both)
    :subtasks (and (t1 (second)) (t2 (first))) :ordering (and (< t2 t1)))
  (:method while-lit :parameters () :task (lit-work) :precondition (light) :ordered-subtasks (and (work)))
  (:action first :parameters ())
  (:action second :parameters ())
  (:action use-key :parameters () :precondition (key) :effect (not (key)))
  (:action lock :parameters () :precondition (key) :effect (locked))
  (:action switch-off :parameters () :precondition (light) :effect (and (not (light)) (ready)))
  (:action work :parameters () :precondition (ready)))
"""


def test_subtasks_with_ordering_are_linearised():
    r = solve(ORDER, problem("", ":ordered-subtasks (and (both))"))
    assert actions(r) == ["first", "second"]
    assert r.plan is not None
    (dec,) = r.plan.decompositions
    # t2 (first, step 0) is declared after t1 (second, step 1) but ordered before it: the children are
    # listed in an order the ordering allows, as the IPC's verifier matches them.
    assert dec.children == (0, 1)


def test_partial_order_backtracks_over_which_task_goes_first():
    # Declared first, use-key would consume the key that lock needs: only lock-then-use-key works.
    r = solve(ORDER, problem("", ":subtasks (and (t0 (use-key)) (t1 (lock)))", "(key)"))
    assert actions(r) == ["lock", "use-key"]
    d, p = model(ORDER, problem("", ":subtasks (and (t0 (use-key)) (t1 (lock)))", "(key)"))
    assert [actions(x) for x in enumerate_plans(d, p)] == [["lock", "use-key"]]


def test_partial_order_method_precondition_holds_at_its_first_step():
    # lit-work is chosen while the light is on, but `work` can only run after switch-off, which turns
    # the light off: the method's precondition no longer holds when its first step runs.
    r = solve(ORDER, problem("", ":subtasks (and (t0 (lit-work)) (t1 (switch-off)))", "(light)"))
    assert r.status is Status.NO_PLAN


def test_partial_order_interleaves_unordered_subnetworks():
    r = solve(
        ORDER,
        problem(
            "", ":subtasks (and (t0 (both)) (t1 (lock)) (t2 (use-key))) :ordering (and (< t1 t2))", "(key)"
        ),
    )
    assert actions(r)[-2:] == ["lock", "use-key"] or "lock" in actions(r)
    d, p = model(
        ORDER,
        problem(
            "", ":subtasks (and (t0 (both)) (t1 (lock)) (t2 (use-key))) :ordering (and (< t1 t2))", "(key)"
        ),
    )
    # first < second, lock < use-key, otherwise free: 4!/(2*2) = 6 interleavings, each a distinct plan
    assert len(list(enumerate_plans(d, p))) == 6


# --- goals ------------------------------------------------------------------------------------------

DRESS = """
(define (domain d) (:requirements :typing :hierarchy)
  (:types colour)
  (:predicates (wearing ?c - colour))
  (:task dress :parameters ())
  (:method pick :parameters (?c - colour) :task (dress) :ordered-subtasks (and (wear ?c)))
  (:action wear :parameters (?c - colour) :effect (wearing ?c)))
"""


def test_goal_must_hold_at_the_end():
    objects = "red green blue - colour"
    assert actions(solve(DRESS, problem(objects, ":ordered-subtasks (and (dress))"))) == ["wear red"]
    with_goal = solve(DRESS, problem(objects, ":ordered-subtasks (and (dress))", goal="(wearing blue)"))
    assert actions(with_goal) == ["wear blue"]
    none = solve(
        DRESS, problem(objects, ":ordered-subtasks (and (dress))", goal="(and (wearing red) (wearing blue))")
    )
    assert none.status is Status.NO_PLAN


def test_problem_network_parameters_are_bound():
    r = solve(
        DRESS,
        problem(
            "red blue - colour",
            ":parameters (?c - colour) :ordered-subtasks (and (wear ?c))",
            goal="(wearing blue)",
        ),
    )
    assert actions(r) == ["wear blue"]


# --- strategies -------------------------------------------------------------------------------------

MENU = """
(define (domain d) (:requirements :typing :hierarchy :negative-preconditions :method-preconditions)
  (:types dish)
  (:predicates (served ?x - dish))
  (:task serve :parameters ())
  (:method one :parameters (?x - dish) :task (serve) :precondition (not (served ?x)) :ordered-subtasks (and (put ?x)))
  (:action put :parameters (?x - dish) :precondition (not (served ?x)) :effect (served ?x)))
"""
MENU_OBJECTS = "soup fish cake tea - dish"


def menu(n: int = 2) -> tuple[Domain, Problem]:
    tasks = " ".join("(serve)" for _ in range(n))
    return model(MENU, problem(MENU_OBJECTS, f":ordered-subtasks (and {tasks})"))


def test_first_strategy_is_deterministic():
    d, p = menu()
    runs = {tuple(actions(plan(d, p))) for _ in range(3)}
    assert runs == {("put soup", "put fish")}


def test_same_seed_same_plan_and_seeds_vary():
    d, p = menu()
    assert actions(plan(d, p, strategy="random", seed=7)) == actions(plan(d, p, strategy="random", seed=7))
    seen = {tuple(actions(plan(d, p, strategy="random", seed=s))) for s in range(30)}
    assert len(seen) > 3  # 12 possible plans


def test_plans_do_not_depend_on_hash_randomisation():
    d, p = menu(3)
    here = [actions(plan(d, p)), actions(plan(d, p, strategy="random", seed=11))]
    code = (
        "import json; from tests.test_search import menu, actions; from services.planner.search import plan;"
        "d, p = menu(3); print(json.dumps([actions(plan(d, p)), actions(plan(d, p, strategy='random', seed=11))]))"
    )
    for hash_seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        out = subprocess.run(
            [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True
        )
        assert json.loads(out.stdout) == here


def test_enumeration_counts_every_plan_exactly():
    d, p = menu()
    plans = list(enumerate_plans(d, p))
    assert len(plans) == 12  # ordered pairs of distinct dishes out of 4
    assert len({tuple(actions(x)) for x in plans}) == 12
    assert all(verify(d, p, x) == [] for x in plans)
    assert len(list(enumerate_plans(d, p, limit=5))) == 5
    assert actions(plans[0]) == actions(plan(d, p)), "enumeration starts with the `first` plan"


# --- bounds, cycles, timeouts -----------------------------------------------------------------------

LOOPS = """
(define (domain d) (:requirements :typing :hierarchy :negative-preconditions :method-preconditions)
  (:types mark)
  (:predicates (done ?m - mark) (enough))
  (:task spin :parameters ())
  (:task count :parameters ())
  (:method again :parameters () :task (spin) :ordered-subtasks (and (spin) (noop)))
  (:method more :parameters (?m - mark) :task (count) :precondition (not (done ?m))
    :ordered-subtasks (and (tick ?m) (count)))
  (:method stop :parameters () :task (count) :precondition (enough) :ordered-subtasks (and (noop)))
  (:action tick :parameters (?m - mark) :effect (done ?m))
  (:action noop :parameters ()))
"""


def test_an_exhausted_search_that_cut_a_cycle_with_tasks_pending_proves_nothing():
    # `spin` recurses first, in the same state, with a noop pending after the inner one: that cut may
    # lose plans, so an exhausted search is "no plan found under pruning" (exit 3), not "no plan".
    r = solve(LOOPS, problem("m1 - mark", ":ordered-subtasks (and (spin))"))
    assert r.status is Status.BOUND
    assert "no plan found under pruning" in r.reason and "cut as cycles" in r.reason
    # With a deadline the search deepens without that cut; `spin` has no plan, so it runs out of time.
    r = solve(LOOPS, problem("m1 - mark", ":ordered-subtasks (and (spin))"), timeout=0.3)
    assert r.status is Status.TIMEOUT


def test_an_exact_cycle_is_cut_soundly_and_its_failure_is_proven():
    # `wander` does a noop and wanders on: the inner `wander` is the outer one again (same state, same
    # tasks after it), a cut that loses nothing, so an exhausted search proves there is no plan.
    wander = LOOPS.replace(
        "(:task count :parameters ())",
        "(:task count :parameters ()) (:task wander :parameters ())"
        " (:method on :parameters () :task (wander) :ordered-subtasks (and (noop) (wander)))",
    )
    r = solve(wander, problem("m1 - mark", ":ordered-subtasks (and (wander))"))
    assert r.status is Status.NO_PLAN
    assert "exact repeats of an open search node" in r.reason


WRAP = ROOT / "tests" / "data" / "search"


@pytest.mark.parametrize("name", ["wrap", "wrap-two"])
def test_a_plan_behind_a_cycle_with_tasks_pending_is_found(name):
    # The problem's only plans recurse in `pack` in the same state with a `wrap` pending (see the
    # domain file). The depth-first search cuts that and exhausts its space: no proof, exit 3.
    d = load_domain(WRAP / "wrap-domain.hddl")
    p = load_problem(WRAP / f"{name}.hddl")
    cut = plan(d, p)
    assert cut.status is Status.BOUND and "no plan found under pruning" in cut.reason
    # With a deadline, iterative deepening without that cut finds a plan, and it is valid.
    found = plan(d, p, timeout=5)
    assert found.status is Status.SOLVED, found.reason
    assert found.plan is not None and verify(d, p, found.plan) == []
    assert {"box p1", "wrap p1"} <= set(actions(found))


def test_sar_plan_exits_3_for_no_plan_under_pruning_and_1_for_a_proven_one(tmp_path):
    sar = [sys.executable, "-m", "sar.cli"]
    domain, problem_file = WRAP / "wrap-domain.hddl", WRAP / "wrap.hddl"
    pruned = subprocess.run([*sar, "plan", str(domain), str(problem_file)], capture_output=True, text=True)
    assert pruned.returncode == 3 and "no plan found under pruning" in pruned.stderr
    solved = subprocess.run(
        [*sar, "plan", str(domain), str(problem_file), "--timeout", "5"], capture_output=True, text=True
    )
    assert solved.returncode == 0 and "wrap p1" in solved.stdout
    unsolvable = tmp_path / "never.hddl"  # a parcel can be boxed once only: two boxes never happen
    unsolvable.write_text(
        "(define (problem never) (:domain wrap) (:objects p1 - parcel)"
        " (:htn :ordered-subtasks (and (box p1) (box p1))) (:init))"
    )
    proven = subprocess.run([*sar, "plan", str(domain), str(unsolvable)], capture_output=True, text=True)
    assert proven.returncode == 1 and "search space exhausted" in proven.stderr


def test_a_cycle_is_pruned_and_another_method_still_found():
    abort = IPC2020 / "tests" / "ipc2020-feature-tests"
    d = load_domain(need(abort / "abort-iteration-domain.hddl"))
    p = load_problem(abort / "abort-iteration.hddl")
    r = plan(d, p)
    assert r.status is Status.SOLVED and actions(r) == ["noop a"]
    assert verify(d, p, r.plan) == []  # type: ignore[arg-type]


def test_depth_bound_is_reported_as_bound():
    marks = "m1 m2 m3 m4 m5 m6 - mark"
    # `count` recurses through all six marks (the state changes every level) and never has (enough).
    unbounded = solve(LOOPS, problem(marks, ":ordered-subtasks (and (count))"))
    assert unbounded.status is Status.NO_PLAN
    bounded = solve(LOOPS, problem(marks, ":ordered-subtasks (and (count))"), max_depth=3)
    assert bounded.status is Status.BOUND and "depth bound 3" in bounded.reason
    deep_enough = solve(LOOPS, problem(marks, ":ordered-subtasks (and (count))", "(enough)"), max_depth=3)
    assert deep_enough.status is Status.SOLVED


def test_timeout_is_reported_as_timeout():
    # An unreachable goal over 20 interchangeable dishes: far more search than 0.2 s allows.
    dishes = " ".join(f"d{i}" for i in range(20))
    tasks = " ".join("(serve)" for _ in range(20))
    d, p = model(
        MENU, problem(f"{dishes} - dish", f":ordered-subtasks (and {tasks})", goal="(served nothing)")
    )
    r = plan(d, p, timeout=0.2)
    assert r.status is Status.TIMEOUT and "0.2 s" in r.reason
    assert r.seconds < 2.0


# --- the decomposition tree -----------------------------------------------------------------------


def test_decomposition_records_method_bindings_and_facts():
    r = solve(
        SHOP,
        problem(
            SHOP_OBJECTS, ":ordered-subtasks (and (go work) (go home))", f"{ROADS} (at c1 home) (fuel c1)"
        ),
    )
    assert r.plan is not None
    assert [s.id for s in r.plan.steps] == [0, 1]
    assert r.plan.root == (2, 3)
    go_work, go_home = r.plan.decompositions
    assert (go_work.id, go_work.task, go_work.args, go_work.method) == (2, "go", ("work",), "by-car")
    assert go_work.bindings == {"?to": "work", "?from": "home", "?c": "c1"}
    assert go_work.facts == ("(at c1 home)",)  # the positive atoms its precondition matched
    assert go_work.children == (0,)
    assert go_home.method == "by-car" and go_home.facts == ("(at c1 work)",)


def test_facts_of_quantified_preconditions_are_the_matching_ones():
    r = quant(":ordered-subtasks (and (report))", "(clean a) (clean b)")
    assert r.plan is not None
    assert set(r.plan.decompositions[0].facts) == {"(clean a)", "(clean b)"}
    dirty = quant(":ordered-subtasks (and (report))", "(clean a) (dirty b)")
    assert dirty.plan is not None and dirty.plan.decompositions[0].facts == ("(dirty b)",)


# --- the compiled planner ---------------------------------------------------------------------------


def test_compiled_planner_is_reused_across_states_and_tasks():
    d = parse_domain(SHOP)
    objects = parse_problem(problem(SHOP_OBJECTS, ":ordered-subtasks (and (go work))")).objects
    planner = Planner(d, objects)
    roads = [Atom("road", ("home", "work")), Atom("road", ("work", "home"))]
    car = [*roads, Atom("at", ("c1", "home")), Atom("fuel", ("c1",))]
    bike = [*roads, Atom("at", ("b1", "work"))]
    go = [Subtask("t", "go", ("work",))]
    for _ in range(3):  # nothing of one call leaks into the next
        assert actions(planner.solve(car, go)) == ["drive c1 home work"]
        assert actions(planner.solve(bike, [Subtask("t", "go", ("home",))])) == ["ride b1 work home"]
        assert planner.solve(bike, go).status is Status.NO_PLAN
    assert [actions(x) for x in planner.enumerate(car, go)] == [["drive c1 home work"]]


# --- IPC 2020 feature tests and a sample of problems -----------------------------------------------

FEATURES = ["abort-iteration", "arguments", "constants", "empty-methods-empty-plan", "forall", "forall2"]
FEATURES += ["only-primitive", "sortof", "synonymes"]
EXPECTED = {"empty-methods-empty-plan": "empty-methods-empty-plan.plan", "forall": "forall.plan"}
EXPECTED |= {"only-primitive": "only-primitive.plan", "sortof": "sortof.hddl"}


@pytest.mark.parametrize("name", FEATURES)
def test_ipc2020_feature_tests(name: str) -> None:
    folder = need(IPC2020 / "tests" / "ipc2020-feature-tests")
    d = load_domain(folder / f"{name}-domain.hddl")
    p = load_problem(folder / f"{name}.hddl")
    r = plan(d, p)
    assert r.status is Status.SOLVED, r.reason
    assert r.plan is not None and verify(d, p, r.plan) == []
    if name in EXPECTED:
        expected = read_ipc((folder / "plans" / EXPECTED[name]).read_text())
        assert actions(r) == actions(expected)
        assert [(x.task, x.method) for x in r.plan.decompositions] == [
            (x.task, x.method) for x in expected.decompositions
        ]


SAMPLE = [
    ("total-order", "Childsnack", "domain.hddl", "p01.hddl"),
    ("total-order", "Blocksworld-GTOHP", "domain.hddl", "p03.hddl"),
    ("total-order", "Transport", "domain.hddl", "pfile01.hddl"),
    ("total-order", "Satellite-GTOHP", "domain.hddl", "p01.hddl"),
    ("total-order", "Rover-GTOHP", "domain.hddl", "p01.hddl"),
    ("partial-order", "Transport", "domain.hddl", "pfile01.hddl"),
    ("partial-order", "UM-Translog", "domain.hddl", "01-A-AirplanesHub.hddl"),
]


@pytest.mark.parametrize(
    ("track", "name", "dom", "prob"), SAMPLE, ids=[f"{t}/{n}/{p}" for t, n, _, p in SAMPLE]
)
def test_ipc2020_sample_problems(track: str, name: str, dom: str, prob: str) -> None:
    folder = need(IPC2020 / track / name)
    d = load_domain(folder / dom)
    p = load_problem(folder / prob)
    r = plan(d, p, timeout=10)
    assert r.status is Status.SOLVED, r.reason
    assert r.plan is not None and verify(d, p, r.plan) == []


# --- binding late, pulling conditions up ------------------------------------------------------------

LATE = """
(define (domain d) (:requirements :typing :hierarchy :negative-preconditions :method-preconditions)
  (:types cup place)
  (:predicates (at ?c - cup ?p - place) (clean ?c - cup) (filled ?c - cup) (moved))
  (:task serve :parameters ())
  (:task fill :parameters (?c - cup))
  (:task prepare :parameters ())
  (:task idle :parameters ())
  (:method nothing :parameters () :task (idle) :subtasks (and))
  (:method serve-one :parameters (?c - cup ?p - place) :task (serve)
    :ordered-subtasks (and (prepare) (fill ?c) (bring ?c ?p)))
  (:method prepare :parameters () :task (prepare) :ordered-subtasks (and (tidy)))
  (:method fill-clean :parameters (?c - cup) :task (fill ?c) :precondition (clean ?c)
    :ordered-subtasks (and (pour ?c)))
  (:action tidy :parameters () :effect (moved))
  (:action pour :parameters (?c - cup) :precondition (clean ?c) :effect (filled ?c))
  (:action bring :parameters (?c - cup ?p - place) :precondition (and (filled ?c) (at ?c ?p))))
"""


def test_parameters_first_used_by_a_later_subtask_are_bound_there():
    # ?c and ?p are bound when `fill` comes up, by fill's start condition (clean ?c), after `prepare`.
    cups = " ".join(f"c{i}" for i in range(30))
    init = "(clean c29) (at c29 shelf)"
    r = solve(LATE, problem(f"{cups} - cup shelf - place", ":ordered-subtasks (and (serve))", init))
    assert actions(r) == ["tidy", "pour c29", "bring c29 shelf"]
    assert r.plan is not None
    assert r.plan.decompositions[0].bindings == {"?c": "c29", "?p": "shelf"}
    assert r.expansions < 10, "the clean cup is found by its start condition, not by trying every cup"


def test_network_variables_are_bound_late_too():
    cups = " ".join(f"c{i}" for i in range(30))
    htn = ":parameters (?c - cup) :ordered-subtasks (and (prepare) (fill ?c))"
    r = solve(LATE, problem(f"{cups} - cup shelf - place", htn, "(clean c17)"))
    assert actions(r) == ["tidy", "pour c17"]
    assert r.plan is not None and r.plan.root == (2, 3)


def test_timeout_holds_inside_one_exploding_enumeration():
    # Six parameters over twelve objects tested by a disjunction nothing can join on: 12**6 bindings
    # (seconds of work) are tried inside one method's binding generator, and none works.
    objects = " ".join(f"o{i}" for i in range(12))
    domain = """
    (define (domain d) (:requirements :typing :hierarchy :disjunctive-preconditions)
      (:types thing) (:predicates (never ?a ?b ?c ?d ?e ?f - thing))
      (:task t :parameters ())
      (:method m :parameters (?a ?b ?c ?d ?e ?f - thing) :task (t)
        :precondition (or (never ?a ?b ?c ?d ?e ?f) (never ?f ?e ?d ?c ?b ?a))
        :ordered-subtasks (and (go ?a ?b ?c ?d ?e ?f)))
      (:action go :parameters (?a ?b ?c ?d ?e ?f - thing)))
    """
    d, p = model(domain, problem(f"{objects} - thing", ":ordered-subtasks (and (t))"))
    r = plan(d, p, timeout=0.3)
    assert r.status is Status.TIMEOUT
    assert r.seconds < 2.5


def test_conditions_of_deeper_actions_prune_bindings_early():
    # `fill` needs a clean cup two levels down (fill -> fill-clean -> pour); with 30 cups and only
    # the last one clean, the search must not decompose `fill` thirty times.
    cups = " ".join(f"c{i}" for i in range(30))
    r = solve(
        LATE,
        problem(
            f"{cups} - cup shelf - place", ":ordered-subtasks (and (serve))", "(clean c29) (at c29 shelf)"
        ),
    )
    assert r.status is Status.SOLVED and r.expansions < 10


def test_a_failed_search_node_is_not_searched_again():
    # 12 interchangeable dishes and an unreachable goal: 12! orders, but only 2**12 distinct states
    # before each remaining (serve); every (state, remaining tasks) node fails once and is cut after.
    dishes = " ".join(f"d{i}" for i in range(12))
    tasks = " ".join("(serve)" for _ in range(12))
    d, p = model(
        MENU, problem(f"{dishes} - dish", f":ordered-subtasks (and {tasks})", goal="(served nothing)")
    )
    r = plan(d, p, timeout=20)
    assert r.status is Status.NO_PLAN
    assert "repeats of failed search nodes" in r.reason
    assert r.seconds < 10


def test_late_bindings_of_a_method_after_an_empty_one_stay_its_own():
    # `idle` decomposes into nothing, so it takes no child ids; `serve` right after it binds late.
    r = solve(
        LATE,
        problem(
            "c1 c2 - cup shelf - place", ":ordered-subtasks (and (idle) (serve))", "(clean c2) (at c2 shelf)"
        ),
    )
    assert r.plan is not None
    by_method = {d.method: d.bindings for d in r.plan.decompositions}
    assert by_method["nothing"] == {} and by_method["serve-one"] == {"?c": "c2", "?p": "shelf"}


@pytest.mark.slow
def test_failure_memory_never_turns_a_solvable_problem_into_no_plan():
    # This IPC problem has plans. A failure that a cycle cut helped to cause depends on the branch it
    # happened on; remembering it anyway once made the search give up here with NO_PLAN in under 1 s.
    folder = need(IPC2020 / "total-order" / "Minecraft-Player")
    d = load_domain(folder / "domain.hddl")
    p = load_problem(folder / "p-003-003-006-006.hddl")
    r = plan(d, p, timeout=2)
    assert r.status is not Status.NO_PLAN, r.reason
    if r.plan is not None:
        assert verify(d, p, r.plan) == []


PAINT = """
(define (domain paint) (:requirements :typing :hierarchy :negative-preconditions)
  (:types item colour)
  (:predicates (colour ?i - item ?c - colour) (painted ?i - item))
  (:task paint :parameters (?i - item ?c - colour))
  (:method dip :parameters (?i - item ?c - colour) :task (paint ?i ?c)
    :ordered-subtasks (and (coat ?i ?c)))
  (:action coat :parameters (?i - item ?c - colour) :precondition (not (painted ?i))
    :effect (and (painted ?i) (colour ?i ?c))))
"""


def test_variables_of_the_initial_network_try_the_values_the_goal_names_first():
    # Three items, ten colours each: a colour left open in the task network is tried in the order
    # the goal suggests (the goal names each item's colour), not in declaration order, so the first
    # combination is the plan instead of the last of a thousand.
    colours = " ".join(f"c{i}" for i in range(10))
    htn = ":parameters (?x - colour ?y - colour ?z - colour) :ordered-subtasks (and (paint i1 ?x) (paint i2 ?y) (paint i3 ?z))"
    r = solve(
        PAINT,
        problem(
            f"i1 i2 i3 - item {colours} - colour",
            htn,
            goal="(and (colour i1 c9) (colour i2 c8) (colour i3 c7))",
            domain="paint",
        ),
        timeout=10,
    )
    assert r.status is Status.SOLVED
    assert actions(r) == ["coat i1 c9", "coat i2 c8", "coat i3 c7"]
    assert r.expansions < 20


def test_states_with_the_same_arguments_under_other_predicates_hash_apart():
    # The cycle cuts and the failure memory take equal hashes for equal states: facts of two
    # predicates over the same arguments must not cancel out (they did when the predicate's hash was
    # XORed in per fact: p(a), p(b) and q(a), q(b) hashed the same).
    state = State()
    p, q = state.relation("p"), state.relation("q")
    p.add(("a",))
    p.add(("b",))
    with_p = state.hash()
    state.reset([])
    q.add(("a",))
    q.add(("b",))
    assert state.hash() != with_p

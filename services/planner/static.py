"""Search for effect-free domains: when no action changes the state, decomposition is an AND/OR tree walk.

If no action of a domain has an effect, the state never changes, so whether a task can be decomposed
depends only on the task, its arguments and the initial state. A subtask that fails then fails whatever
an earlier sibling chose, and the depth-first walk here gives up the method at once instead of
backtracking chronologically through the siblings as the agenda search must. Under the ``first``
strategy it finds the same plan as the agenda search (tests compare them on every behaviour); under
``random`` it shuffles each task's alternatives as the agenda search does, but it draws fewer times, so a
seed picks a plan of its own.

It applies to total-order programs whose actions have no effects, whose tasks cannot recur below
themselves and whose methods list their subtasks in their one order and bind every parameter up front
(the behaviour models are all of these); :func:`walkable` says whether a program is one. The plan is
built directly, with the ids of ``explain.py``: steps ``0..n-1`` in execution order, then the compound
tasks in pre-order.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from time import perf_counter
from typing import Any

from services.planner.compile import SearchTimeout
from services.planner.explain import bound_facts, facts_now
from services.planner.limits import Run
from services.planner.model import AndEffect, Atom
from services.planner.plan import Decomposition, Plan, Step
from services.planner.program import PRIMITIVE, CMethod, CTask, Program

_DEADLINE_EVERY = 64  # expansions between two looks at the clock
_FACTS_KEPT = 4096  # bindings whose facts one method remembers (then it forgets them all)


def walkable(prog: Program) -> bool:
    """Whether ``prog`` can be searched by :func:`walk`."""
    if not prog.total_order:
        return False
    if any(
        not (isinstance(a.action.effect, AndEffect) and not a.action.effect.args)
        for a in prog.actions.values()
    ):
        return False
    for task in prog.tasks.values():
        if task.recursive:
            return False
        for m in task.methods:
            if m.late or m.method.network.linear() != m.method.network.subtasks:
                return False
    return True


def walk(
    prog: Program,
    roots: Sequence[tuple[CTask, tuple[str, ...]]],
    run: Run,
    rng: random.Random | None,
) -> Plan | None:
    """The first plan of the ground ``roots`` (in order) in the program's current state, or ``None``
    (``run`` then says whether the deadline or the depth bound cut the walk)."""
    facts_of = facts_now(prog)
    steps: list[tuple] = []
    # (task item, method, bindings, facts, children); a child is a step index, or ~k for decs[k]
    decs: list[tuple[Any, CMethod, tuple[str, ...], tuple, list[int]]] = []
    deadline, max_depth = run.deadline, run.max_depth
    expansions = 0

    def decompose(item: tuple, depth: int) -> bool:
        nonlocal expansions
        expansions += 1
        if deadline is not None and not expansions % _DEADLINE_EVERY and perf_counter() > deadline:
            raise SearchTimeout
        if max_depth and depth > max_depth:
            run.bounded += 1
            return False
        alternatives = item[1].alternatives(item[2])
        if rng is not None:
            alternatives = list(alternatives)
            if len(alternatives) > 1:  # shuffling one draws nothing: the same order of draws, sooner
                rng.shuffle(alternatives)
        for method, b in alternatives:
            n_steps, n_decs = len(steps), len(decs)
            children: list[int] = []
            if method.complex:
                facts = facts_of(method, b)
            else:  # a function of the bindings alone: remembered per method
                facts = method.facts_seen.get(b)
                if facts is None:
                    facts = _remember_facts(method, b)
            decs.append((item, method, b, facts, children))
            for sub in method.subtasks(b, 0, None):
                if sub[0] == PRIMITIVE:
                    if not sub[1].apply(sub[2]):
                        break
                    children.append(len(steps))
                    steps.append(sub)
                else:
                    children.append(~len(decs))
                    if not decompose(sub, depth + 1):
                        break
            else:
                return True
            del steps[n_steps:]
            del decs[n_decs:]
        return False

    top: list[int] = []
    try:
        for task, args in roots:
            top.append(~len(decs))
            if not decompose((1, task, args, 0, None), 1):
                return None
    except SearchTimeout:  # from here or from a generated matcher that ran past the deadline
        run.timed_out = True
        return None
    finally:
        run.expansions += expansions
        # `decompose` refers to itself through its closure: without this the cycle (and the lists it
        # holds) would wait for the cyclic garbage collector, whose passes then cost the calls after.
        decompose = None  # type: ignore[assignment]  # noqa: F841
    return _plan(steps, decs, top)


def _remember_facts(method: CMethod, b: tuple[str, ...]) -> tuple[Atom, ...]:
    """The facts behind a literal-only precondition under ``b``, remembered for next time."""
    seen = method.facts_seen
    if len(seen) >= _FACTS_KEPT:
        seen.clear()
    found = seen[b] = bound_facts(method.facts, b)
    return found


def _plan(steps: list[tuple], decs: list[tuple], top: list[int]) -> Plan:
    n = len(steps)
    return Plan(
        tuple([Step(i, s[1].name, s[2]) for i, s in enumerate(steps)]),
        tuple([c if c >= 0 else n + ~c for c in top]),
        tuple(
            [
                Decomposition(
                    n + k,
                    item[1].name,
                    item[2],
                    method.name,
                    tuple([c if c >= 0 else n + ~c for c in children]),
                    dict(zip(method.params, b)),  # noqa: B905 (same length by construction)
                    facts,
                )
                for k, (item, method, b, facts, children) in enumerate(decs)
            ]
        ),
    )

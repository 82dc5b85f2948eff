"""Method choice: the order in which a task's alternatives (method, bindings) are tried.

``first`` keeps file order and the state's (deterministic) binding order, ``shuffled`` draws an order
from a seeded generator, ``cheapest_first`` tries first the methods that need the fewest actions
(TDG-m, ``tdg.py``; a stable reorder of ``first``), and ``protecting`` wraps either to try last the alternatives that may undo goal
facts that hold now (a stable reorder, so nothing is ever dropped).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from services.planner.compile import conjuncts
from services.planner.draws import Rng
from services.planner.model import Formula
from services.planner.program import CMethod, CTask, Program
from services.planner.tdg import costs_of

Alternatives = Callable[[CTask, tuple[str, ...]], Iterator[tuple[CMethod, tuple[str, ...]]]]


def first(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
    """Methods in file order, each method's bindings in the state's (deterministic) order."""
    return task.alternatives(args)


def shuffled(rng: Rng) -> Alternatives:
    """Every applicable (method, binding) pair of a task, in an order drawn from ``rng``."""

    def alternatives(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
        found = list(task.alternatives(args))
        rng.shuffle(found)
        return iter(found)

    return alternatives


def cheapest_first(prog: Program) -> Alternatives:
    """``first`` with each task's methods sorted by the fewest actions they need (TDG-m), ties in file
    order: a way out of a recursion (a base case) before the recursive methods declared above it."""
    cost = costs_of(prog).method

    def alternatives(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
        if task not in reordered:
            return task.alternatives(args)
        found = list(task.alternatives(args))
        found.sort(key=lambda alt: cost[alt[0]])
        return iter(found)

    reordered = {t for t in prog.tasks.values() if cheaper_later(t, cost)}
    return alternatives


def reorders(prog: Program) -> bool:
    """Whether ``cheapest_first`` tries any task's methods in another order than the file's."""
    cost = costs_of(prog).method
    return any(cheaper_later(t, cost) for t in prog.tasks.values())


def cheaper_later(task: CTask, cost: dict[CMethod, float]) -> bool:
    """Whether a method of ``task`` needs fewer actions than one declared before it."""
    seen = float("-inf")
    for m in task.methods:
        if cost[m] < seen:
            return True
        seen = max(seen, cost[m])
    return False


def protecting(alternatives: Alternatives, prog: Program, goal: Formula) -> Alternatives:
    """Alternatives reordered so that those whose subtasks (or anything below them) may delete more goal
    facts that hold now come later (a stable reorder: nothing is dropped, ties keep their order)."""
    goal_facts: set[tuple[str, ...]] = set()
    preds: set[str] = set()
    for lit in conjuncts(goal):
        if lit.kind == "pos" and not lit.vars:
            goal_facts.add(lit.formula.args)  # type: ignore[union-attr]
            preds.add(lit.formula.predicate)  # type: ignore[union-attr]
    deletes = {m: prog.deletes(m) for t in prog.tasks.values() for m in t.methods}
    guarded = {t for t in prog.tasks.values() if any(p in preds for m in t.methods for p, _ in deletes[m])}
    if not guarded:
        return alternatives
    relations = prog.state.relations

    def undoes(alt: tuple[CMethod, tuple[str, ...]]) -> int:
        method, b = alt
        n = 0
        for pred, template in deletes[method]:
            if pred not in preds:
                continue
            # None: bound below the method (or a late binding not made yet), so any value
            pattern = [None if t is None else (b[t] if t.__class__ is int else t[0]) for t in template]  # type: ignore[index]
            if None in pattern:
                continue  # partly unknown: it might delete any of many facts, which says little
            fact = tuple(pattern)
            if fact in goal_facts and fact in relations[pred].facts:
                n += 1
        return n

    def reordered(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
        if task not in guarded:
            return alternatives(task, args)
        found = list(alternatives(task, args))
        if len(found) > 1:
            found.sort(key=undoes)
        return iter(found)

    return reordered

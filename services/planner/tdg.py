"""TDG-m (Bercher et al. 2017): the fewest primitive actions each task of a compiled domain needs.

Worked out once per compiled program, bottom-up over the task decomposition graph (a fixpoint, since
tasks are recursive): per task the fewest actions of any of its methods, per method the sum over its
subtasks. It reads no state and ignores method preconditions, so it never overestimates; a task with
no decomposition that reaches only actions costs infinity. Best-first search (``bestfirst.py``) sums
it over a node's open tasks; the cheapest-first method order (``choice.py``) sorts methods by it.
"""

from __future__ import annotations

from services.planner.program import COMPOUND, PRIMITIVE, SEQUENCE, CMethod, CTask, Program

INFINITE = float("inf")


class Costs:
    """TDG-m of a compiled domain: per task the fewest primitive actions of any decomposition, per
    method the sum over its subtasks. Unknown tasks (a synthetic root) are worked out on first use."""

    def __init__(self, prog: Program) -> None:
        self.task: dict[CTask, float] = {t: INFINITE for t in prog.tasks.values()}
        self.method: dict[CMethod, float] = {}
        self._prog = prog
        self._settle(list(prog.tasks.values()))

    def _settle(self, tasks: list[CTask]) -> None:
        prog = self._prog
        changed = True
        while changed:  # Bellman-Ford over the decomposition graph: costs only go down
            changed = False
            for t in tasks:
                best = self.task.get(t, INFINITE)
                for m in t.methods:
                    cost = 0.0
                    for sub in m.method.network.subtasks:
                        if sub.name in prog.actions:
                            cost += 1
                        else:
                            cost += self.task.get(prog.tasks.get(sub.name), INFINITE)  # type: ignore[arg-type]
                    self.method[m] = cost
                    if cost < best:
                        best = cost
                if best < self.task.get(t, INFINITE):
                    self.task[t] = best
                    changed = True

    def of_task(self, task: CTask) -> float:
        found = self.task.get(task)
        if found is None:
            self.task[task] = INFINITE
            self._settle([task])
            found = self.task[task]
        return found

    def of_item(self, item: tuple) -> float:
        kind, ref = item[0], item[1]
        if kind == PRIMITIVE:
            return 1.0
        if kind == COMPOUND:
            return self.of_task(ref)
        if kind == SEQUENCE:
            return sum(self.of_item(it) for it, _ in ref)
        # BIND and END items are made only by expanding a method, never in a start agenda: a node's
        # estimate is kept incrementally from there (a method's cost counts all its subtasks).
        raise AssertionError(f"no cost for an item of kind {kind} in a start agenda")


_costs_cache: dict[int, tuple[Program, Costs]] = {}


def costs_of(prog: Program) -> Costs:
    """The TDG-m costs of ``prog``, worked out once per compiled program."""
    found = _costs_cache.get(id(prog))
    if found is None or found[0] is not prog:
        if len(_costs_cache) > 64:
            _costs_cache.clear()
        found = _costs_cache[id(prog)] = (prog, Costs(prog))
    return found[1]

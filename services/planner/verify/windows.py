"""Where in the plan a task's conditions may hold: each task's span, and a method's check point.

States are indices into the replayed state list: state i is the one before step i, the last one the
final state. Every task has a *span*: the states after every primitive action that must precede it
and before every one that must follow it, by the ordering of its ancestors' methods and of the initial
task network. HDDL treats a method precondition as an action placed before the method's subtasks,
after the task's predecessors; so the verifier accepts it if it holds at SOME state from the start of
the span up to the state before the method's first primitive descendant. In a totally ordered model
that is exactly one state, the one before the first primitive descendant. It matters in partial-order
plans, where a planner may decompose a task and then run other tasks' actions before this one's first:
the precondition held when the method was chosen. An *empty* decomposition (no primitive descendants)
is accepted if its conditions hold at SOME state of its span; in a totally ordered model that is the
one point between its neighbours.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from services.planner.model import TaskNetwork
from services.planner.plan import Step
from services.planner.verify.context import Context


@dataclass
class Window:
    """A run of states, from index ``lo`` to index ``hi`` (both included)."""

    lo: int
    hi: int

    def narrowed(self, lo: int, hi: int) -> Window:
        """The part of this window that is also within ``lo``..``hi``."""
        return Window(max(self.lo, lo), min(self.hi, hi))

    def states(self) -> range:
        """The window's state indices, in plan order."""
        # An empty range (lo > hi) only happens when an ordering is violated, which is reported anyway.
        return range(min(self.lo, self.hi), max(self.lo, self.hi) + 1)


class Spans:
    """Every task's span, given as the tree is checked from the root down (a parent fixes its
    children's spans once it has settled on how its line fits its method)."""

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx
        self._spans: dict[int, Window] = {}

    def whole(self) -> Window:
        """Every state of the plan: the span of a task nothing orders."""
        return Window(0, len(self.ctx.order))

    def span(self, ident: int) -> Window:
        """The states a task may see, as its neighbours (by its ancestors' ordering) bound them."""
        return self._spans.get(ident, self.whole())

    def check_point(self, ident: int) -> Window:
        """Where a method's conditions may hold: from the start of the task's span up to its first
        primitive action (the whole span if it has none). See the module docstring."""
        extent = self.ctx.extent(ident)
        span = self.span(ident)
        return Window(min(span.lo, extent[0]), extent[0]) if extent else span

    def set_children(self, network: TaskNetwork, children: Mapping[str, int], outer: Window) -> None:
        """Give each child (by subtask id) the part of ``outer`` its siblings' primitive actions leave it."""
        ordering = self.ctx.ordering(network)
        for sub, child in children.items():
            lo, hi = 0, len(self.ctx.order)
            for before, after in ordering:
                if after == sub and (e := self.ctx.extent(children[before])):
                    lo = max(lo, e[1] + 1)
                if before == sub and (e := self.ctx.extent(children[after])):
                    hi = min(hi, e[0])
            # The first parent to set a span keeps it: a task reached twice is reported elsewhere.
            self._spans.setdefault(child, outer.narrowed(lo, hi))


def describe(window: Window, order: Sequence[Step]) -> str:
    """Where in the plan ``window`` is, in words."""
    states = window.states()
    first, last = _before(states[0], order), _before(states[-1], order)
    if first == last:
        return first if first.startswith("before") else f"at {first}"
    return f"anywhere from {first} to {last}"


def _before(index: int, order: Sequence[Step]) -> str:
    return f"before step {order[index].id}" if index < len(order) else "the end of the plan"

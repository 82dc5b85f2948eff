"""Whether a method's constraints and precondition can hold, for some typed value of its free
variables, at some state of a window; and if not, why not."""

from __future__ import annotations

from collections.abc import Sequence

from services.planner.model import And, Formula, Param
from services.planner.verify.context import Context
from services.planner.verify.reasons import show, why_false
from services.planner.verify.satisfy import satisfy
from services.planner.verify.semantics import Binding, State, conjuncts, holds, variables
from services.planner.verify.windows import Window, describe
from services.planner.verify.world import World


def condition_failure(
    ctx: Context,
    states: Sequence[State],
    where: str,
    conditions: Sequence[tuple[str, Formula]],
    binding: Binding,
    free: Sequence[Param],
    window: Window,
) -> str | None:
    """``None`` if some typed value of ``free`` makes every condition true at some state of
    ``window``; else why not (the first condition that cannot be met along with those before it).

    ``conditions`` are (kind, formula) pairs, the kind (``constraints``, ``precondition``) as messages
    name it.
    """
    combined: list[Formula] = []
    for kind, formula in conditions:
        combined.append(formula)
        goal = And(tuple(combined))
        if any(
            satisfy(ctx.world, goal, states[i], binding, free) is not None
            for i in reversed(window.states())  # latest first: the one point a total order allows
        ):
            continue
        # Constraints are (in)equalities: where they are checked does not matter, so it is not said.
        point = "" if kind == "constraints" else f" {describe(window, ctx.order)}"
        verb = "are" if kind == "constraints" else "is"
        state = states[window.states()[-1]]
        ground_reason = _ground_reason(ctx.world, formula, state, binding, {p.name for p in free})
        if ground_reason is None:
            names = ", ".join(p.name for p in free)
            needs = " and ".join(show(c, binding) for c in conjuncts(formula) if _mentions(c, free))
            return f"{where}: no value of {names} makes the {kind} true{point}: {needs}"
        return f"{where}: {kind} {verb} false{point}: {ground_reason}"
    return None


def _ground_reason(
    world: World, formula: Formula, state: State, binding: Binding, free: set[str]
) -> str | None:
    """Why a conjunct of ``formula`` that needs none of the ``free`` variables is false, if one is:
    such a conjunct is false whatever values the search tries, so it is the clearest reason."""
    for c in conjuncts(formula):
        if not free & variables(c) and not holds(world, c, state, binding):
            return why_false(world, c, state, binding)
    return None


def _mentions(formula: Formula, params: Sequence[Param]) -> bool:
    return not variables(formula).isdisjoint(p.name for p in params)

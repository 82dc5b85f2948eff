"""Replaying the primitive plan from ``:init``: each step's action, arguments and precondition, and
the goal in the final state.

A step whose precondition is false still has its effects applied, so that each later problem is
reported as itself and not as a consequence of an earlier one.
"""

from __future__ import annotations

from services.planner.plan import Step
from services.planner.verify.context import Context
from services.planner.verify.reasons import label, why_false
from services.planner.verify.semantics import State, apply, holds
from services.planner.verify.signatures import action_of


def execute(ctx: Context) -> list[State]:
    """The state before each step of the plan and, last, the final state (so step i sees state i)."""
    state: State = frozenset((a.predicate, *a.args) for a in ctx.problem.init)
    states = [state]
    for step in ctx.order:
        state = _run_step(ctx, step, state)
        states.append(state)
    return states


def _run_step(ctx: Context, step: Step, state: State) -> State:
    action = action_of(ctx, step)
    if action is None:
        return state  # nothing to apply: the state carries on unchanged
    binding = {p.name: a for p, a in zip(action.params, step.args, strict=True)}
    if not holds(ctx.world, action.precondition, state, binding):
        reason = why_false(ctx.world, action.precondition, state, binding)
        ctx.report(step.id, f"{label(step)}: precondition is false: {reason}")
    return apply(ctx.world, action.effect, state, binding)


def check_goal(ctx: Context, final: State) -> None:
    """Report the problem's goal, if it has one, when it is false in the ``final`` state."""
    goal = ctx.problem.goal
    if goal is not None and not holds(ctx.world, goal, final, {}):
        reason = why_false(ctx.world, goal, final, {})
        ctx.report(None, f"the goal is false at the end of the plan: {reason}")

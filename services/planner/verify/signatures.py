"""Checking a plan line against the declaration it names: that it exists and is of the right kind,
its number of arguments, and each argument's type."""

from __future__ import annotations

from collections.abc import Sequence

from services.planner.model import Action, Param, Task
from services.planner.plan import Decomposition, Step
from services.planner.verify.context import Context, Node, name_of
from services.planner.verify.reasons import count, label


def action_of(ctx: Context, step: Step) -> Action | None:
    """The action ``step`` runs, if it is one and the step gives it as many arguments as it takes."""
    wrong = "a compound task, not an action" if step.name in ctx.tasks else ""
    action = ctx.actions.get(step.name)
    return action if _fits(ctx, step, action, "action", wrong) else None


def task_of(ctx: Context, line: Decomposition) -> Task | None:
    """The compound task ``line`` refines, if it is one and the line gives it as many arguments as it takes."""
    wrong = "a primitive action, not a compound task" if line.task in ctx.actions else ""
    task = ctx.tasks.get(line.task)
    return task if _fits(ctx, line, task, "task", wrong) else None


def _fits(ctx: Context, node: Node, declared: Action | Task | None, noun: str, wrong: str) -> bool:
    """Whether ``node`` names ``declared`` with the right number of arguments; reports why not.

    ``wrong`` says what the name is instead when it names the other kind of declaration. A wrongly
    typed argument is reported but does not make the line unusable: the later checks still run.
    """
    name = name_of(node)
    if declared is None:
        what = f"'{name}' is {wrong}" if wrong else f"unknown {noun} {name!r}"
        ctx.report(node.id, f"{label(node)}: {what}")
        return False
    if len(node.args) != len(declared.params):
        takes = count(len(declared.params), "argument")
        ctx.report(node.id, f"{label(node)}: {declared.name} takes {takes}, got {len(node.args)}")
        return False
    _check_args(ctx, node, declared.params)
    return True


def _check_args(ctx: Context, node: Node, params: Sequence[Param]) -> None:
    world = ctx.world
    for i, (param, arg) in enumerate(zip(params, node.args, strict=True), 1):
        if arg not in world.types_of:
            ctx.report(node.id, f"{label(node)}: argument {i} '{arg}' is not an object or constant")
        elif not world.has_type(arg, param.type):
            ctx.report(
                node.id,
                f"{label(node)}: argument {i} '{arg}' is {world.describe(arg)}, "
                f"not {param.type} (parameter {param.name})",
            )

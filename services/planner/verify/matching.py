"""Fitting a line's children to a task network's subtasks: names, arguments (under one binding of the
variables) and ordering. Children may be listed in any order, so the assignment is searched for."""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from services.planner.model import Param, Subtask, TaskNetwork, is_var
from services.planner.verify.context import Context, name_of
from services.planner.verify.reasons import count, label, sub_name
from services.planner.verify.semantics import Binding
from services.planner.verify.world import World

# How many assignments of children to subtasks are tried per line before giving up (a method with
# many identical subtasks could otherwise blow up); far above what any IPC method needs.
MAX_ASSIGNMENTS = 2000


@dataclass
class Match:
    """One way a line fits a task network: subtask id → child id, and the variables' values."""

    children: dict[str, int]
    binding: Binding


def fit(
    ctx: Context,
    where: str,
    network: TaskNetwork,
    params: Sequence[Param],
    binding: Binding,
    children: Sequence[int],
) -> tuple[list[Match], str]:
    """The assignments of ``children`` to the network's subtasks that fit names, arguments and
    ordering; if there is none, also why not (empty if the reason is already reported)."""
    subtasks = network.subtasks
    if len(children) != len(subtasks):
        return [], f"{where}: expected {count(len(subtasks), 'subtask id')}, found {len(children)}"
    if any(c not in ctx.nodes for c in children):
        return [], ""  # an unknown id, already reported
    types = {p.name: p.type for p in params}
    fits = list(itertools.islice(_assign(ctx, subtasks, list(children), binding, types), MAX_ASSIGNMENTS))
    if not fits:
        return [], _positional_misfit(ctx, where, subtasks, children, binding, types)
    ordered = [m for m in fits if _order_violation(ctx, network, m) is None]
    if not ordered:
        return [], f"{where}: {_order_violation(ctx, network, fits[0])}"
    return ordered, ""


def unify(
    world: World, pattern: Sequence[str], values: Sequence[str], binding: Binding, types: dict[str, str]
) -> tuple[Binding | None, str]:
    """``binding`` extended so that ``pattern`` grounds to ``values``, or ``None`` and why not.

    ``types`` gives the variables' types; a variable it does not name takes any value.
    """
    if len(pattern) != len(values):
        return None, f"{count(len(pattern), 'argument')} expected, {len(values)} given"
    extended = dict(binding)
    for term, value in zip(pattern, values, strict=True):
        if not is_var(term):
            if term != value:
                return None, f"constant {term} expected, {value} given"
        elif term in extended:
            if extended[term] != value:
                return None, f"{term} would be both {extended[term]} and {value}"
        elif term in types and not world.has_type(value, types[term]):
            return None, f"{term} - {types[term]} cannot be {value} ({world.describe(value)})"
        else:
            extended[term] = value
    return extended, ""


def _assign(
    ctx: Context, subtasks: Sequence[Subtask], children: list[int], binding: Binding, types: dict[str, str]
) -> Iterator[Match]:
    """Every assignment of ``children`` to ``subtasks`` (one child each) whose names and arguments fit."""
    if not subtasks:
        yield Match({}, binding)
        return
    first, rest = subtasks[0], subtasks[1:]
    for i, child in enumerate(children):
        node = ctx.nodes[child]
        if name_of(node) != first.name:
            continue
        extended, _ = unify(ctx.world, first.args, node.args, binding, types)
        if extended is None:
            continue
        for m in _assign(ctx, rest, children[:i] + children[i + 1 :], extended, types):
            yield Match({first.id: child, **m.children}, m.binding)


def _positional_misfit(
    ctx: Context,
    where: str,
    subtasks: Sequence[Subtask],
    children: Sequence[int],
    binding: Binding,
    types: dict[str, str],
) -> str:
    """Why no assignment fits, told for the listed order: the first child that does not fit its
    subtask (the usual case, a total-order plan listing them in order), or a general reason."""
    for i, (subtask, child) in enumerate(zip(subtasks, children, strict=True)):
        node, name = ctx.nodes[child], f"subtask {sub_name(subtask.id, i)} {subtask}"
        if name_of(node) != subtask.name:
            return f"{where}: {label(node)} is not an instance of {name}"
        extended, reason = unify(ctx.world, subtask.args, node.args, binding, types)
        if extended is None:
            return f"{where}: {label(node)} does not fit {name}: {reason}"
        binding = extended
    return f"{where}: no assignment of the children to the subtasks fits their arguments"


def _order_violation(ctx: Context, network: TaskNetwork, match: Match) -> str | None:
    """The first ordering of ``network`` that the children's primitive actions break, in words."""
    names = {s.id: sub_name(s.id, i) for i, s in enumerate(network.subtasks)}
    for before, after in ctx.ordering(network):
        b = ctx.extent(match.children[before])
        a = ctx.extent(match.children[after])
        if b and a and b[1] > a[0]:
            late, early = ctx.order[b[1]].id, ctx.order[a[0]].id
            first, then = names[before], names[after]
            return (
                f"ordering {first} < {then} is violated: step {late} (under {first}) "
                f"comes after step {early} (under {then})"
            )
    return None

"""The tree's shape: which tasks are the initial ones, that every id is reached from the root exactly
once (no unknown, shared, cyclic or orphan ids), and an order of the lines with parents first."""

from __future__ import annotations

from collections.abc import Iterable

from services.planner.plan import Decomposition, Step
from services.planner.verify.context import Context
from services.planner.verify.reasons import label

# pandaPIparser wraps the initial task network in one task of this name, refined by this method.
TOP_TASK = "__top"
TOP_METHOD = "__top_method"


def initial_tasks(ctx: Context) -> tuple[int, ...]:
    """The initial tasks' ids: ``root``'s, or the children of a ``__top`` line it names."""
    root = ctx.plan.root
    if len(root) == 1:
        node = ctx.nodes.get(root[0])
        if isinstance(node, Decomposition) and node.task == TOP_TASK:
            if node.method != TOP_METHOD:
                ctx.report(node.id, f"{label(node)}: {TOP_TASK} must use method {TOP_METHOD}")
            return node.children
    return root


def check_reach(ctx: Context) -> None:
    """Report ids that no line has, lines reached more than once, and lines not reached at all."""
    parents: dict[int, list[int | None]] = {}  # None stands for the root line
    for ident in ctx.plan.root:
        parents.setdefault(ident, []).append(None)
    for d in ctx.plan.decompositions:
        for child in d.children:
            parents.setdefault(child, []).append(d.id)
    for ident, owners in parents.items():
        if ident not in ctx.nodes:
            owner = "root" if owners[0] is None else label(ctx.nodes[owners[0]])
            ctx.report(owners[0], f"{owner}: unknown id {ident}: no action or task line has this id")
        elif len(owners) > 1:
            named = ", ".join("root" if o is None else f"task {o}" for o in owners)
            ctx.report(ident, f"{label(ctx.nodes[ident])} is reached {len(owners)} times (from {named})")
    reached = _reachable(ctx, ctx.plan.root)
    for ident, node in ctx.nodes.items():
        if ident not in reached:
            kind = "orphan action" if isinstance(node, Step) else "orphan task"
            ctx.report(ident, f"{label(node)} is not reached from the root ({kind})")


def _reachable(ctx: Context, roots: Iterable[int]) -> set[int]:
    seen: set[int] = set()
    todo = [r for r in roots if r in ctx.nodes]
    while todo:
        ident = todo.pop()
        if ident in seen:
            continue
        seen.add(ident)
        node = ctx.nodes[ident]
        if isinstance(node, Decomposition):
            todo.extend(c for c in node.children if c in ctx.nodes)
    return seen


def top_down(ctx: Context, roots: tuple[int, ...]) -> list[Decomposition]:
    """Every decomposition line, parents before children (so each knows its window), then orphans;
    without the ``__top`` line whose children are ``roots`` (the root check covers it)."""
    order: list[Decomposition] = []
    seen: set[int] = set()
    queue = list(ctx.plan.root)
    while queue:
        ident = queue.pop(0)
        node = ctx.nodes.get(ident)
        if ident in seen or not isinstance(node, Decomposition):
            continue
        seen.add(ident)
        order.append(node)
        queue.extend(node.children)
    order += [d for d in ctx.plan.decompositions if d.id not in seen and ctx.nodes.get(d.id) is d]
    return [d for d in order if not (d.task == TOP_TASK and d.children == roots)]

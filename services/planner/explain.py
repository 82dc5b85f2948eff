"""Turn a finished search branch into a :class:`Plan` with its decomposition tree and the facts behind it.

The search records only cheap tuples; the msgspec structs are built here, once per plan. Ids follow the
IPC 2020 format: primitive steps are ``0..n-1`` in execution order, compound tasks follow in pre-order of
the tree as it is listed, so the same tree always gets the same ids however the search reached it. A
network's tasks (the root line's, each method's children) are listed in an order its ordering allows,
declaration order where it leaves a choice (:meth:`~services.planner.model.TaskNetwork.listing`), as the
IPC's verifier (pandaPIparser) matches them in the listed order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from services.planner.model import (
    Atom,
    Equal,
    Exists,
    Forall,
    Formula,
    Imply,
    Not,
    Or,
    is_var,
)
from services.planner.plan import Decomposition, Plan, Step
from services.planner.state import State
from services.planner.universe import Universe

if TYPE_CHECKING:  # only for annotations: program.py does not need this module
    from services.planner.program import CMethod, Program

# A search record of a decomposition: (task item, method, bindings, first child uid, facts or None).
DecRecord = tuple[Any, Any, tuple[str, ...], int, tuple[str, ...] | None]


def build_plan(steps: Sequence[Any], decs: Sequence[DecRecord], root: Sequence[int]) -> Plan:
    """The plan of a search branch: ``steps`` are applied action items, ``decs`` decomposition records,
    ``root`` the initial tasks' uids as the root line lists them."""
    ids = {item[3]: i for i, item in enumerate(steps)}
    out_steps = tuple([Step(i, item[1].name, item[2]) for i, item in enumerate(steps)])
    # Late-binding records ``(None, (first child uid, method), bindings)`` complete a decomposition's
    # bindings (a method without subtasks shares its first child uid with the next decomposition).
    late = {d[1]: d[2] for d in decs if d[0] is None}
    by_uid = {d[0][3]: d for d in decs if d[0] is not None}
    order: list[DecRecord] = []
    next_id = len(out_steps)
    todo = list(reversed(root))
    while todo:
        uid = todo.pop()
        record = by_uid.get(uid)
        if record is None:
            continue  # a primitive step (already numbered)
        ids[uid] = next_id
        next_id += 1
        order.append(record)
        first = record[3]
        todo.extend([first + k for k in reversed(_listing(record[1]))])
    decompositions = tuple([_decomposition(d, ids, late) for d in order])
    return Plan(out_steps, tuple([ids[u] for u in root]), decompositions)


def _decomposition(
    record: DecRecord, ids: dict[int, int], late: dict[tuple, tuple[str, ...]]
) -> Decomposition:
    item, method, bindings, first, facts = record
    bindings = late.get((first, method), bindings)
    if facts is None:
        facts = bound_facts(method.facts, bindings)
    children = tuple([ids[first + k] for k in _listing(method)])
    return Decomposition(
        ids[item[3]],
        item[1].name,
        item[2],
        method.name,
        children,
        dict(zip(method.params, bindings, strict=True)),
        facts,
    )


def _listing(method: CMethod) -> tuple[int, ...]:
    """The offsets of ``method``'s children (declaration positions) in the order a plan lists them."""
    listing = method.listing
    if listing is None:
        listing = method.listing = method.method.network.listing()
    return listing


def bound_facts(templates: Sequence[tuple[str, tuple]], values: Sequence[str]) -> tuple[str, ...]:
    """The positive atoms of a literal-only precondition under the binding that satisfied it (each of
    them held, so they follow from the binding alone), as the trace writes them: ``(level l3)``."""
    return tuple(
        [
            "(" + " ".join([pred, *[values[t] if t.__class__ is int else t[0] for t in args]]) + ")"
            for pred, args in templates
        ]
    )


def satisfied_facts(f: Formula, env: dict[str, str], state: State, universe: Universe) -> list[Atom] | None:
    """The positive atoms that make ``f`` true now under ``env`` (``None`` if it is false): for an
    ``or`` the first true branch, for ``exists`` the first witness, for ``forall`` every instance."""
    if isinstance(f, Atom):
        args = tuple(env.get(a, a) if is_var(a) else a for a in f.args)
        rel = state.relations.get(f.predicate)
        return [Atom(f.predicate, args)] if rel is not None and args in rel.facts else None
    if isinstance(f, Equal):
        return [] if env.get(f.left, f.left) == env.get(f.right, f.right) else None
    if isinstance(f, Not):
        return None if satisfied_facts(f.arg, env, state, universe) is not None else []
    if isinstance(f, Or):
        for a in f.args:
            found = satisfied_facts(a, env, state, universe)
            if found is not None:
                return found
        return None
    if isinstance(f, Imply):
        cond = satisfied_facts(f.condition, env, state, universe)
        if cond is None:
            return []
        rest = satisfied_facts(f.consequence, env, state, universe)
        return None if rest is None else cond + rest
    if isinstance(f, Exists | Forall):
        return _quantified(f, env, state, universe)
    out: list[Atom] = []
    for a in f.args:  # an And
        found = satisfied_facts(a, env, state, universe)
        if found is None:
            return None
        out.extend(found)
    return out


def _quantified(
    f: Exists | Forall, env: dict[str, str], state: State, universe: Universe
) -> list[Atom] | None:
    combos: list[dict[str, str]] = [dict(env)]
    for p in f.params:
        combos = [{**c, p.name: o} for c in combos for o in universe.objects(p.type)]
    out: list[Atom] = []
    for c in combos:
        found = satisfied_facts(f.body, c, state, universe)
        if isinstance(f, Exists) and found is not None:
            return found
        if isinstance(f, Forall):
            if found is None:
                return None
            out.extend(found)
    return out if isinstance(f, Forall) else None


def facts_now(prog: Program) -> Callable[[CMethod, tuple[str, ...]], tuple[str, ...]]:
    """For methods whose preconditions have or/imply/quantifiers: the facts that satisfy them now."""

    def facts(method: CMethod, b: tuple[str, ...]) -> tuple[str, ...]:
        env = dict(zip(method.params, b, strict=True))
        found = satisfied_facts(method.method.precondition, env, prog.state, prog.universe) or []
        return tuple(dict.fromkeys(map(str, found)))

    return facts

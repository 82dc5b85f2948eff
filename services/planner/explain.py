"""Turn a finished search branch into a :class:`Plan` with its decomposition tree and the facts behind it.

The search records only cheap tuples; the msgspec structs are built here, once per plan. Ids follow the
IPC 2020 format: primitive steps are ``0..n-1`` in execution order, compound tasks follow in pre-order of
the tree (root tasks in network order, then each method's subtasks in the method's order), so the same
tree always gets the same ids however the search reached it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from services.planner.compile import conjuncts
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

# A search record of a decomposition: (task item, method, bindings, first child uid, facts or None).
DecRecord = tuple[Any, Any, tuple[str, ...], int, tuple[Atom, ...] | None]


def build_plan(steps: Sequence[Any], decs: Sequence[DecRecord], root: Sequence[int]) -> Plan:
    """The plan of a search branch: ``steps`` are applied action items, ``decs`` decomposition records."""
    ids: dict[int, int] = {}
    out_steps = []
    for i, item in enumerate(steps):
        ids[item[3]] = i
        out_steps.append(Step(i, item[1].name, item[2]))
    by_uid = {d[0][3]: d for d in decs}
    order: list[DecRecord] = []
    todo = list(reversed(root))
    while todo:
        uid = todo.pop()
        record = by_uid.get(uid)
        if record is None:
            continue  # a primitive step (already numbered)
        ids[uid] = len(out_steps) + len(order)
        order.append(record)
        first, size = record[3], record[1].size
        todo.extend(reversed(range(first, first + size)))
    return Plan(
        steps=tuple(out_steps),
        root=tuple(ids[u] for u in root),
        decompositions=tuple(_decomposition(d, ids) for d in order),
    )


def _decomposition(record: DecRecord, ids: dict[int, int]) -> Decomposition:
    item, method, bindings, first, facts = record
    return Decomposition(
        id=ids[item[3]],
        task=item[1].name,
        args=item[2],
        method=method.name,
        children=tuple(ids[u] for u in range(first, first + method.size)),
        bindings=dict(zip(method.params, bindings, strict=True)),
        facts=facts
        if facts is not None
        else conjunctive_facts(method.method.precondition, method.params, bindings),
    )


def conjunctive_facts(pre: Formula, params: Sequence[str], values: Sequence[str]) -> tuple[Atom, ...]:
    """The positive atoms of a precondition made only of literals: under a binding that satisfied it,
    each of them held, so they follow from the binding alone."""
    env = dict(zip(params, values, strict=True))
    atoms = (lit.formula for lit in conjuncts(pre) if lit.kind == "pos")
    return tuple(dict.fromkeys(Atom(a.predicate, tuple(env.get(t, t) for t in a.args)) for a in atoms))  # type: ignore[union-attr]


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

"""Precondition pull-up: conditions a method's subtasks will demand that can already be checked when
the method is chosen, so bad bindings fail at once instead of deep below it.

Every compound task gets a *start condition*: literals over its parameters that hold at the start of
any decomposition of it (those common to all its methods). They are found as a fixpoint from nothing,
so each step only ever adds literals that are truly necessary. A method then takes on, from each
subtask (an action's precondition, or a compound task's start condition):

- literals over *rigid* predicates (no action changes them) and equalities, whatever the order;
- in agenda search of a total-order method, the literals of its leading subtasks, as long as nothing
  run before that subtask (by the method's earlier subtasks, or any action they might reach) can make
  the literal true when it is false now.

What it cannot take on, it keeps as *preferences*: positive atoms whose bindings are tried first.
None of this changes which plans exist; it only changes how soon the search finds them.

It also works out what each task may delete anywhere below it (``may_delete``), which lets the search
try last the alternatives that would undo goal facts already true (``choice.py``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from services.planner.compile import Lit, conjuncts, free_vars
from services.planner.model import (
    And,
    AndEffect,
    Atom,
    Domain,
    Effect,
    Equal,
    Exists,
    Forall,
    ForallEffect,
    Formula,
    Imply,
    Literal,
    Method,
    Not,
    Or,
    Param,
    Subtask,
    When,
    is_var,
)

# A literal over a task's parameters: (kind, predicate, args); an int arg is a parameter index, a str
# a constant. Equalities have predicate "".
Template = tuple[str, str, tuple[int | str, ...]]
_KINDS = ("pos", "neg", "eq", "neq")
_MAX_ROUNDS = 64


class Hoister:
    """Start conditions of every task of a domain, and what each method can take on from its subtasks."""

    def __init__(self, domain: Domain, total_order: bool) -> None:
        self.actions = {a.name: a for a in domain.actions}
        self.methods: dict[str, list[Method]] = {}
        for m in domain.methods:
            self.methods.setdefault(m.task, []).append(m)
        self.total_order = total_order
        self.changed: set[str] = set()
        for a in domain.actions:
            adds, dels = effect_predicates(a.effect)
            self.changed |= adds | dels
        # By (action, arguments): a value key, so a subtask freed and another allocated at its address
        # (an initial network's, planned and dropped) can never be given the wrong demands.
        self._action_demands: dict[tuple[str, tuple[str, ...]], list[Lit]] = {}
        self.reach = self._reach()
        self._may_delete_found: dict[str, frozenset[DeleteTemplate]] | None = None
        self.start: dict[str, frozenset[Template]] = {t: frozenset() for t in self.methods}
        self._fixpoint()

    # -- public --
    def conditions(self, m: Method, start: int = 0) -> tuple[list[Lit], list[Atom]]:
        """(literals that can be checked at once, positive atoms to prefer when binding) when the
        search is about to run the method's subtasks from position ``start`` of its order on."""
        order = m.network.linear() if self.total_order else None
        hard: list[Lit] = []
        soft: list[Atom] = []
        added: set[str] = set()
        deleted: set[str] = set()
        fresh = itertools.count()
        for k, sub in enumerate(order if order is not None else m.network.subtasks):
            leading = order is not None and k >= start
            for lit in self._demands(sub, fresh):
                if self._implied(lit, leading, added, deleted):
                    hard.append(lit)
                elif lit.kind == "pos" and k >= start:
                    soft.append(lit.formula)  # type: ignore[arg-type]
            if k >= start:
                adds, dels = self._effects(sub)
                added |= adds
                deleted |= dels
        return hard, soft

    # -- the start-condition fixpoint --
    def _fixpoint(self) -> None:
        for _ in range(_MAX_ROUNDS):
            changed = False
            for task, methods in self.methods.items():
                found = [self._templates(m) for m in methods]
                new = frozenset.intersection(*found) if found else frozenset()
                if new != self.start[task]:
                    self.start[task] = new
                    changed = True
            if not changed:
                return

    def _templates(self, m: Method) -> frozenset[Template]:
        """What ``m`` needs at its start, as literals over its task's parameters."""
        slot: dict[str, int] = {}
        for i, t in enumerate(m.task_args):
            if is_var(t):
                slot.setdefault(t, i)
        own = [
            lit for lit in conjuncts(m.precondition) + conjuncts(m.network.constraints) if lit.kind in _KINDS
        ]
        out = set()
        for lit in own + self.conditions(m)[0]:
            if lit.vars <= slot.keys():
                out.add(_template(lit, slot))
        return frozenset(out)

    # -- pieces --
    def _demands(self, sub: Subtask, fresh: itertools.count) -> list[Lit]:
        action = self.actions.get(sub.name)
        if action is not None:
            # An action's demands never change while the fixpoint runs: work them out once per subtask.
            key = (sub.name, sub.args)
            found = self._action_demands.get(key)
            if found is None:
                found = []
                if len(action.params) == len(sub.args):
                    mapping = {p.name: t for p, t in zip(action.params, sub.args, strict=True)}
                    found = conjuncts(substitute(action.precondition, mapping, fresh))
                self._action_demands[key] = found
            return found
        if sub.name in self.start and all(len(m.task_args) == len(sub.args) for m in self.methods[sub.name]):
            return [_instance(t, sub.args) for t in sorted(self.start[sub.name], key=repr)]
        return []

    def _effects(self, sub: Subtask) -> tuple[set[str], set[str]]:
        action = self.actions.get(sub.name)
        if action is not None:
            return effect_predicates(action.effect)
        return self.reach.get(sub.name, (set(), set()))

    def _implied(self, lit: Lit, leading: bool, added: set[str], deleted: set[str]) -> bool:
        if lit.kind in ("eq", "neq"):
            return True
        if lit.kind not in ("pos", "neg"):
            return False
        pred = lit.formula.predicate  # type: ignore[union-attr]
        if pred not in self.changed:
            return True
        # A positive literal true later but false now needs an add before it; a negative one, a delete.
        return leading and pred not in (added if lit.kind == "pos" else deleted)

    @property
    def may_delete(self) -> dict[str, frozenset[DeleteTemplate]]:
        """For every task, what any action below it may delete, over the task's parameters. Worked out
        on first use: only a search with a goal needs it, and on a large domain it is a costly fixpoint
        (4 s of Freecell's 10)."""
        if self._may_delete_found is None:
            self._may_delete_found = self._may_delete()
        return self._may_delete_found

    def subtask_deletes(
        self, sub: Subtask, table: dict[str, frozenset[DeleteTemplate]] | None = None
    ) -> list[tuple[str, tuple[str | None, ...]]]:
        """What running ``sub`` may delete, over the terms of its method (None: any value), with
        ``table`` for the tasks' ``may_delete`` (while it is being worked out)."""
        action = self.actions.get(sub.name)
        if action is not None:
            if len(action.params) != len(sub.args):
                return []
            mapping: dict[str, str] = {p.name: t for p, t in zip(action.params, sub.args, strict=True)}
            return [
                (a.predicate, tuple(mapping.get(t) if is_var(t) else t for t in a.args))
                for a in _all_deletes(action.effect)
            ]
        out = []
        for pred, args in (self.may_delete if table is None else table).get(sub.name, ()):
            if all(not isinstance(t, int) or t < len(sub.args) for t in args):
                out.append((pred, tuple(sub.args[t] if isinstance(t, int) else t for t in args)))
        return out

    def _may_delete(self) -> dict[str, frozenset[DeleteTemplate]]:
        """For every task, what any action below it may delete, over the task's parameters."""
        table: dict[str, frozenset[DeleteTemplate]] = {t: frozenset() for t in self.methods}
        for _ in range(_MAX_ROUNDS):
            grew = False
            for task, methods in self.methods.items():
                found = set(table[task])
                for m in methods:
                    slot: dict[str, int] = {}
                    for i, t in enumerate(m.task_args):
                        if is_var(t):
                            slot.setdefault(t, i)
                    for sub in m.network.subtasks:
                        for pred, terms in self.subtask_deletes(sub, table):
                            found.add((pred, tuple(_over_task(t, slot) for t in terms)))
                if len(found) != len(table[task]):
                    table[task] = frozenset(found)
                    grew = True
            if not grew:
                break
        return table

    def _reach(self) -> dict[str, tuple[set[str], set[str]]]:
        """For every task, the predicates any action below it may add and may delete."""
        reach: dict[str, tuple[set[str], set[str]]] = {t: (set(), set()) for t in self.methods}
        for _ in range(len(reach) + 1):
            grew = False
            for task, methods in self.methods.items():
                adds, dels = reach[task]
                before = len(adds) + len(dels)
                for m in methods:
                    for sub in m.network.subtasks:
                        a, d = self._effects_of(sub.name, reach)
                        adds |= a
                        dels |= d
                grew |= len(adds) + len(dels) != before
            if not grew:
                break
        return reach

    def _effects_of(
        self, name: str, reach: dict[str, tuple[set[str], set[str]]]
    ) -> tuple[set[str], set[str]]:
        action = self.actions.get(name)
        if action is not None:
            return effect_predicates(action.effect)
        return reach.get(name, (set(), set()))


# An atom some action below a task may delete: (predicate, args) where an int arg is a task parameter
# index, a str a constant and None a value bound below the task (any value).
DeleteTemplate = tuple[str, tuple[int | str | None, ...]]


def _all_deletes(eff: Effect) -> list[Atom]:
    """Every atom an effect may delete (conditional ones included)."""
    if isinstance(eff, Literal):
        return [] if eff.positive else [eff.atom]
    if isinstance(eff, AndEffect):
        return [a for e in eff.args for a in _all_deletes(e)]
    if isinstance(eff, When | ForallEffect):
        return _all_deletes(eff.body)
    return []


def _template(lit: Lit, slot: dict[str, int]) -> Template:
    f = lit.formula
    if isinstance(f, Equal):
        return (lit.kind, "", tuple(slot[t] if is_var(t) else t for t in (f.left, f.right)))
    assert isinstance(f, Atom)
    return (lit.kind, f.predicate, tuple(slot[t] if is_var(t) else t for t in f.args))


def _over_task(term: str | None, slot: dict[str, int]) -> int | str | None:
    if term is None:
        return None
    if is_var(term):
        return slot.get(term)
    return term


def _instance(template: Template, args: Sequence[str]) -> Lit:
    kind, pred, targs = template
    terms = tuple(args[t] if isinstance(t, int) else t for t in targs)
    f = Equal(terms[0], terms[1]) if kind in ("eq", "neq") else Atom(pred, terms)
    return Lit(kind, f, free_vars(f))


def effect_predicates(eff: Effect) -> tuple[set[str], set[str]]:
    """The predicates an effect may add and may delete (conditions and quantifiers ignored)."""
    adds: set[str] = set()
    dels: set[str] = set()
    todo = [eff]
    while todo:
        e = todo.pop()
        if isinstance(e, Literal):
            (adds if e.positive else dels).add(e.atom.predicate)
        elif isinstance(e, AndEffect):
            todo.extend(e.args)
        elif isinstance(e, When | ForallEffect):
            todo.append(e.body)
    return adds, dels


def substitute(f: Formula, mapping: dict[str, str], fresh: itertools.count) -> Formula:
    """``f`` with free variables replaced by ``mapping``; quantified variables are renamed apart so a
    replacement can never be captured."""
    if isinstance(f, Atom):
        return Atom(f.predicate, tuple(mapping.get(a, a) for a in f.args), f.pos)
    if isinstance(f, Equal):
        return Equal(mapping.get(f.left, f.left), mapping.get(f.right, f.right), f.pos)
    if isinstance(f, Not):
        return Not(substitute(f.arg, mapping, fresh), f.pos)
    if isinstance(f, And | Or):
        return type(f)(tuple(substitute(a, mapping, fresh) for a in f.args), f.pos)
    if isinstance(f, Imply):
        return Imply(
            substitute(f.condition, mapping, fresh), substitute(f.consequence, mapping, fresh), f.pos
        )
    if isinstance(f, Exists | Forall):
        renamed = {p.name: f"?_q{next(fresh)}" for p in f.params}
        params = tuple(Param(renamed[p.name], p.type, p.pos) for p in f.params)
        return type(f)(params, substitute(f.body, {**mapping, **renamed}, fresh), f.pos)
    raise TypeError(f"not a formula: {f!r}")

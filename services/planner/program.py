"""A domain compiled for search: every action an applier, every method a binding generator and an
expander that pushes its subtasks, all generated once per (domain, objects).

Method preconditions are strengthened with conditions that any successful decomposition must meet
anyway, so bad bindings die at the method instead of deep below it (this never changes which plans
exist, only how fast they are found):

- literals over *rigid* predicates (no action changes them) and equalities in the preconditions of the
  method's primitive subtasks always hold or fail the same way, so they join the method's precondition;
- in total-order search, the leading primitive subtasks run right after the method is chosen, so their
  precondition literals join too, as long as no earlier leading subtask can change that literal's
  predicate in the direction that would make it true.

Variables the (strengthened) precondition leaves unbound are enumerated over their type's objects,
trying first the values that make the remaining subtasks' positive precondition atoms true now.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

from services.planner.compile import CodeGen, Lit, conjuncts
from services.planner.errors import Diagnostic, HddlError
from services.planner.model import (
    Action,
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
from services.planner.state import State
from services.planner.universe import Universe

PRIMITIVE = 0
COMPOUND = 1


class CAction:
    """A compiled action: ``apply(args) -> bool`` checks the precondition and applies the effect."""

    __slots__ = ("name", "action", "apply", "arity")

    def __init__(self, action: Action) -> None:
        self.name = action.name
        self.action = action
        self.arity = len(action.params)
        self.apply: Any = None


class CMethod:
    """A compiled method: ``match(task_args)`` yields bindings (a tuple per ``params`` order),
    ``expand(b, rest, uid, ctx)`` pushes the subtasks on a total-order agenda, ``subtasks(b, uid, ctx)``
    returns them for a partial-order network; ``preds``/``sinks`` are the network's order by index."""

    __slots__ = (
        "name",
        "method",
        "index",
        "params",
        "size",
        "match",
        "expand",
        "subtasks",
        "preds",
        "sinks",
        "complex",
    )

    def __init__(self, method: Method, index: int) -> None:
        self.name = method.name
        self.method = method
        self.index = index
        self.params = tuple(p.name for p in method.params)
        self.size = len(method.network.subtasks)
        self.match: Any = None
        self.expand: Any = None  # only for a total-order network compiled for total-order search
        self.subtasks: Any = None
        self.preds: tuple[frozenset[int], ...] = ()
        self.sinks: tuple[int, ...] = ()
        self.complex = False  # its precondition has parts whose matched facts depend on the state


class CTask:
    """A compound task and its methods, in file order."""

    __slots__ = ("name", "methods", "recursive")

    def __init__(self, name: str) -> None:
        self.name = name
        self.methods: list[CMethod] = []
        self.recursive = False  # whether it can occur below itself (only then can it cycle)


class Program:
    """Everything the search runs for one domain and one set of objects."""

    def __init__(self, domain: Domain, objects: Sequence[Param], total_order: bool) -> None:
        self.domain = domain
        self.state = State()
        self.universe = Universe(domain.types, (*domain.constants, *objects))
        self.gen = CodeGen(self.state, self.universe)
        self.total_order = total_order
        self.actions = {a.name: CAction(a) for a in domain.actions}
        self.tasks: dict[str, CTask] = {t.name: CTask(t.name) for t in domain.tasks}
        for m in domain.methods:
            self.tasks.setdefault(m.task, CTask(m.task))
        self.changed = _changed_predicates(domain.actions)
        self._declare_relations()
        for a in self.actions.values():
            a.apply = self.gen.applier(a.action)  # a generated function's name until _bind_all
        for i, m in enumerate(domain.methods):
            self.tasks[m.task].methods.append(self._method(m, i))
        _mark_recursive(self.tasks)
        self._bind_all()

    # -- building --
    def _declare_relations(self) -> None:
        for p in self.domain.predicates:
            self.state.relation(p.name)

    def _bind_all(self) -> None:
        """Replace the generated functions' names by the functions, now that they are all built."""
        ns = self.gen.build()
        for a in self.actions.values():
            a.apply = ns[a.apply]
        for t in self.tasks.values():
            for m in t.methods:
                m.match = ns[m.match]
                m.subtasks = ns[m.subtasks]
                m.expand = ns[m.expand] if m.expand is not None else None

    def ref(self, sub: Subtask) -> tuple[int, CAction | CTask]:
        """What a subtask names: an action or a compound task (an unknown name is an error)."""
        if sub.name in self.actions:
            action = self.actions[sub.name]
            if action.arity != len(sub.args):
                raise HddlError(
                    Diagnostic(f"'{sub.name}' takes {action.arity} arguments, given {len(sub.args)}", sub.pos)
                )
            return PRIMITIVE, action
        if sub.name in self.tasks:
            return COMPOUND, self.tasks[sub.name]
        raise HddlError(Diagnostic(f"unknown task '{sub.name}'", sub.pos))

    def _method(self, m: Method, index: int) -> CMethod:
        cm = CMethod(m, index)
        if len(m.task_args) != len(_task_params(self.domain, m.task, m.task_args)):
            raise HddlError(Diagnostic(f"method '{m.name}' has the wrong number of task arguments", m.pos))
        order = m.network.linear() if self.total_order else None
        hard, soft = self._strengthen(m, order)
        lits = conjuncts(m.precondition) + conjuncts(m.network.constraints)
        cm.complex = any(lit.kind == "test" for lit in conjuncts(m.precondition))
        cm.match = self.gen.matcher(m.name, m.task_args, m.params, _dedupe(lits + hard), soft)
        refs = [self.ref(s) for s in m.network.subtasks]
        cm.subtasks = self._subtasks_fn(m, refs)
        if order is not None:
            cm.expand = self._expand_fn(m, refs, order)
        ids = {s.id: i for i, s in enumerate(m.network.subtasks)}
        preds = m.network.predecessors()
        cm.preds = tuple(frozenset(ids[p] for p in preds[s.id] if p in ids) for s in m.network.subtasks)
        has_succ = {i for ps in cm.preds for i in ps}
        cm.sinks = tuple(i for i in range(cm.size) if i not in has_succ)
        return cm

    def _strengthen(self, m: Method, order: tuple[Subtask, ...] | None) -> tuple[list[Lit], list[Atom]]:
        """Conditions implied by the method's primitive subtasks (see the module docstring), and the
        positive atoms of the rest as preferences."""
        hard: list[Lit] = []
        soft: list[Atom] = []
        leading = order is not None
        added: set[str] = set()
        deleted: set[str] = set()
        fresh = itertools.count()
        for sub in order if order is not None else m.network.subtasks:
            action = self.actions.get(sub.name)
            if action is None or len(sub.args) != action.arity:
                leading = False
                continue
            mapping = {p.name: t for p, t in zip(action.action.params, sub.args, strict=True)}
            pre = substitute(action.action.precondition, mapping, fresh)
            for lit in conjuncts(pre):
                if self._implied(lit, leading, added, deleted):
                    hard.append(lit)
                elif lit.kind == "pos":
                    soft.append(lit.formula)  # type: ignore[arg-type]
            eff_add, eff_del = _effect_predicates(action.action.effect)
            added |= eff_add
            deleted |= eff_del
        return hard, soft

    def _implied(self, lit: Lit, leading: bool, added: set[str], deleted: set[str]) -> bool:
        if lit.kind in ("eq", "neq"):
            return True
        if lit.kind not in ("pos", "neg"):
            return False
        pred = lit.formula.predicate  # type: ignore[union-attr]
        if pred not in self.changed:
            return True
        # A positive literal true later but false now needs an earlier add; a negative one, a delete.
        return leading and pred not in (added if lit.kind == "pos" else deleted)

    def _item(self, kind: int, ref: CAction | CTask, sub: Subtask, params: Sequence[str], uid: str) -> str:
        gen = self.gen
        name = gen.value(("REF", id(ref)), "T", lambda: ref)
        slots = {p: f"b[{i}]" for i, p in enumerate(params)}
        args = [slots[a] if is_var(a) else repr(a) for a in sub.args]
        for a in sub.args:
            if is_var(a) and a not in slots:
                raise HddlError(
                    Diagnostic(f"variable {a} of subtask '{sub.name}' is not a parameter", sub.pos)
                )
        tup = "(" + ", ".join(args) + ("," if len(args) == 1 else "") + ")"
        return f"({kind}, {name}, {tup}, {uid}, ctx)"

    def _expand_fn(
        self, m: Method, refs: list[tuple[int, CAction | CTask]], order: tuple[Subtask, ...]
    ) -> str:
        name = self.gen.fresh(f"_exp_{''.join(c if c.isalnum() else '_' for c in m.name)[:30]}_")
        position = {s.id: i for i, s in enumerate(m.network.subtasks)}
        params = [p.name for p in m.params]
        expr = "rest"
        for sub in reversed(order):
            i = position[sub.id]
            kind, ref = refs[i]
            expr = f"({self._item(kind, ref, sub, params, f'uid + {i}')}, {expr})"
        self.gen.define(f"def {name}(b, rest, uid, ctx):\n    return {expr}")
        return name

    def _subtasks_fn(self, m: Method, refs: list[tuple[int, CAction | CTask]]) -> str:
        name = self.gen.fresh(f"_sub_{''.join(c if c.isalnum() else '_' for c in m.name)[:30]}_")
        params = [p.name for p in m.params]
        items = [
            self._item(k, r, s, params, f"uid + {i}")
            for i, (s, (k, r)) in enumerate(zip(m.network.subtasks, refs, strict=True))
        ]
        self.gen.define(
            f"def {name}(b, uid, ctx):\n    return ({', '.join(items)}{',' if len(items) == 1 else ''})"
        )
        return name

    # -- used per call --
    def test(self, label: str, formula: Formula, params: Sequence[Param] = ()) -> object:
        """A compiled ``() -> bool`` for a goal or similar formula."""
        name = self.gen.test(label, formula, params)
        return self.gen.build()[name]

    def matcher(self, label: str, params: Sequence[Param], formula: Formula) -> object:
        """A compiled binding generator for ``formula`` over ``params`` (no inputs)."""
        name = self.gen.matcher(label, (), params, conjuncts(formula))
        return self.gen.build()[name]


def _mark_recursive(tasks: dict[str, CTask]) -> None:
    below = {
        t.name: {s.name for m in t.methods for s in m.method.network.subtasks if s.name in tasks}
        for t in tasks.values()
    }
    for t in tasks.values():
        seen: set[str] = set()
        todo = list(below[t.name])
        while todo and t.name not in seen:
            n = todo.pop()
            if n not in seen:
                seen.add(n)
                todo.extend(below[n])
        t.recursive = t.name in seen


def _task_params(domain: Domain, task: str, args: Sequence[str]) -> Sequence[str]:
    for t in domain.tasks:
        if t.name == task:
            return [p.name for p in t.params]
    return args  # an undeclared task: its methods define its arity


def _dedupe(lits: list[Lit]) -> list[Lit]:
    seen: set[tuple] = set()
    out: list[Lit] = []
    for lit in lits:
        f = lit.formula
        key = (lit.kind, f.predicate, f.args) if isinstance(f, Atom) else (lit.kind, id(f))
        if key not in seen:
            seen.add(key)
            out.append(lit)
    return out


def _changed_predicates(actions: Sequence[Action]) -> set[str]:
    changed: set[str] = set()
    for a in actions:
        adds, dels = _effect_predicates(a.effect)
        changed |= adds | dels
    return changed


def _effect_predicates(eff: Effect) -> tuple[set[str], set[str]]:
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

"""Semantic checks on a parsed model: every problem found at once, each named by file, line and column.

Checks: undeclared types, predicates, constants/objects, tasks and actions; arity mismatches; variables
used but not bound; subtask ids unknown to an ordering; cyclic orderings and type hierarchies;
duplicate names. A model that passes can be planned on without further checks.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from services.planner.errors import Diagnostic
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
    Not,
    Or,
    Param,
    Pos,
    Problem,
    TaskNetwork,
    When,
    is_var,
)


def type_names(type_: str) -> tuple[str, ...]:
    """The declared types a parameter's type stands for (``(either a b)`` stands for two)."""
    if type_.startswith("(either "):
        return tuple(type_[8:-1].split())
    return (type_,)


def formula_atoms(
    formula: Formula, bound: frozenset[str] = frozenset()
) -> Iterator[tuple[Atom | Equal, frozenset[str]]]:
    """Every atom and equality in a formula, with the variables quantifiers bind around it."""
    if isinstance(formula, (Atom, Equal)):
        yield formula, bound
    elif isinstance(formula, Not):
        yield from formula_atoms(formula.arg, bound)
    elif isinstance(formula, (And, Or)):
        for arg in formula.args:
            yield from formula_atoms(arg, bound)
    elif isinstance(formula, Imply):
        yield from formula_atoms(formula.condition, bound)
        yield from formula_atoms(formula.consequence, bound)
    elif isinstance(formula, (Exists, Forall)):
        yield from formula_atoms(formula.body, bound | {p.name for p in formula.params})


def effect_atoms(
    effect: Effect, bound: frozenset[str] = frozenset()
) -> Iterator[tuple[Atom | Equal, frozenset[str]]]:
    """Every atom in an effect, its conditions included, with quantifier-bound variables."""
    if isinstance(effect, Literal):
        yield effect.atom, bound
    elif isinstance(effect, AndEffect):
        for arg in effect.args:
            yield from effect_atoms(arg, bound)
    elif isinstance(effect, ForallEffect):
        yield from effect_atoms(effect.body, bound | {p.name for p in effect.params})
    elif isinstance(effect, When):
        yield from formula_atoms(effect.condition, bound)
        yield from effect_atoms(effect.body, bound)


def quantified_params(formula: Formula | Effect) -> Iterator[Param]:
    """Parameters introduced by quantifiers (their types must be declared too)."""
    if isinstance(formula, (Exists, Forall, ForallEffect)):
        yield from formula.params
        yield from quantified_params(formula.body)
    elif isinstance(formula, (And, Or, AndEffect)):
        for arg in formula.args:
            yield from quantified_params(arg)
    elif isinstance(formula, Not):
        yield from quantified_params(formula.arg)
    elif isinstance(formula, Imply):
        yield from quantified_params(formula.condition)
        yield from quantified_params(formula.consequence)
    elif isinstance(formula, When):
        yield from quantified_params(formula.condition)
        yield from quantified_params(formula.body)


class _Checker:
    def __init__(self, domain: Domain, problem: Problem | None) -> None:
        self.domain = domain
        self.problem = problem
        self.found: list[Diagnostic] = []
        # A parent named in `:types` declares itself (as a subtype of object), as IPC domains assume.
        self.types = (
            {"object"} | {t.name for t in domain.types} | {p for t in domain.types for p in t.parents}
        )
        # With duplicates, the first declaration is the one the others are checked against.
        self.predicates = _arities(domain.predicates)
        self.tasks = _arities(domain.tasks)
        self.actions = _arities(domain.actions)
        self.constants = {c.name for c in domain.constants}
        self.objects = self.constants | ({o.name for o in problem.objects} if problem else set())

    def error(self, message: str, pos: Pos) -> None:
        self.found.append(Diagnostic(message, pos))

    # ---- names and types -------------------------------------------------------------------------
    def unique(self, kind: str, items: Iterable, where: str = "") -> None:
        seen: dict[str, Pos] = {}
        for item in items:
            if item.name in seen:
                self.error(f"duplicate {kind} '{item.name}'{where} (first at {seen[item.name]})", item.pos)
            else:
                seen[item.name] = item.pos

    def check_type(self, type_: str, pos: Pos, what: str) -> None:
        for name in type_names(type_):
            if name not in self.types:
                self.error(f"undeclared type '{name}' in {what}", pos)

    def check_params(self, params: Iterable[Param], what: str) -> None:
        params = tuple(params)
        self.unique("parameter", params, f" in {what}")
        for p in params:
            self.check_type(p.type, p.pos, what)

    def check_type_hierarchy(self) -> None:
        parents = {t.name: t.parents for t in self.domain.types}
        for t in self.domain.types:
            seen, todo = set(), list(t.parents)
            while todo:
                cur = todo.pop()
                if cur == t.name:
                    self.error(f"type '{t.name}' is its own ancestor", t.pos)
                    break
                if cur not in seen:
                    seen.add(cur)
                    todo.extend(parents.get(cur, ()))

    # ---- formulas --------------------------------------------------------------------------------
    def check_term(
        self, term: str, bound: frozenset[str] | set[str], pos: Pos, what: str, names: set[str]
    ) -> None:
        if is_var(term):
            if term not in bound:
                self.error(f"variable '{term}' is used in {what} but not bound", pos)
        elif term not in names:
            kind = "object or constant" if self.problem else "constant"
            self.error(f"undeclared {kind} '{term}' in {what}", pos)

    def check_atoms(
        self,
        atoms: Iterable[tuple[Atom | Equal, frozenset[str]]],
        scope: set[str],
        what: str,
        names: set[str],
    ) -> None:
        for atom, bound in atoms:
            allowed = scope | bound
            if isinstance(atom, Equal):
                for term in (atom.left, atom.right):
                    self.check_term(term, allowed, atom.pos, what, names)
                continue
            arity = self.predicates.get(atom.predicate)
            if arity is None:
                self.error(f"undeclared predicate '{atom.predicate}' in {what}", atom.pos)
            elif arity != len(atom.args):
                self.error(
                    f"predicate '{atom.predicate}' takes {arity} argument(s), given {len(atom.args)} in {what}",
                    atom.pos,
                )
            for term in atom.args:
                self.check_term(term, allowed, atom.pos, what, names)

    def check_quantified(self, formula: Formula | Effect, what: str) -> None:
        for p in quantified_params(formula):
            self.check_type(p.type, p.pos, what)

    # ---- task networks ---------------------------------------------------------------------------
    def check_network(self, network: TaskNetwork, scope: set[str], what: str, names: set[str]) -> None:
        self.unique(
            "subtask id",
            [_Named(s.id, s.pos) for s in network.subtasks if not s.id.startswith("_")],
            f" in {what}",
        )
        for sub in network.subtasks:
            arity = self.tasks.get(sub.name, self.actions.get(sub.name))
            if arity is None:
                self.error(f"undeclared task or action '{sub.name}' in {what}", sub.pos)
            elif arity != len(sub.args):
                self.error(
                    f"'{sub.name}' takes {arity} argument(s), given {len(sub.args)} in {what}", sub.pos
                )
            for term in sub.args:
                self.check_term(term, scope, sub.pos, what, names)
        ids = {s.id for s in network.subtasks}
        for o in network.ordering:
            for ident in (o.before, o.after):
                if ident not in ids:
                    self.error(f"ordering names unknown subtask id '{ident}' in {what}", o.pos)
        self.check_atoms(formula_atoms(network.constraints), scope, f"the constraints of {what}", names)
        if all(o.before in ids and o.after in ids for o in network.ordering) and _has_cycle(network):
            pos = network.ordering[0].pos if network.ordering else Pos()
            self.error(f"the ordering of {what} is cyclic", pos)

    # ---- declarations ----------------------------------------------------------------------------
    def check_domain(self) -> None:
        d = self.domain
        self.check_type_hierarchy()
        self.unique("type", d.types)
        self.unique("constant", d.constants)
        self.unique("predicate", d.predicates)
        self.unique("task or action", [*d.tasks, *d.actions])
        self.unique("method", d.methods)
        for c in d.constants:
            self.check_type(c.type, c.pos, f"constant '{c.name}'")
        for p in d.predicates:
            self.check_params(p.params, f"predicate '{p.name}'")
        for t in d.tasks:
            self.check_params(t.params, f"task '{t.name}'")
        for a in d.actions:
            self.check_action(a)
        for m in d.methods:
            self.check_method(m)

    def check_action(self, a) -> None:
        what = f"action '{a.name}'"
        self.check_params(a.params, what)
        scope = {p.name for p in a.params}
        self.check_atoms(formula_atoms(a.precondition), scope, f"the precondition of {what}", self.constants)
        self.check_atoms(effect_atoms(a.effect), scope, f"the effect of {what}", self.constants)
        self.check_quantified(a.precondition, what)
        self.check_quantified(a.effect, what)

    def check_method(self, m) -> None:
        what = f"method '{m.name}'"
        self.check_params(m.params, what)
        scope = {p.name for p in m.params}
        if m.task in self.actions:
            self.error(f"{what} refines '{m.task}', which is an action, not a compound task", m.pos)
        elif m.task not in self.tasks:
            self.error(f"{what} refines undeclared task '{m.task}'", m.pos)
        elif self.tasks[m.task] != len(m.task_args):
            self.error(
                f"task '{m.task}' takes {self.tasks[m.task]} argument(s), given {len(m.task_args)} in {what}",
                m.pos,
            )
        for term in m.task_args:
            self.check_term(term, scope, m.pos, f"the task of {what}", self.constants)
        self.check_atoms(formula_atoms(m.precondition), scope, f"the precondition of {what}", self.constants)
        self.check_quantified(m.precondition, what)
        self.check_network(m.network, scope, what, self.constants)

    def check_problem(self, p: Problem) -> None:
        constants = {c.name: c for c in self.domain.constants}
        # An object that repeats a domain constant with the same type is the same object.
        repeats = [o for o in p.objects if o.name not in constants or constants[o.name].type != o.type]
        self.unique("object", [*self.domain.constants, *repeats])
        for o in p.objects:
            self.check_type(o.type, o.pos, f"object '{o.name}'")
        self.check_params(p.htn_params, "the initial task network")
        scope = {q.name for q in p.htn_params}
        self.check_network(p.htn, scope, "the initial task network", self.objects)
        for atom in p.init:
            self.check_atoms([(atom, frozenset())], set(), ":init", self.objects)
        if p.goal is not None:
            self.check_atoms(formula_atoms(p.goal), set(), ":goal", self.objects)
            self.check_quantified(p.goal, ":goal")


def _arities(declarations: Iterable) -> dict[str, int]:
    out: dict[str, int] = {}
    for d in declarations:
        out.setdefault(d.name, len(d.params))
    return out


class _Named:
    __slots__ = ("name", "pos")

    def __init__(self, name: str, pos: Pos) -> None:
        self.name, self.pos = name, pos


def _has_cycle(network: TaskNetwork) -> bool:
    preds = {k: set(v) for k, v in network.predecessors().items()}
    while preds:
        ready = [k for k, v in preds.items() if not v]
        if not ready:
            return True
        for k in ready:
            del preds[k]
        for v in preds.values():
            v.difference_update(ready)
    return False


def validate(domain: Domain, problem: Problem | None = None) -> list[Diagnostic]:
    """Every semantic problem of the domain (and problem, if given), in file and line order."""
    checker = _Checker(domain, problem)
    checker.check_domain()
    if problem is not None:
        checker.check_problem(problem)
    return sorted(checker.found, key=lambda d: (d.pos.file, d.pos.line, d.pos.column))

"""The plan verifier: is a plan, with its decomposition tree, a solution of an HDDL problem?

It reads only the model (never the planner's search code), so it is an independent check of the planner.
:func:`verify` returns every problem it finds (an empty list means the plan is valid), each naming the
plan line (step or task id) and what is wrong:

* every action exists, has the right number of arguments, each an object or constant of the
  parameter's type (subtypes included), and is applicable in plan order from ``:init``;
* every decomposition line names a compound task and a method of that task, with one binding of the
  method's parameters under which the line's arguments are the method's task and every child is an
  instance of its subtask; children may be listed in any order (partial-order methods), the verifier
  searches for the assignment of children to subtasks;
* the method's ordering (transitively closed) holds among its children's primitive descendants;
* the method's constraints and precondition hold, for SOME typed value of every parameter the task and
  children leave free, in the state before the method's first primitive descendant executes;
* ``root`` matches the initial task network in the same way (or names one ``__top`` task whose
  ``__top_method`` line lists it, as pandaPIparser allows);
* every id is reached from the root exactly once (no orphan actions, no task shared or cyclic);
* the goal, if any, holds at the end.

The state at which an *empty* decomposition (no primitive descendants) is checked is not fixed by
the plan, so the verifier accepts it if its precondition holds at SOME point of the window its
neighbours leave: after every primitive action that must precede it and before every one that must
follow it (by the ordering of its ancestors' methods and of the initial task network). In a totally
ordered model that window is exactly the one point between its neighbours in the plan.

Effects follow PDDL: all conditions are evaluated in the state before the action, deletes are applied
before adds. A step whose precondition is false still has its effects applied, so that each later
problem is reported as itself and not as a consequence of an earlier one.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

from services.planner.errors import Diagnostic
from services.planner.io.plan_format import PlanLines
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
    Pos,
    Problem,
    Subtask,
    TaskNetwork,
    When,
    is_var,
)
from services.planner.plan import Decomposition, Plan, Step

Fact = tuple[str, ...]  # (predicate, *args), ground
State = frozenset[Fact]
Binding = dict[str, str]

TOP_TASK = "__top"
TOP_METHOD = "__top_method"

# How many assignments of children to subtasks are tried per line before giving up (a method with
# many identical subtasks could otherwise blow up); far above what any IPC method needs.
MAX_ASSIGNMENTS = 2000


def verify(
    domain: Domain, problem: Problem, plan: Plan, *, lines: PlanLines | None = None
) -> list[Diagnostic]:
    """Every problem that keeps ``plan`` from solving ``problem``; empty if the plan is valid.

    ``lines`` (from :func:`~services.planner.io.plan_format.read_ipc_located`) lets each diagnostic
    point at its plan line.
    """
    return _Verifier(domain, problem, plan, lines or PlanLines()).run()


# --- objects and types ----------------------------------------------------------------------------


class _World:
    """The objects of a problem (constants included) and the type hierarchy they live in."""

    def __init__(self, domain: Domain, problem: Problem) -> None:
        self.parents: dict[str, set[str]] = {}
        for t in domain.types:
            self.parents.setdefault(t.name, set()).update(t.parents)
        self.types_of: dict[str, set[str]] = {}
        for obj in (*domain.constants, *problem.objects):
            self.types_of.setdefault(obj.name, set()).update(_alternatives(obj.type))
        self._ancestors: dict[str, frozenset[str]] = {}
        self._members: dict[str, tuple[str, ...]] = {}

    def ancestors(self, type_name: str) -> frozenset[str]:
        """``type_name``, every type above it, and ``object`` (the implicit root)."""
        if type_name not in self._ancestors:
            seen, todo = {type_name, "object"}, [type_name]
            while todo:
                for parent in self.parents.get(todo.pop(), ()):
                    if parent not in seen:
                        seen.add(parent)
                        todo.append(parent)
            self._ancestors[type_name] = frozenset(seen)
        return self._ancestors[type_name]

    def has_type(self, obj: str, type_name: str) -> bool:
        wanted = _alternatives(type_name)
        return any(not wanted.isdisjoint(self.ancestors(t)) for t in self.types_of.get(obj, ()))

    def members(self, type_name: str) -> tuple[str, ...]:
        """Every object of ``type_name`` (subtypes included), in declaration order."""
        if type_name not in self._members:
            self._members[type_name] = tuple(o for o in self.types_of if self.has_type(o, type_name))
        return self._members[type_name]

    def describe(self, obj: str) -> str:
        return " or ".join(sorted(self.types_of.get(obj, ()))) or "untyped"


def _alternatives(type_name: str) -> frozenset[str]:
    """The types a declared type stands for: one, or several for the parser's ``(either a b)``."""
    if type_name.startswith("(either ") and type_name.endswith(")"):
        return frozenset(type_name[len("(either ") : -1].split())
    return frozenset((type_name,))


# --- formulas and effects -------------------------------------------------------------------------


def _ground(term: str, binding: Mapping[str, str]) -> str:
    return binding.get(term, term) if is_var(term) else term


def _fact(atom: Atom, binding: Mapping[str, str]) -> Fact:
    return (atom.predicate, *(_ground(t, binding) for t in atom.args))


def _quantified(world: _World, params: Sequence[Param], binding: Binding) -> Iterator[Binding]:
    """Every extension of ``binding`` that gives each of ``params`` an object of its type."""
    for values in itertools.product(*(world.members(p.type) for p in params)):
        yield {**binding, **{p.name: v for p, v in zip(params, values, strict=True)}}


def holds(world: _World, formula: Formula, state: State, binding: Mapping[str, str]) -> bool:
    """Whether ``formula`` is true in ``state`` with its free variables bound by ``binding``."""
    match formula:
        case Atom():
            return _fact(formula, binding) in state
        case Equal(left=left, right=right):
            return _ground(left, binding) == _ground(right, binding)
        case Not(arg=arg):
            return not holds(world, arg, state, binding)
        case And(args=args):
            return all(holds(world, a, state, binding) for a in args)
        case Or(args=args):
            return any(holds(world, a, state, binding) for a in args)
        case Imply(condition=condition, consequence=consequence):
            return not holds(world, condition, state, binding) or holds(world, consequence, state, binding)
        case Exists(params=params, body=body):
            return any(holds(world, body, state, b) for b in _quantified(world, params, dict(binding)))
        case Forall(params=params, body=body):
            return all(holds(world, body, state, b) for b in _quantified(world, params, dict(binding)))
    raise TypeError(f"not a formula: {formula!r}")


def apply(world: _World, effect: Effect, state: State, binding: Mapping[str, str]) -> State:
    """The state after ``effect``: conditions read ``state``, deletes go before adds."""
    adds: set[Fact] = set()
    deletes: set[Fact] = set()
    _collect(world, effect, state, dict(binding), adds, deletes)
    return (state - deletes) | adds


def _collect(world: _World, effect: Effect, state: State, binding: Binding, adds: set, deletes: set) -> None:
    match effect:
        case Literal(atom=atom, positive=positive):
            (adds if positive else deletes).add(_fact(atom, binding))
        case AndEffect(args=args):
            for e in args:
                _collect(world, e, state, binding, adds, deletes)
        case ForallEffect(params=params, body=body):
            for b in _quantified(world, params, binding):
                _collect(world, body, state, b, adds, deletes)
        case When(condition=condition, body=body):
            if holds(world, condition, state, binding):
                _collect(world, body, state, binding, adds, deletes)


def show(formula: Formula, binding: Mapping[str, str] | None = None) -> str:
    """``formula`` in HDDL syntax, with the variables ``binding`` fixes replaced by their values."""
    b = binding or {}
    match formula:
        case Atom():
            return "(" + " ".join(_fact(formula, b)) + ")"
        case Equal(left=left, right=right):
            return f"(= {_ground(left, b)} {_ground(right, b)})"
        case Not(arg=arg):
            return f"(not {show(arg, b)})"
        case And(args=args) | Or(args=args):
            word = "and" if isinstance(formula, And) else "or"
            return f"({' '.join((word, *(show(a, b) for a in args)))})"
        case Imply(condition=condition, consequence=consequence):
            return f"(imply {show(condition, b)} {show(consequence, b)})"
        case Exists(params=params, body=body) | Forall(params=params, body=body):
            word = "exists" if isinstance(formula, Exists) else "forall"
            inner = {k: v for k, v in b.items() if k not in {p.name for p in params}}
            return f"({word} ({' '.join(f'{p.name} - {p.type}' for p in params)}) {show(body, inner)})"
    return repr(formula)


def why_false(world: _World, formula: Formula, state: State, binding: Mapping[str, str]) -> str:
    """A short reason why ``formula`` is false: its first false conjunct, or a counterexample."""
    match formula:
        case And(args=args):
            for a in args:
                if not holds(world, a, state, binding):
                    return why_false(world, a, state, binding)
        case Not(arg=Atom() as atom):
            return f"{show(atom, binding)} is true"
        case Forall(params=params, body=body):
            for b in _quantified(world, params, dict(binding)):
                if not holds(world, body, state, b):
                    values = ", ".join(f"{p.name} = {b[p.name]}" for p in params)
                    return f"for {values}: {why_false(world, body, state, b)}"
    return f"{show(formula, binding)} is false"


def _conjuncts(formula: Formula) -> list[Formula]:
    if isinstance(formula, And):
        return [c for a in formula.args for c in _conjuncts(a)]
    return [formula]


def satisfy(
    world: _World, formula: Formula, state: State, binding: Binding, free: Sequence[Param]
) -> Binding | None:
    """An extension of ``binding`` giving each of ``free`` a typed value that makes ``formula`` true.

    Positive atoms of the top-level conjunction are matched against the state first (that is where
    free variables usually get their values); whatever is still free is then enumerated by type.
    """
    types = {p.name: p.type for p in free if p.name not in binding}
    if not types:
        return binding if holds(world, formula, state, binding) else None
    return _Search(world, formula, state, types).extend(binding)


class _Search:
    """The backtracking search behind :func:`satisfy`."""

    def __init__(self, world: _World, formula: Formula, state: State, types: dict[str, str]) -> None:
        self.world, self.formula, self.state, self.types = world, formula, state, types
        self.atoms = [c for c in _conjuncts(formula) if isinstance(c, Atom)]
        self.facts: dict[str, list[Fact]] = {}
        for f in state:
            self.facts.setdefault(f[0], []).append(f)

    def extend(self, binding: Binding) -> Binding | None:
        unbound = [v for v in self.types if v not in binding]
        if not unbound:
            return binding if holds(self.world, self.formula, self.state, binding) else None
        atom = next((a for a in self.atoms if any(t in unbound for t in a.args)), None)
        if atom is not None:
            candidates: Iterable[Binding] = self._matches(atom, binding)
        else:
            candidates = ({**binding, unbound[0]: o} for o in self.world.members(self.types[unbound[0]]))
        for extended in candidates:
            found = self.extend(extended)
            if found is not None:
                return found
        return None

    def _matches(self, atom: Atom, binding: Binding) -> Iterator[Binding]:
        """Every extension of ``binding`` under which ``atom`` is one of the state's facts."""
        for fact in self.facts.get(atom.predicate, ()):
            if len(fact) != len(atom.args) + 1:
                continue
            extended = dict(binding)
            for term, value in zip(atom.args, fact[1:], strict=True):
                if term in self.types and term not in extended:
                    if not self.world.has_type(value, self.types[term]):
                        break
                    extended[term] = value
                elif _ground(term, extended) != value:
                    break
            else:
                yield extended


# --- the verifier ---------------------------------------------------------------------------------

Node = Step | Decomposition


@dataclass
class _Window:
    """Which states (indices into the state list; state i is the one before step i) a task may see."""

    lo: int
    hi: int

    def narrowed(self, lo: int, hi: int) -> _Window:
        return _Window(max(self.lo, lo), min(self.hi, hi))

    def states(self) -> range:
        # An empty range (lo > hi) only happens when an ordering is violated, which is reported anyway.
        return range(min(self.lo, self.hi), max(self.lo, self.hi) + 1)


@dataclass
class _Match:
    """One way a line fits a task network: subtask id → child id, and the variables' values."""

    children: dict[str, int]
    binding: Binding


@dataclass
class _Verifier:
    domain: Domain
    problem: Problem
    plan: Plan
    lines: PlanLines
    problems: list[Diagnostic] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.world = _World(self.domain, self.problem)
        self.actions = {a.name: a for a in self.domain.actions}
        self.tasks = {t.name: t for t in self.domain.tasks}
        self.methods = {m.name: m for m in self.domain.methods}
        self.nodes: dict[int, Node] = {}
        self.position: dict[int, int] = {}  # step id → its index in the plan
        self.order: list[Step] = []  # the steps that run (a step with a duplicate id does not)
        self.states: list[State] = []
        self.windows: dict[int, _Window] = {}
        self._descendants: dict[int, tuple[int, ...]] = {}
        self._closures: dict[int, list[tuple[str, str]]] = {}  # by id() of a network of the model

    def run(self) -> list[Diagnostic]:
        self._index()
        self._execute()
        roots = self._top()
        self._check_reach()
        self._check_root(roots)
        for d in self._top_down(roots):
            self._check_decomposition(d)
        self._check_goal()
        return self.problems

    # -- reporting --

    def _report(self, ident: int | None, message: str) -> None:
        pos = self.lines.ids.get(ident, Pos(self.lines.file)) if ident is not None else self.lines.root
        self.problems.append(Diagnostic(message, pos))

    @staticmethod
    def _label(node: Node) -> str:
        if isinstance(node, Step):
            return f"step {node.id} ({' '.join((node.name, *node.args))})"
        return f"task {node.id} ({' '.join((node.task, *node.args))})"

    # -- the primitive plan --

    def _index(self) -> None:
        for node in (*self.plan.steps, *self.plan.decompositions):
            if node.id in self.nodes:
                self._report(node.id, f"duplicate id {node.id}: {self._label(node)} reuses it")
                continue
            self.nodes[node.id] = node
            if isinstance(node, Step):
                self.position[node.id] = len(self.order)
                self.order.append(node)

    def _execute(self) -> None:
        state: State = frozenset((a.predicate, *a.args) for a in self.problem.init)
        self.states = [state]
        for step in self.order:
            state = self._run_step(step, state)
            self.states.append(state)

    def _run_step(self, step: Step, state: State) -> State:
        action = self.actions.get(step.name)
        if action is None:
            what = f"'{step.name}' is a compound task, not an action" if step.name in self.tasks else ""
            self._report(step.id, f"{self._label(step)}: {what or f'unknown action {step.name!r}'}")
            return state
        if len(step.args) != len(action.params):
            self._report(
                step.id,
                f"{self._label(step)}: {action.name} takes {_count(len(action.params), 'argument')}, got {len(step.args)}",
            )
            return state
        self._check_args(step, action.params)
        binding = {p.name: a for p, a in zip(action.params, step.args, strict=True)}
        if not holds(self.world, action.precondition, state, binding):
            reason = why_false(self.world, action.precondition, state, binding)
            self._report(step.id, f"{self._label(step)}: precondition is false: {reason}")
        return apply(self.world, action.effect, state, binding)

    def _check_args(self, node: Node, params: Sequence[Param]) -> None:
        for i, (param, arg) in enumerate(zip(params, node.args, strict=True), 1):
            if arg not in self.world.types_of:
                self._report(
                    node.id, f"{self._label(node)}: argument {i} '{arg}' is not an object or constant"
                )
            elif not self.world.has_type(arg, param.type):
                self._report(
                    node.id,
                    f"{self._label(node)}: argument {i} '{arg}' is {self.world.describe(arg)}, "
                    f"not {param.type} (parameter {param.name})",
                )

    # -- the tree's shape --

    def _top(self) -> tuple[int, ...]:
        """The initial tasks' ids: ``root``'s, or the children of a ``__top`` line it names."""
        if len(self.plan.root) == 1:
            node = self.nodes.get(self.plan.root[0])
            if isinstance(node, Decomposition) and node.task == TOP_TASK:
                if node.method != TOP_METHOD:
                    self._report(node.id, f"{self._label(node)}: {TOP_TASK} must use method {TOP_METHOD}")
                return node.children
        return self.plan.root

    def _check_reach(self) -> None:
        parents: dict[int, list[int | None]] = {}  # None stands for the root line
        for ident in self.plan.root:
            parents.setdefault(ident, []).append(None)
        for d in self.plan.decompositions:
            for child in d.children:
                parents.setdefault(child, []).append(d.id)
        for ident, owners in parents.items():
            if ident not in self.nodes:
                owner = "root" if owners[0] is None else self._label(self.nodes[owners[0]])
                self._report(owners[0], f"{owner}: unknown id {ident}: no action or task line has this id")
            elif len(owners) > 1:
                named = ", ".join("root" if o is None else f"task {o}" for o in owners)
                self._report(
                    ident, f"{self._label(self.nodes[ident])} is reached {len(owners)} times (from {named})"
                )
        reached = self._reachable(self.plan.root)
        for ident, node in self.nodes.items():
            if ident not in reached:
                kind = "orphan action" if isinstance(node, Step) else "orphan task"
                self._report(ident, f"{self._label(node)} is not reached from the root ({kind})")

    def _reachable(self, roots: Iterable[int]) -> set[int]:
        seen: set[int] = set()
        todo = [r for r in roots if r in self.nodes]
        while todo:
            ident = todo.pop()
            if ident in seen:
                continue
            seen.add(ident)
            node = self.nodes[ident]
            if isinstance(node, Decomposition):
                todo.extend(c for c in node.children if c in self.nodes)
        return seen

    def descendants(self, ident: int) -> tuple[int, ...]:
        """Plan positions of the primitive actions under ``ident``, sorted (cycles are cut)."""
        if ident in self._descendants:
            return self._descendants[ident]
        self._descendants[ident] = ()  # guards against a cycle, which is reported elsewhere
        node = self.nodes.get(ident)
        if isinstance(node, Step):
            found: tuple[int, ...] = (self.position[ident],)
        elif isinstance(node, Decomposition):
            found = tuple(sorted(p for c in node.children for p in self.descendants(c)))
        else:
            found = ()
        self._descendants[ident] = found
        return found

    def _top_down(self, roots: tuple[int, ...]) -> list[Decomposition]:
        """Every decomposition line, parents before children (so each knows its window), then orphans."""
        order: list[Decomposition] = []
        seen: set[int] = set()
        queue = list(self.plan.root)
        while queue:
            ident = queue.pop(0)
            node = self.nodes.get(ident)
            if ident in seen or not isinstance(node, Decomposition):
                continue
            seen.add(ident)
            order.append(node)
            queue.extend(node.children)
        order += [d for d in self.plan.decompositions if d.id not in seen and self.nodes.get(d.id) is d]
        return [d for d in order if not (d.task == TOP_TASK and d.children == roots)]

    # -- matching a line against a task network --

    def _fit(
        self,
        where: str,
        network: TaskNetwork,
        params: Sequence[Param],
        binding: Binding,
        children: Sequence[int],
    ) -> tuple[list[_Match], str]:
        """The assignments of ``children`` to the network's subtasks that fit names, arguments and
        ordering; if there is none, also why the listed order does not fit."""
        subtasks = network.subtasks
        if len(children) != len(subtasks):
            return [], f"{where}: expected {_count(len(subtasks), 'subtask id')}, found {len(children)}"
        if any(c not in self.nodes for c in children):
            return [], ""  # an unknown id, already reported
        types = {p.name: p.type for p in params}
        fits = list(itertools.islice(self._assign(subtasks, list(children), binding, types), MAX_ASSIGNMENTS))
        if not fits:
            return [], self._positional_misfit(where, subtasks, children, binding, types)
        ordered = [m for m in fits if self._order_violation(network, m) is None]
        if not ordered:
            return [], f"{where}: {self._order_violation(network, fits[0])}"
        return ordered, ""

    def _assign(
        self, subtasks: Sequence[Subtask], children: list[int], binding: Binding, types: dict[str, str]
    ) -> Iterator[_Match]:
        if not subtasks:
            yield _Match({}, binding)
            return
        first, rest = subtasks[0], subtasks[1:]
        for i, child in enumerate(children):
            node = self.nodes[child]
            extended, _ = (
                self._unify(first.args, node.args, binding, types)
                if _name(node) == first.name
                else (None, "")
            )
            if extended is None:
                continue
            for m in self._assign(rest, children[:i] + children[i + 1 :], extended, types):
                yield _Match({first.id: child, **m.children}, m.binding)

    def _positional_misfit(
        self,
        where: str,
        subtasks: Sequence[Subtask],
        children: Sequence[int],
        binding: Binding,
        types: dict[str, str],
    ) -> str:
        for i, (subtask, child) in enumerate(zip(subtasks, children, strict=True)):
            node, name = self.nodes[child], f"subtask {_sub_name(subtask.id, i)} {subtask}"
            if _name(node) != subtask.name:
                return f"{where}: {self._label(node)} is not an instance of {name}"
            extended, reason = self._unify(subtask.args, node.args, binding, types)
            if extended is None:
                return f"{where}: {self._label(node)} does not fit {name}: {reason}"
            binding = extended
        return f"{where}: no assignment of the children to the subtasks fits their arguments"

    def _unify(
        self, pattern: Sequence[str], values: Sequence[str], binding: Binding, types: dict[str, str]
    ) -> tuple[Binding | None, str]:
        """``binding`` extended so that ``pattern`` grounds to ``values``, or ``None`` and why not."""
        if len(pattern) != len(values):
            return None, f"{_count(len(pattern), 'argument')} expected, {len(values)} given"
        extended = dict(binding)
        for term, value in zip(pattern, values, strict=True):
            if not is_var(term):
                if term != value:
                    return None, f"constant {term} expected, {value} given"
            elif term in extended:
                if extended[term] != value:
                    return None, f"{term} would be both {extended[term]} and {value}"
            elif term in types and not self.world.has_type(value, types[term]):
                return None, f"{term} - {types[term]} cannot be {value} ({self.world.describe(value)})"
            else:
                extended[term] = value
        return extended, ""

    def _closure(self, network: TaskNetwork) -> list[tuple[str, str]]:
        if id(network) not in self._closures:
            self._closures[id(network)] = sorted(_closure(network))
        return self._closures[id(network)]

    def _order_violation(self, network: TaskNetwork, match: _Match) -> str | None:
        names = {s.id: _sub_name(s.id, i) for i, s in enumerate(network.subtasks)}
        for before, after in self._closure(network):
            b = self.descendants(match.children[before])
            a = self.descendants(match.children[after])
            if b and a and b[-1] > a[0]:
                late, early = self.order[b[-1]].id, self.order[a[0]].id
                first, then = names[before], names[after]
                return (
                    f"ordering {first} < {then} is violated: step {late} (under {first}) "
                    f"comes after step {early} (under {then})"
                )
        return None

    def _condition_failure(
        self,
        where: str,
        conditions: Sequence[tuple[str, Formula]],
        match: _Match,
        free: Sequence[Param],
        window: _Window,
    ) -> str | None:
        """``None`` if some typed value of ``free`` makes every condition true at some state of
        ``window``; else why not (the first condition that cannot be met)."""
        combined: list[Formula] = []
        for kind, formula in conditions:
            combined.append(formula)
            goal = And(tuple(combined))
            if any(
                satisfy(self.world, goal, self.states[i], match.binding, free) is not None
                for i in window.states()
            ):
                continue
            # Constraints are (in)equalities: where they are checked does not matter, so it is not said.
            point = "" if kind == "constraints" else f" {self._point(window)}"
            verb = "are" if kind == "constraints" else "is"
            state = self.states[window.states()[-1]]
            ground_reason = self._ground_reason(formula, state, match.binding, {p.name for p in free})
            if ground_reason is None:
                names = ", ".join(p.name for p in free)
                needs = " and ".join(
                    show(c, match.binding) for c in _conjuncts(formula) if _mentions(c, free)
                )
                return f"{where}: no value of {names} makes the {kind} true{point}: {needs}"
            return f"{where}: {kind} {verb} false{point}: {ground_reason}"
        return None

    def _ground_reason(self, formula: Formula, state: State, binding: Binding, free: set[str]) -> str | None:
        """Why a conjunct of ``formula`` that needs none of the ``free`` variables is false, if one is."""
        for c in _conjuncts(formula):
            if not free & _variables(c) and not holds(self.world, c, state, binding):
                return why_false(self.world, c, state, binding)
        return None

    def _point(self, window: _Window) -> str:
        """Where in the plan ``window`` is, in words."""
        states = window.states()
        first, last = self._before(states[0]), self._before(states[-1])
        if first == last:
            return first if first.startswith("before") else f"at {first}"
        return f"anywhere from {first} to {last}"

    def _before(self, index: int) -> str:
        return f"before step {self.order[index].id}" if index < len(self.order) else "the end of the plan"

    def _span(self, ident: int) -> _Window:
        """The states a task may see, as its neighbours (by its ancestors' ordering) bound them."""
        return self.windows.get(ident, _Window(0, len(self.order)))

    def _check_point(self, ident: int) -> _Window:
        """Where a method's conditions are checked: before its first primitive action, or anywhere in
        its span if it has none."""
        first = self.descendants(ident)
        return _Window(first[0], first[0]) if first else self._span(ident)

    def _set_windows(self, network: TaskNetwork, match: _Match, outer: _Window) -> None:
        """Give each child the window its siblings' primitive actions leave it (for empty children)."""
        closure = self._closure(network)
        for sub, child in match.children.items():
            lo, hi = 0, len(self.order)
            for before, after in closure:
                if after == sub and (d := self.descendants(match.children[before])):
                    lo = max(lo, d[-1] + 1)
                if before == sub and (d := self.descendants(match.children[after])):
                    hi = min(hi, d[0])
            self.windows.setdefault(child, outer.narrowed(lo, hi))

    # -- the initial task network --

    def _check_root(self, roots: tuple[int, ...]) -> None:
        htn = self.problem.htn
        where = "root (the initial task network)"
        if any(r not in self.nodes for r in roots):
            return  # reported as unknown ids
        matches, misfit = self._fit(where, htn, self.problem.htn_params, {}, roots)
        if not matches:
            self._report(None, misfit)
            return
        window = _Window(0, len(self.order))
        failure = ""
        for match in matches:
            free = [p for p in self.problem.htn_params if p.name not in match.binding]
            reason = self._condition_failure(where, [("constraints", htn.constraints)], match, free, window)
            if reason is None:
                self._set_windows(htn, match, window)
                return
            failure = failure or reason
        self._set_windows(htn, matches[0], window)  # so the tasks below are still checked in place
        self._report(None, failure)

    # -- one decomposition line --

    def _check_decomposition(self, d: Decomposition) -> None:
        method = self._method_of(d)
        if method is None:
            return
        where = f"{self._label(d)} -> {method.name}"
        types = {p.name: p.type for p in method.params}
        binding, reason = self._unify(method.task_args, d.args, {}, types)
        if binding is None:
            task = " ".join((method.task, *method.task_args))
            self._report(d.id, f"{where}: the arguments do not fit the method's task ({task}): {reason}")
            return
        matches, misfit = self._fit(where, method.network, method.params, binding, d.children)
        if not matches:
            if misfit:
                self._report(d.id, misfit)
            return
        self._check_conditions(d, method, where, matches)

    def _method_of(self, d: Decomposition) -> Method | None:
        """The line's method, if its task is a compound task of the domain that the method decomposes."""
        task = self.tasks.get(d.task)
        if task is None:
            what = f"'{d.task}' is a primitive action, not a compound task" if d.task in self.actions else ""
            self._report(d.id, f"{self._label(d)}: {what or f'unknown task {d.task!r}'}")
            return None
        if len(d.args) != len(task.params):
            self._report(
                d.id,
                f"{self._label(d)}: {task.name} takes {_count(len(task.params), 'argument')}, got {len(d.args)}",
            )
            return None
        self._check_args(d, task.params)
        method = self.methods.get(d.method)
        if method is None:
            self._report(d.id, f"{self._label(d)}: unknown method '{d.method}'")
            return None
        if method.task != d.task:
            self._report(
                d.id, f"{self._label(d)}: method {method.name} decomposes {method.task}, not {d.task}"
            )
            return None
        return method

    def _check_conditions(self, d: Decomposition, method: Method, where: str, matches: list[_Match]) -> None:
        window = self._check_point(d.id)
        conditions = [("constraints", method.network.constraints), ("precondition", method.precondition)]
        failure = ""
        for match in matches:
            free = [p for p in method.params if p.name not in match.binding]
            hinted = self._hinted(d, match, free)
            if hinted is not None and self._condition_failure(where, conditions, hinted, [], window) is None:
                reason = None
            else:
                reason = self._condition_failure(where, conditions, match, free, window)
            if reason is None:
                self._check_hint(d, match)
                self._set_windows(method.network, match, self._span(d.id))
                return
            failure = failure or reason
        self._set_windows(method.network, matches[0], self._span(d.id))  # the tasks below are still checked
        self._report(d.id, failure)

    def _hinted(self, d: Decomposition, match: _Match, free: Sequence[Param]) -> _Match | None:
        """The match completed with the planner's recorded values (JSON plans) for the free variables,
        if it recorded a typed value for each: tried first, being cheap and usually right."""
        hint = {p.name: d.bindings[p.name] for p in free if p.name in d.bindings}
        if (
            not free
            or len(hint) != len(free)
            or not all(self.world.has_type(hint[p.name], p.type) for p in free)
        ):
            return None
        return _Match(match.children, {**match.binding, **hint})

    def _check_hint(self, d: Decomposition, match: _Match) -> None:
        """The planner's recorded bindings must agree with what the line itself fixes."""
        for var, value in sorted(d.bindings.items()):
            fixed = match.binding.get(var)
            if fixed is not None and fixed != value:
                self._report(
                    d.id, f"{self._label(d)}: recorded binding {var} = {value}, but the line gives {fixed}"
                )

    # -- the goal --

    def _check_goal(self) -> None:
        goal = self.problem.goal
        if goal is not None and not holds(self.world, goal, self.states[-1], {}):
            reason = why_false(self.world, goal, self.states[-1], {})
            self.problems.append(
                Diagnostic(f"the goal is false at the end of the plan: {reason}", self.lines.root)
            )


def _variables(formula: Formula) -> set[str]:
    """The variables ``formula`` mentions (quantified ones included: a harmless over-approximation)."""
    match formula:
        case Atom(args=args):
            return {t for t in args if is_var(t)}
        case Equal(left=left, right=right):
            return {t for t in (left, right) if is_var(t)}
        case Not(arg=arg):
            return _variables(arg)
        case And(args=args) | Or(args=args):
            return set().union(*(_variables(a) for a in args))
        case Imply(condition=condition, consequence=consequence):
            return _variables(condition) | _variables(consequence)
        case Exists(body=body) | Forall(body=body):
            return _variables(body)
    return set()


def _mentions(formula: Formula, params: Sequence[Param]) -> bool:
    return not _variables(formula).isdisjoint(p.name for p in params)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _sub_name(ident: str, index: int) -> str:
    """A subtask as messages name it: its id, or its 1-based place if the parser made the id up."""
    return str(index + 1) if ident == f"_t{index}" else ident


def _name(node: Node) -> str:
    return node.name if isinstance(node, Step) else node.task


def _closure(network: TaskNetwork) -> set[tuple[str, str]]:
    """Every (before, after) pair the network's ordering implies, transitively."""
    after: dict[str, set[str]] = {s.id: set() for s in network.subtasks}
    for o in network.ordering:
        after.setdefault(o.before, set()).add(o.after)
    pairs: set[tuple[str, str]] = set()
    for start in after:
        todo, seen = list(after[start]), set()
        while todo:
            nxt = todo.pop()
            if nxt not in seen:
                seen.add(nxt)
                todo.extend(after.get(nxt, ()))
        pairs.update((start, s) for s in seen if s in after)
    return pairs

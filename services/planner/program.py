"""A domain compiled for search: every action an applier, every task one generator of its methods'
bindings, every method an expander that pushes its subtasks, all generated once per (domain, objects).

Method preconditions are strengthened with what their subtasks will demand anyway (``hoist.py``), and
variables they still leave unbound are enumerated over their type's objects, trying first the values
that make the subtasks' positive demands true now. Neither changes which plans exist.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from services.planner.compile import CodeGen, Lit, Section, conjuncts, free_vars
from services.planner.errors import Diagnostic, HddlError
from services.planner.hoist import Hoister
from services.planner.model import (
    TRUE,
    Action,
    AndEffect,
    Atom,
    Domain,
    Effect,
    Formula,
    Literal,
    Method,
    Param,
    Subtask,
    TaskNetwork,
    is_var,
)
from services.planner.state import State
from services.planner.universe import Universe

# --- the search's items, in one place --------------------------------------------------------------
# An item (on an agenda, or in a partial-order network) is a 5-tuple ``(kind, ref, args, uid, ctx)``:
# what it is, the action/task/payload it refers to, its arguments, its uid in the plan being built (the
# plan's ids are assigned from these, see ``explain.py``) and the decomposition context it was created
# in. The search unpacks items (``kind, ref, args, uid, ctx = item``) rather than index them; the slot
# names below are for the places that read one slot.
ITEM_KIND, ITEM_REF, ITEM_ARGS, ITEM_UID, ITEM_CTX = range(5)

# Item kinds.
PRIMITIVE = 0  # an action: (PRIMITIVE, CAction, args, uid, ctx)
COMPOUND = 1  # a compound task: (COMPOUND, CTask, args, uid, ctx)
SEQUENCE = 2  # a partial-order network whose tasks run one after another: (SEQUENCE, network, None, -1, None)
END = 3  # closes a recursive task's decomposition (agenda only): (END, key, continuation, x0, None)
BIND = 4  # binds a method's late parameters: (BIND, LateStep, bindings, uid, ctx)

# A decomposition context ``ctx``: the compound task being decomposed and where, shared by the items
# its method creates; ``None`` for the items of the initial network. The interleaving search adds three
# slots of its own (``interleave.py``).
CTX_TASK, CTX_ARGS, CTX_HASH, CTX_MARK, CTX_DEPTH, CTX_PARENT = range(6)


class CAction:
    """A compiled action: ``apply(args) -> bool`` checks the precondition and applies the effect."""

    __slots__ = ("name", "action", "apply", "arity")

    def __init__(self, action: Action) -> None:
        self.name = action.name
        self.action = action
        self.arity = len(action.params)
        self.apply: Any = None


class CMethod:
    """A compiled method (its bindings come from its task's ``alternatives``, a tuple in ``params``
    order): ``expand(b, rest, uid, ctx)`` pushes the subtasks on a total-order agenda (a partial-order network
    as one SEQUENCE item), ``subtasks(b, uid, ctx)`` returns them for a partial-order network;
    ``preds``/``sinks`` are the network's order by subtask index."""

    __slots__ = (
        "name",
        "method",
        "index",
        "params",
        "size",
        "section",  # only while compiling: what the task's alternatives generator is built from
        "expand",
        "subtasks",
        "preds",
        "sinks",
        "complex",
        "check",
        "deletes",
        "facts",
        "walk_seen",
        "late",
        "listing",
    )

    def __init__(self, method: Method, index: int) -> None:
        self.name = method.name
        self.method = method
        self.index = index
        self.params = tuple(p.name for p in method.params)
        self.size = len(method.network.subtasks)
        self.section: Any = None
        self.expand: Any = None  # only for a total-order network compiled for total-order search
        self.subtasks: Any = None
        self.preds: tuple[frozenset[int], ...] = ()
        self.sinks: tuple[int, ...] = ()
        self.complex = False  # its precondition has parts whose matched facts depend on the state
        self.check: Any = None  # (partial order) ``check(b)``: do precondition and constraints hold now?
        # What its subtasks may delete: (predicate, argument template) where a template entry is a
        # binding index, a constant as a 1-tuple, or None for any value.
        self.deletes: tuple[tuple[str, tuple[int | tuple[str] | None, ...]], ...] | None = None  # lazy
        # The positive atoms of a literal-only precondition, as templates like ``deletes``: under the
        # chosen bindings they are the facts that satisfied it.
        self.facts: tuple[tuple[str, tuple[int | tuple[str], ...]], ...] = ()
        self.walk_seen: dict[tuple[str, ...], Any] = {}  # what treewalk.py's walk remembers, by bindings
        self.late = False  # whether some parameters are bound late, right before a later subtask
        # The children's positions as a plan lists them (TaskNetwork.listing), set by explain.py on the
        # first plan that uses the method: most methods of a big model never appear in a plan.
        self.listing: tuple[int, ...] | None = None


class LateStep:
    """Where a total-order method binds more of its parameters, right before the subtask that first
    uses them: ``binder(b)`` yields the completed bindings, ``expand(b, rest, uid, ctx)`` pushes the
    subtasks that follow."""

    __slots__ = ("binder", "expand", "method")

    def __init__(self, method: CMethod | None = None) -> None:
        self.binder: Any = None
        self.expand: Any = None
        self.method = method


class CTask:
    """A compound task and its methods, in file order."""

    __slots__ = ("name", "methods", "recursive", "alternatives", "walk_seen")

    def __init__(self, name: str) -> None:
        self.name = name
        self.methods: list[CMethod] = []
        # ``alternatives(args)`` yields ``(method, bindings)`` for every method in file order
        self.alternatives: Any = None
        self.recursive = False  # whether it can occur below itself (only then can it cycle)
        self.walk_seen: dict[tuple[str, ...], Any] = {}  # what treewalk.py's walk remembers, by arguments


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
        self.hoister = Hoister(domain, total_order)
        self._late: list[tuple[LateStep, str, str]] = []
        self._declare_relations()
        for a in self.actions.values():
            a.apply = self.gen.applier(a.action)  # a generated function's name until _bind_all
        for i, m in enumerate(domain.methods):
            self.tasks[m.task].methods.append(self._method(m, i))
        _mark_recursive(self.tasks)
        for t in self.tasks.values():
            t.alternatives = self.gen.alternatives(t.name, [m.section for m in t.methods])
        self._bind_all()

    # -- building --
    def _declare_relations(self) -> None:
        for p in self.domain.predicates:
            self.state.relation(p.name)

    def _bind_all(self) -> None:
        self._resolve(list(self.tasks.values()))

    def _resolve(self, tasks: list[CTask]) -> None:
        """Build what was generated and replace the generated functions' names by the functions."""
        ns = self.gen.build()
        for a in self.actions.values():
            if isinstance(a.apply, str):
                a.apply = ns[a.apply]
        for t in tasks:
            t.alternatives = ns[t.alternatives]
            for m in t.methods:
                m.section = None
                m.subtasks = ns[m.subtasks]
                if m.expand is not None:
                    m.expand = ns[m.expand]
                elif self.total_order:
                    m.expand = _sequence_expander(m)
                m.check = ns[m.check] if m.check is not None else None
        for step, binder, expand in self._late:
            step.binder = ns[binder]
            step.expand = ns[expand]
        self._late.clear()

    def top_task(
        self, network: TaskNetwork, params: Sequence[Param], first: Mapping[str, Sequence[str]] | None = None
    ) -> CTask:
        """An initial network with variables as the one method of a synthetic task, so its variables
        are bound like a method's (late: by the subtask that first uses them). Its subtasks get the
        child uids 0..n-1, the root ids of the plan; its own record never reaches the plan. ``first``
        gives, per variable, values to try before the others (an order only)."""
        declared = {p.name for p in params}
        extra = sorted({a for s in network.subtasks for a in s.args if is_var(a)} - declared)
        first = first or {}
        variables = [
            Param(p.name, self.universe.ordered(p.type, first[p.name]), p.pos) if p.name in first else p
            for p in (*params, *(Param(v) for v in extra))
        ]
        method = Method("__htn__", tuple(variables), "__htn__", (), TRUE, network)
        cm = self._method(method, -1)
        task = CTask("__htn__")
        task.methods = [cm]
        task.alternatives = self.gen.alternatives("__htn__", [cm.section])
        self._resolve([task])
        return task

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
        groups = _late_groups(m, order) if order is not None else []
        cm.late = bool(groups)
        late = frozenset(v for _, names in groups for v in names)
        hard, soft = self.hoister.conditions(m)
        lits = conjuncts(m.precondition) + conjuncts(m.network.constraints)
        cm.complex = any(lit.kind == "test" for lit in conjuncts(m.precondition))
        ref = self.gen.value(("REF", id(cm)), "M", lambda: cm)
        first = [lit for lit in _dedupe(lits + hard) if not lit.vars & late]
        first_soft = [a for a in soft if not free_vars(a) & late]
        cm.section = Section(ref, m.task_args, m.params, first, first_soft, late)  # compiled per task, below
        if not self.total_order and lits:
            cm.check = self.gen.checker(m.name, m.params, lits)
        refs = [self.ref(s) for s in m.network.subtasks]
        cm.facts = _fact_templates(m)
        cm.subtasks = self._subtasks_fn(m, refs)
        if order is not None:
            cm.expand = self._segments(cm, m, refs, order, groups, lits)
        ids = {s.id: i for i, s in enumerate(m.network.subtasks)}
        preds = m.network.predecessors()
        cm.preds = tuple(frozenset(ids[p] for p in preds[s.id] if p in ids) for s in m.network.subtasks)
        has_succ = {i for ps in cm.preds for i in ps}
        cm.sinks = tuple(i for i in range(cm.size) if i not in has_succ)
        return cm

    def deletes(self, cm: CMethod) -> tuple[tuple[str, tuple[int | tuple[str] | None, ...]], ...]:
        """What the method's subtasks (and anything below them) may delete, over its bindings: an int
        is a binding index, a 1-tuple a constant, None any value. Worked out on first use (only a
        search with a goal asks) and kept on the method."""
        if cm.deletes is None:
            cm.deletes = self._deletes(cm.method)
        return cm.deletes

    def _deletes(self, m: Method) -> tuple[tuple[str, tuple[int | tuple[str] | None, ...]], ...]:
        slot = {p.name: i for i, p in enumerate(m.params)}
        out = dict.fromkeys(
            (pred, tuple(None if t is None else (slot.get(t) if is_var(t) else (t,)) for t in terms))
            for sub in m.network.subtasks
            for pred, terms in self.hoister.subtask_deletes(sub)
        )
        return tuple(out)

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

    def _segments(
        self,
        cm: CMethod,
        m: Method,
        refs: list[tuple[int, CAction | CTask]],
        order: tuple[Subtask, ...],
        groups: list[tuple[int, tuple[str, ...]]],
        own: list[Lit],
    ) -> str:
        """Expanders for a total-order method: one per run of subtasks between late bindings. Each
        run but the last ends in a BIND item whose LateStep binds the next group of parameters (its
        subtasks' demands are leading then) and expands the next run. Returns the first expander."""
        cuts = [0] + [k for k, _ in groups] + [len(order)]
        steps = [LateStep(cm) for _ in groups]
        bound = {p.name for p in m.params} - {v for _, names in groups for v in names}
        names = []
        for s in range(len(cuts) - 1):
            tail = "rest"
            if s < len(groups):
                step = self.gen.value(("STEP", id(steps[s])), "S", lambda st=steps[s]: st)
                tail = f"(({BIND}, {step}, b, uid, ctx), rest)"
            names.append(self._expand_fn(m, refs, order[cuts[s] : cuts[s + 1]], tail))
        for s, (k, new) in enumerate(groups):
            hard, soft = self.hoister.conditions(m, start=k)
            now = bound | set(new)
            lits = [lit for lit in _dedupe(own + hard) if lit.vars & set(new) and lit.vars <= now]
            prefer = [a for a in soft if free_vars(a) & set(new) and free_vars(a) <= now]
            self._late.append((steps[s], self.gen.binder(m.name, m.params, new, lits, prefer), names[s + 1]))
            bound = now
        return names[0]

    def _expand_fn(
        self, m: Method, refs: list[tuple[int, CAction | CTask]], run: Sequence[Subtask], tail: str
    ) -> str:
        """``f(b, rest, uid, ctx)``: the agenda with ``run`` (subtasks of ``m``) in front of ``tail``."""
        name = self.gen.fresh(f"_exp_{''.join(c if c.isalnum() else '_' for c in m.name)[:30]}_")
        position = {s.id: i for i, s in enumerate(m.network.subtasks)}
        params = [p.name for p in m.params]
        expr = tail
        for sub in reversed(run):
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
    def set_deadline(self, deadline: float | None) -> None:
        """When this program's generated code gives up (``None``: never): see ``CodeGen.set_deadline``."""
        self.gen.set_deadline(deadline)

    def test(self, label: str, formula: Formula, params: Sequence[Param] = ()) -> object:
        """A compiled ``() -> bool`` for a goal or similar formula."""
        name = self.gen.test(label, formula, params)
        return self.gen.build()[name]

    def matcher(self, label: str, params: Sequence[Param], formula: Formula) -> object:
        """A compiled binding generator for ``formula`` over ``params`` (no inputs)."""
        name = self.gen.matcher(label, (), params, conjuncts(formula))
        return self.gen.build()[name]


def _sequence_expander(cm: CMethod) -> Any:
    """For sequenced search: push a partial-order method's subtasks as one SEQUENCE item."""
    subtasks = cm.subtasks
    preds = cm.preds

    def expand(b: tuple[str, ...], rest: Any, uid: int, ctx: Any) -> Any:
        subs = subtasks(b, uid, ctx)
        if not subs:
            return rest
        net = tuple((s, frozenset(uid + k for k in preds[n])) for n, s in enumerate(subs))
        return ((SEQUENCE, net, None, -1, None), rest)

    return expand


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


def _late_groups(m: Method, order: Sequence[Subtask]) -> list[tuple[int, tuple[str, ...]]]:
    """The parameters that can be bound late, grouped by the position of the subtask that first uses
    them: those not in the task, the precondition or the first subtask (and used by some subtask)."""
    first: dict[str, int] = {}
    for k, sub in enumerate(order):
        for a in sub.args:
            if is_var(a):
                first.setdefault(a, k)
    early = {a for a in m.task_args if is_var(a)} | free_vars(m.precondition)
    groups: dict[int, list[str]] = {}
    for p in m.params:
        k = first.get(p.name, 0)
        if p.name not in early and k > 0:
            groups.setdefault(k, []).append(p.name)
    return [(k, tuple(names)) for k, names in sorted(groups.items())]


def _fact_templates(m: Method) -> tuple[tuple[str, tuple[int | tuple[str], ...]], ...]:
    slot = {p.name: i for i, p in enumerate(m.params)}
    atoms = [lit.formula for lit in conjuncts(m.precondition) if lit.kind == "pos"]
    out = dict.fromkeys(
        (a.predicate, tuple(slot[t] if is_var(t) and t in slot else (t,) for t in a.args))  # type: ignore[union-attr]
        for a in atoms
    )
    return tuple(out)


def _sure_deletes(eff: Effect) -> list[Atom]:
    """The atoms an effect deletes unconditionally."""
    if isinstance(eff, Literal):
        return [] if eff.positive else [eff.atom]
    if isinstance(eff, AndEffect):
        return [a for e in eff.args for a in _sure_deletes(e)]
    return []

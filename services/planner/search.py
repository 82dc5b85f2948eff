"""SHOP-style HTN search: forward decomposition with full backtracking over tasks, methods and bindings.

A :class:`Planner` compiles a domain once (``program.py``, with ``hoist.py`` and ``compile.py``) and then
solves many small problems against it: ``solve`` returns the first plan a strategy finds, ``enumerate``
every distinct plan. :func:`plan` and :func:`enumerate_plans` are one-shot wrappers for a parsed problem.

Total-order networks are searched depth first on a linked-list agenda. A method's parameters that first
appear in a later subtask are bound when the search reaches that subtask (a BIND item), where that
subtask's demands can already prune them. Partial-order networks are first searched *sequenced* (each
network's tasks in any order its ordering allows, one whole subtree after another: fast, and every plan
found is valid); if that finds nothing, with every interleaving, choosing among the tasks with no
unfinished predecessor and backtracking over that choice too. The state is changed in place and
restored from its trail on backtracking.

Method choice: ``first`` takes methods in file order and bindings in the state's (deterministic) order;
when the problem has a goal, alternatives that may undo goal facts holding now go after the others.
``random`` shuffles the alternatives with a generator seeded by ``seed``.

Recursive domains cannot run forever, and what stopped a search is reported: ``max_depth`` (nesting of
compound tasks, ``Status.BOUND``), ``timeout`` (``Status.TIMEOUT``), cycle pruning (a recursive task
re-entered with the same arguments in the same state below itself is cut: the outer occurrence can do
anything the inner one could) and failure memory (a search node, i.e. task, arguments, state and the
rest of the agenda, that failed is not searched again); the last two are counted in the reason.

One Planner runs one search at a time: it owns a single mutable state.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterable, Iterator, Sequence
from time import perf_counter
from typing import Any

import msgspec

from services.planner.compile import SearchTimeout, conjuncts
from services.planner.explain import build_plan, satisfied_facts
from services.planner.model import (
    And,
    Atom,
    Domain,
    Formula,
    Ordering,
    Param,
    Problem,
    Subtask,
    TaskNetwork,
    is_var,
)
from services.planner.plan import Plan, PlanResult, Status
from services.planner.program import BIND, COMPOUND, PRIMITIVE, SEQUENCE, CMethod, CTask, Program

STRATEGIES = ("first", "random")

Alternatives = Callable[[CTask, tuple[str, ...]], Iterator[tuple[CMethod, tuple[str, ...]]]]


class _Run:
    """Limits and counters of one search."""

    __slots__ = ("deadline", "max_depth", "expansions", "cycles", "repeats", "bounded", "timed_out")

    def __init__(self, timeout: float | None, max_depth: int | None) -> None:
        self.deadline = perf_counter() + timeout if timeout is not None else None
        self.max_depth = max_depth or 0
        self.expansions = 0
        self.cycles = 0
        self.repeats = 0  # search nodes cut because the same node had already failed
        self.bounded = 0
        self.timed_out = False


class Planner:
    """A domain and its objects compiled once, for many searches over different states and tasks."""

    def __init__(self, domain: Domain, objects: Iterable[Param] = ()) -> None:
        self.domain = domain
        self.objects = tuple(objects)
        self._all_linear = all(m.network.linear() is not None for m in domain.methods)
        self._programs: dict[bool, Program] = {}
        self._cache: dict[Any, Any] = {}
        self._networks: dict[Any, tuple[TaskNetwork, tuple[Subtask, ...] | None]] = {}
        self._epoch = 0
        self.program(True)  # the interleaving program is compiled when a search first needs it

    def program(self, total_order: bool) -> Program:
        """The domain compiled for agenda search (total-order methods hoist their leading actions,
        partial-order ones are sequenced) or for interleaving partial-order search."""
        prog = self._programs.get(total_order)
        if prog is None:
            prog = self._programs[total_order] = Program(self.domain, self.objects, total_order)
        return prog

    # -- public API --
    def solve(
        self,
        facts: Iterable[Atom],
        tasks: Sequence[Subtask] | TaskNetwork,
        *,
        strategy: str = "first",
        seed: int | None = None,
        timeout: float | None = None,
        max_depth: int | None = None,
        goal: Formula | None = None,
        params: Sequence[Param] = (),
    ) -> PlanResult:
        """The first plan ``strategy`` finds: ``first`` tries methods in file order (deterministic),
        ``random`` in an order drawn from ``seed`` (same seed, same plan)."""
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}; expected one of {', '.join(STRATEGIES)}")
        start = perf_counter()
        run = _Run(timeout, max_depth)
        rng = random.Random(seed) if strategy == "random" else None
        plans = self._plans(facts, tasks, run, goal, params, rng)
        found = next(plans, None)
        plans.close()  # settles the search's counters
        if found is not None:
            return PlanResult(Status.SOLVED, found, "", perf_counter() - start, run.expansions)
        return _failure(run, timeout, max_depth, perf_counter() - start)

    def enumerate(
        self,
        facts: Iterable[Atom],
        tasks: Sequence[Subtask] | TaskNetwork,
        *,
        limit: int | None = None,
        timeout: float | None = None,
        max_depth: int | None = None,
        goal: Formula | None = None,
        params: Sequence[Param] = (),
    ) -> Iterator[Plan]:
        """Every distinct plan (every method choice and binding explored), in ``first`` order, until
        ``limit`` plans or ``timeout`` seconds."""
        if limit is not None and limit <= 0:
            return
        run = _Run(timeout, max_depth)
        seen: set[bytes] = set()
        for plan in self._plans(facts, tasks, run, goal, params, None, interleave=True):
            key = msgspec.msgpack.encode(plan)
            if key in seen:
                continue  # partial order: another interleaving of choices reached the same plan
            seen.add(key)
            yield plan
            if limit is not None and len(seen) >= limit:
                return

    # -- one search --
    def _plans(
        self,
        facts: Iterable[Atom],
        tasks: Sequence[Subtask] | TaskNetwork,
        run: _Run,
        goal: Formula | None,
        params: Sequence[Param],
        rng: random.Random | None,
        interleave: bool = False,
    ) -> Iterator[Plan]:
        """Plans in search order. A partial-order problem is first searched *sequenced* (each network's
        tasks run one after another, whole subtree by whole subtree, in any order its ordering allows:
        fast, and every plan it finds is valid), then, if that finds nothing, with every interleaving.
        ``interleave`` skips the sequenced phase (enumeration needs every interleaving anyway)."""
        network, order = self._prepared(tasks)
        initial = [(a.predicate, a.args) for a in facts]
        if self._all_linear and order is not None:
            phases = [False]
        else:
            phases = [True] if interleave else [False, True]
        self._epoch += 1
        epoch = self._epoch
        for interleaving in phases:
            prog = self.program(not interleaving)
            prog.state.reset(initial)
            prog.gen.ns["DEADLINE"][0] = run.deadline if run.deadline is not None else math.inf
            goal_test = self._goal(prog, goal) if goal is not None else None
            method_alts = _first if rng is None else _shuffled(rng)
            if goal is not None:
                method_alts = _protecting(method_alts, prog, goal)
            found_any = False
            starts = self._starts(prog, network, order, params, interleaving)
            for start, first_uid in starts:
                prog.state.undo(0)
                size = len(network.subtasks)
                if interleaving:
                    found = _partial_order(prog, start, first_uid, run, goal_test, method_alts, rng)
                else:
                    found = _total_order(prog, start, first_uid, run, goal_test, method_alts, rng)
                try:
                    for steps, decs in found:
                        found_any = True
                        yield build_plan(steps, decs, range(size))
                        if self._epoch != epoch:
                            raise RuntimeError(
                                "another search ran on this Planner while this one was suspended"
                            )
                finally:
                    found.close()
                if run.timed_out:
                    return
            if found_any:
                return

    def _prepared(
        self, tasks: Sequence[Subtask] | TaskNetwork
    ) -> tuple[TaskNetwork, tuple[Subtask, ...] | None]:
        """The task network and its one order (if any), remembered for the networks seen most recently:
        a behaviour API plans the same few intents over and over."""
        key = tasks if isinstance(tasks, TaskNetwork) else tuple(tasks)
        found = self._networks.get(key)
        if found is None:
            network = tasks if isinstance(tasks, TaskNetwork) else _sequence(tasks)
            if len(self._networks) >= 256:
                self._networks.clear()
            found = self._networks[key] = (network, network.linear())
        return found

    def _starts(
        self,
        prog: Program,
        network: TaskNetwork,
        order: tuple[Subtask, ...] | None,
        params: Sequence[Param],
        interleaving: bool,
    ) -> Iterator[tuple[Any, int]]:
        """Where a search starts (an agenda or a network) and its first free uid. An agenda search of
        a network with variables starts from one synthetic task that binds them as it goes."""
        variables = params or any(is_var(a) for s in network.subtasks for a in s.args)
        if variables and not interleaving:
            key = ("top", id(prog), msgspec.msgpack.encode((network, params)))
            top = self._cache.get(key)
            if top is None:
                top = self._cache[key] = prog.top_task(network, params)
            yield ((COMPOUND, top, (), -1, _TOP), None), len(network.subtasks)
            return
        for roots in self._roots(prog, network, params):
            if interleaving:
                yield _network(network, roots), len(roots)
            else:
                yield _agenda(network, order, roots), len(roots)

    def _roots(self, prog: Program, network: TaskNetwork, params: Sequence[Param]) -> Iterator[list[tuple]]:
        """The initial network's task items, once per binding of its variables (usually exactly once)."""
        refs = self._cache.get(("refs", id(prog), network))
        if refs is None:
            refs = self._cache[("refs", id(prog), network)] = [prog.ref(s) for s in network.subtasks]
        variables = {a for s in network.subtasks for a in s.args if is_var(a)}
        constraints = network.constraints
        if not variables and not params and isinstance(constraints, And) and not constraints.args:
            yield [
                (k, r, s.args, i, None)
                for i, (s, (k, r)) in enumerate(zip(network.subtasks, refs, strict=True))
            ]
            return
        declared = list(params) + [Param(v) for v in sorted(variables - {p.name for p in params})]
        key = ("htn", id(prog), msgspec.msgpack.encode((declared, constraints)))
        match = self._cache.get(key)
        if match is None:
            match = self._cache[key] = prog.matcher("htn", declared, constraints)
        names = [p.name for p in declared]
        for values in match(()):
            env = dict(zip(names, values, strict=True))
            yield [
                (k, r, tuple(env.get(a, a) for a in s.args), i, None)
                for i, (s, (k, r)) in enumerate(zip(network.subtasks, refs, strict=True))
            ]

    def _goal(self, prog: Program, goal: Formula) -> Callable[[], bool]:
        key = ("goal", id(prog), msgspec.msgpack.encode(goal))
        test = self._cache.get(key)
        if test is None:
            test = self._cache[key] = prog.test("goal", goal)
        return test  # type: ignore[return-value]


# The context of the synthetic task of an initial network with variables: depth -1, so its subtasks,
# like the root tasks of any other network, are at depth 1.
_TOP = (None, None, 0, 0, -1, None)


def _sequence(tasks: Sequence[Subtask]) -> TaskNetwork:
    """A task list as a total-order network (missing or repeated ids replaced)."""
    subs = tuple(Subtask(f"_t{i}", s.name, s.args, s.pos) for i, s in enumerate(tasks))
    chain = tuple(Ordering(a.id, b.id) for a, b in zip(subs, subs[1:], strict=False))
    return TaskNetwork(subs, chain, ordered=True)


def _agenda(network: TaskNetwork, order: tuple[Subtask, ...] | None, roots: list[tuple]) -> Any:
    """The initial agenda: the tasks in their one order, or the whole network as one SEQUENCE item."""
    if order is None:
        return ((SEQUENCE, _network(network, roots), None, -1, None), None)
    position = {s.id: i for i, s in enumerate(network.subtasks)}
    agenda = None
    for sub in reversed(order):
        agenda = (roots[position[sub.id]], agenda)
    return agenda


def _network(network: TaskNetwork, roots: list[tuple]) -> tuple:
    """The initial partial-order network: (item, uids of unfinished predecessors) per task."""
    uid = {s.id: i for i, s in enumerate(network.subtasks)}
    preds = network.predecessors()
    return tuple(
        (roots[i], frozenset(uid[p] for p in preds[s.id] if p in uid)) for i, s in enumerate(network.subtasks)
    )


def _failure(run: _Run, timeout: float | None, max_depth: int | None, seconds: float) -> PlanResult:
    cuts = [f"{run.cycles} branches pruned as cycles"] if run.cycles else []
    cuts += [f"{run.repeats} as repeats of failed search nodes"] if run.repeats else []
    pruned = f" ({', '.join(cuts)})" if cuts else ""
    if run.timed_out:
        reason = f"no plan found within {timeout} s{pruned}"
        return PlanResult(Status.TIMEOUT, None, reason, seconds, run.expansions)
    if run.bounded:
        reason = (
            f"depth bound {max_depth} reached on {run.bounded} branches; no plan within the bound{pruned}"
        )
        return PlanResult(Status.BOUND, None, reason, seconds, run.expansions)
    return PlanResult(Status.NO_PLAN, None, f"search space exhausted{pruned}", seconds, run.expansions)


# --- method choice ----------------------------------------------------------------------------------


def _first(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
    """Methods in file order, each method's bindings in the state's (deterministic) order."""
    return task.alternatives(args)


def _shuffled(rng: random.Random) -> Alternatives:
    """Every applicable (method, binding) pair of a task, in an order drawn from ``rng``."""

    def alternatives(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
        found = list(task.alternatives(args))
        rng.shuffle(found)
        return iter(found)

    return alternatives


def _protecting(alternatives: Alternatives, prog: Program, goal: Formula) -> Alternatives:
    """Alternatives reordered so that those whose subtasks (or anything below them) may delete more goal
    facts that hold now come later (a stable reorder: nothing is dropped, ties keep their order)."""
    goal_facts: set[tuple[str, ...]] = set()
    preds: set[str] = set()
    for lit in conjuncts(goal):
        if lit.kind == "pos" and not lit.vars:
            goal_facts.add(lit.formula.args)  # type: ignore[union-attr]
            preds.add(lit.formula.predicate)  # type: ignore[union-attr]
    guarded = {t for t in prog.tasks.values() if any(p in preds for m in t.methods for p, _ in m.deletes)}
    if not guarded:
        return alternatives
    relations = prog.state.relations

    def undoes(alt: tuple[CMethod, tuple[str, ...]]) -> int:
        method, b = alt
        n = 0
        for pred, template in method.deletes:
            if pred not in preds:
                continue
            # None: bound below the method (or a late binding not made yet), so any value
            pattern = [None if t is None else (b[t] if t.__class__ is int else t[0]) for t in template]  # type: ignore[index]
            if None in pattern:
                continue  # partly unknown: it might delete any of many facts, which says little
            fact = tuple(pattern)
            if fact in goal_facts and fact in relations[pred].facts:
                n += 1
        return n

    def reordered(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
        if task not in guarded:
            return alternatives(task, args)
        found = list(alternatives(task, args))
        if len(found) > 1:
            found.sort(key=undoes)
        return iter(found)

    return reordered


def _repeats(ctx: tuple | None, task: CTask, args: tuple[str, ...], h: int) -> bool:
    """Whether ``task(args)`` is already open below itself on this branch in the same state (same
    state hash, see ``state.py``)."""
    while ctx is not None:
        if ctx[2] == h and ctx[0] is task and ctx[1] == args:
            return True
        ctx = ctx[5]
    return False


# --- total order ------------------------------------------------------------------------------------
#
# An agenda is a linked list ``(item, rest)``; an item is ``(kind, action-or-task, args, uid, ctx)``
# where ``ctx`` is the decomposition context it was created in:
# ``(task, args, state hash, trail mark, depth, parent ctx)``.


def _total_order(
    prog: Program,
    agenda: Any,
    next_uid: int,
    run: _Run,
    goal: Callable[[], bool] | None,
    alternatives: Alternatives,
    rng: random.Random | None,
) -> Iterator[tuple[list, list]]:
    state = prog.state
    trail = state.trail
    undo = state.undo
    facts_now = _facts_now(prog)
    steps: list = []
    decs: list = []
    stack: list = []
    # Open decompositions of recursive tasks on this branch, (task, args, state hash) -> count, so a
    # cycle is found in O(1) however deep the recursion; `opened` undoes its changes on backtracking.
    open_: dict[tuple, int] = {}
    opened: list[tuple[tuple, int]] = []
    # Search nodes (task, args, state hash, continuation) whose every alternative failed; the same node
    # met again elsewhere fails too. `tried` holds the open ones, by stack height.
    failed: dict[tuple, Any] = {}
    tried: list[tuple] = []
    solutions = 0
    uid = next_uid
    max_depth = run.max_depth
    deadline = run.deadline
    expansions = 0
    try:
        while True:
            if agenda is not None:
                item, rest = agenda
                kind = item[0]
                if kind == PRIMITIVE:
                    if item[1].apply(item[2]):
                        steps.append(item)
                        agenda = rest
                        continue
                elif kind == COMPOUND:
                    expansions += 1
                    if deadline is not None and not expansions & 63 and perf_counter() > deadline:
                        run.timed_out = True
                        return
                    task, args, ctx = item[1], item[2], item[4]
                    depth = ctx[4] + 1 if ctx is not None else 1
                    h = trail[-1][2] if trail else 0
                    after = rest[0][2] if rest is not None and rest[0][0] == _END else rest
                    node = (task, args, h, id(after))
                    if max_depth and depth > max_depth:
                        run.bounded += 1
                    elif task.recursive and (task, args, h) in open_:
                        run.cycles += 1
                    elif node in failed:
                        run.repeats += 1
                    else:
                        mark = len(trail)
                        here = (task, args, h, mark, depth, ctx)
                        alts = alternatives(task, args)
                        stack.append((alts, item, rest, here, mark, len(steps), len(decs), len(opened)))
                        tried.append((len(stack), node, after, solutions, run.bounded))
                elif kind == BIND:
                    expansions += 1
                    choices = _late_choices(item, rest, rng)
                    stack.append((choices, item, rest, None, len(trail), len(steps), len(decs), len(opened)))
                elif kind == _END:
                    key = item[1]
                    n = open_[key] - 1
                    if n:
                        open_[key] = n
                    else:
                        del open_[key]
                    opened.append((key, -1))
                    agenda = rest
                    continue
                else:
                    net = item[1]
                    ready = [j for j, node in enumerate(net) if not node[1]]
                    if len(ready) == 1:
                        agenda = _next_in_sequence(net, ready[0], rest)
                        continue
                    choices = _sequence_choices(net, ready, rest, rng)
                    stack.append((choices, item, rest, None, len(trail), len(steps), len(decs), len(opened)))
            elif goal is None or goal():
                solutions += 1
                yield steps, decs
            # Take the next alternative of the innermost open choice, backtracking as far as needed.
            while stack:
                alts, item, rest, here, mark, n_steps, n_decs, n_opened = stack[-1]
                if len(trail) > mark:
                    undo(mark)
                del steps[n_steps:]
                del decs[n_decs:]
                while len(opened) > n_opened:
                    key, change = opened.pop()
                    n = open_.get(key, 0) - change
                    if n:
                        open_[key] = n
                    else:
                        del open_[key]
                alt = next(alts, None)
                if alt is None:
                    if tried and tried[-1][0] == len(stack):
                        _, node, after, found, bounded = tried.pop()
                        if found == solutions and bounded == run.bounded:
                            if len(failed) > _MAX_FAILED:
                                failed.clear()
                            failed[node] = after  # keeps `after` alive, so its id stays unique
                    stack.pop()
                    continue
                method, b = alt
                if method is None:  # a sequence's next task: ``b`` is the agenda it leads to
                    agenda = b
                    break
                if method is _LATE:  # late bindings: ``b`` is (child uid base, method, bindings, agenda)
                    decs.append((None, b[:2], b[2]))
                    agenda = b[3]
                    break
                if item[3] >= 0:
                    base = uid
                    uid += method.size
                else:
                    base = 0  # the synthetic task of an initial network: its children are the roots
                decs.append((item, method, b, base, facts_now(method, b) if method.complex else None))
                if here[0].recursive:
                    key = here[:3]
                    open_[key] = open_.get(key, 0) + 1
                    opened.append((key, 1))
                    skip = rest[0][2] if rest is not None and rest[0][0] == _END else rest
                    rest = ((_END, key, skip, -1, None), rest)
                agenda = method.expand(b, rest, base, here)
                break
            else:
                return
    except SearchTimeout:
        run.timed_out = True
    finally:
        run.expansions += expansions


# Agenda item closing a recursive task's decomposition: ``(_END, key, next, -1, None)`` where ``next``
# is the first item after it that is not an END (the continuation, found in O(1) however deep).
_END = 3
_MAX_FAILED = 2_000_000  # failed search nodes remembered at most (then forgotten all at once)


_LATE = object()  # marks an alternative that completes a method's late bindings


def _late_choices(item: tuple, rest: Any, rng: random.Random | None) -> Iterator[tuple]:
    """The ways to bind a method's next group of late parameters, each with the agenda it leads to."""
    step, b, uid, ctx = item[1], item[2], item[3], item[4]
    found = step.binder(b)
    if rng is not None:
        found = list(found)
        rng.shuffle(found)
    for full in found:
        yield _LATE, (uid, step.method, full, step.expand(full, rest, uid, ctx))


def _next_in_sequence(net: tuple, j: int, rest: Any) -> Any:
    """The agenda with task ``j`` of a sequence first, then what is left of the sequence, then ``rest``."""
    item = net[j][0]
    left = _without(net, j, item[3])
    return (item, ((SEQUENCE, left, None, -1, None), rest) if left else rest)


def _sequence_choices(net: tuple, ready: list[int], rest: Any, rng: random.Random | None) -> Iterator[tuple]:
    """Which ready task of a sequence goes next (network order, or shuffled)."""
    if rng is not None:
        ready = list(ready)
        rng.shuffle(ready)
    for j in ready:
        yield None, _next_in_sequence(net, j, rest)


# --- partial order ----------------------------------------------------------------------------------
#
# A network is a tuple of ``(item, frozenset of uids of unfinished predecessors)``. Contexts carry three
# more fields: ``[index of first step, step]`` (once the decomposition has started), method, bindings.


def _partial_order(
    prog: Program,
    net: tuple,
    next_uid: int,
    run: _Run,
    goal: Callable[[], bool] | None,
    alternatives: Alternatives,
    rng: random.Random | None,
) -> Iterator[tuple[list, list]]:
    state = prog.state
    trail = state.trail
    undo = state.undo
    facts_now = _facts_now(prog)
    steps: list = []
    decs: list = []
    stack: list = []
    uid = next_uid
    deadline = run.deadline
    expansions = 0
    try:
        while True:
            if net:
                expansions += 1
                if deadline is not None and not expansions & 63 and perf_counter() > deadline:
                    run.timed_out = True
                    return
                choices = _choices(net, state, run, alternatives)
                if rng is not None:
                    choices = _shuffle_choices(choices, rng)
                stack.append((choices, net, len(trail), len(steps), len(decs)))
            elif goal is None or goal():
                yield steps, decs
            while stack:
                choices, net0, mark, n_steps, n_decs = stack[-1]
                if len(trail) > mark:
                    undo(mark)
                del steps[n_steps:]
                del decs[n_decs:]
                advanced = False
                for i, method, b, base in choices:
                    item = net0[i][0]
                    if method is None:
                        opened = _opened(item[4], steps)
                        if opened is not None and item[1].apply(item[2]):
                            for cell in opened:
                                cell[0] = len(steps)
                                cell[1] = item
                            steps.append(item)
                            net = _without(net0, i, item[3])
                            advanced = True
                            break
                        continue
                    decs.append((item, method, b, uid, facts_now(method, b) if method.complex else None))
                    here = (*base, [_NEVER, None], method, b)
                    net = _replace(net0, i, item[3], method.subtasks(b, uid, here), method, uid)
                    uid += method.size
                    advanced = True
                    break
                if advanced:
                    break
                stack.pop()
            else:
                return
    except SearchTimeout:
        run.timed_out = True
    finally:
        run.expansions += expansions


def _choices(net: tuple, state: Any, run: _Run, alternatives: Alternatives) -> Iterator[tuple]:
    """Every way to make progress: apply a ready primitive task, or decompose a ready compound one."""
    trail = state.trail
    for i, (item, preds) in enumerate(net):
        if preds:
            continue
        if item[0] == PRIMITIVE:
            yield i, None, None, None
            continue
        task, args, ctx = item[1], item[2], item[4]
        depth = ctx[4] + 1 if ctx is not None else 1
        h = trail[-1][2] if trail else 0
        if run.max_depth and depth > run.max_depth:
            run.bounded += 1
            continue
        if task.recursive and _repeats(ctx, task, args, h):
            run.cycles += 1
            continue
        base = (task, args, h, len(trail), depth, ctx)
        for m, b in alternatives(task, args):
            yield i, m, b, base


_NEVER = 1 << 62  # the step index of a decomposition that has not started


def _opened(ctx: tuple | None, steps: list) -> list[list] | None:
    """Before a primitive task runs: the decompositions above it that it starts (their first primitive
    step), or ``None`` if one of their preconditions no longer holds. Other tasks may have run since
    such a method was chosen, and its precondition must hold right before its first step."""
    opened = []
    n = len(steps)
    while ctx is not None:
        cell = ctx[6]
        if cell[0] < n and steps[cell[0]] is cell[1]:
            break  # started already, and so has everything above it
        check = ctx[7].check
        if check is not None and not check(ctx[8]):
            return None
        opened.append(cell)
        ctx = ctx[5]
    return opened


def _shuffle_choices(choices: Iterator[tuple], rng: random.Random) -> Iterator[tuple]:
    found = list(choices)
    rng.shuffle(found)
    return iter(found)


def _without(net: tuple, i: int, uid: int) -> tuple:
    """The network after task ``i`` (``uid``) was done."""
    return tuple((it, p - {uid}) if uid in p else (it, p) for j, (it, p) in enumerate(net) if j != i)


def _replace(net: tuple, i: int, uid: int, subs: tuple, method: CMethod, base: int) -> tuple:
    """The network after task ``i`` was decomposed into ``subs``: its successors now follow the subtasks."""
    sinks = frozenset(base + k for k in method.sinks)
    out = []
    for j, (it, p) in enumerate(net):
        if j == i:
            out.extend((s, frozenset(base + k for k in method.preds[n])) for n, s in enumerate(subs))
        elif uid in p:
            out.append((it, (p - {uid}) | sinks))
        else:
            out.append((it, p))
    return tuple(out)


def _facts_now(prog: Program) -> Callable[[CMethod, tuple[str, ...]], tuple[Atom, ...]]:
    """For methods whose preconditions have or/imply/quantifiers: the facts that satisfy them now."""

    def facts(method: CMethod, b: tuple[str, ...]) -> tuple[Atom, ...]:
        env = dict(zip(method.params, b, strict=True))
        found = satisfied_facts(method.method.precondition, env, prog.state, prog.universe) or []
        return tuple(dict.fromkeys(found))

    return facts


# --- one-shot wrappers ------------------------------------------------------------------------------


def plan(
    domain: Domain,
    problem: Problem,
    *,
    strategy: str = "first",
    seed: int | None = None,
    timeout: float | None = None,
    max_depth: int | None = None,
) -> PlanResult:
    """Solve ``problem``: its initial task network from ``:init``, with its goal (if any) at the end."""
    planner = Planner(domain, problem.objects)
    return planner.solve(
        problem.init,
        problem.htn,
        strategy=strategy,
        seed=seed,
        timeout=timeout,
        max_depth=max_depth,
        goal=problem.goal,
        params=problem.htn_params,
    )


def enumerate_plans(
    domain: Domain,
    problem: Problem,
    *,
    limit: int | None = None,
    timeout: float | None = None,
) -> Iterator[Plan]:
    """Every distinct plan of ``problem``, up to ``limit`` plans or ``timeout`` seconds."""
    planner = Planner(domain, problem.objects)
    yield from planner.enumerate(
        problem.init, problem.htn, limit=limit, timeout=timeout, goal=problem.goal, params=problem.htn_params
    )

"""SHOP-style HTN search: forward decomposition with full backtracking over tasks, methods and bindings.

A :class:`Planner` compiles a domain once (see ``program.py``) and then solves many small problems
against it: ``solve`` returns the first plan a strategy finds, ``enumerate`` every distinct plan.
:func:`plan` and :func:`enumerate_plans` are one-shot wrappers for a parsed problem.

Total-order networks are searched depth first on a linked-list agenda; partial-order networks choose
among the tasks with no unfinished predecessor, and that choice is backtracked over too. The state is
mutated in place and restored from its trail on backtracking.

Three things keep recursive domains from running forever, and each is reported as such: ``max_depth``
(nesting of compound tasks, ``Status.BOUND``), ``timeout`` (``Status.TIMEOUT``), and cycle pruning:
a compound task re-entered with the same arguments in the same state below itself is cut, since the
outer occurrence can already do anything the inner one could (counted in the ``NO_PLAN`` reason).

One Planner runs one search at a time: it owns a single mutable state.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterable, Iterator, Sequence
from time import perf_counter
from typing import Any

import msgspec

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
from services.planner.program import PRIMITIVE, CMethod, CTask, Program

STRATEGIES = ("first", "random")

Alternatives = Callable[[CTask, tuple[str, ...]], Iterator[tuple[CMethod, tuple[str, ...]]]]


class _Run:
    """Limits and counters of one search."""

    __slots__ = ("deadline", "max_depth", "expansions", "cycles", "bounded", "timed_out")

    def __init__(self, timeout: float | None, max_depth: int | None) -> None:
        self.deadline = perf_counter() + timeout if timeout is not None else None
        self.max_depth = max_depth or 0
        self.expansions = 0
        self.cycles = 0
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
        self._epoch = 0
        self.program(self._all_linear)

    def program(self, total_order: bool) -> Program:
        """The domain compiled for total-order (hoisting leading actions) or partial-order search."""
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
        for plan in self._plans(facts, tasks, run, goal, params, rng):
            return PlanResult(Status.SOLVED, plan, "", perf_counter() - start, run.expansions)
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
        for plan in self._plans(facts, tasks, run, goal, params, None):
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
    ) -> Iterator[Plan]:
        network = tasks if isinstance(tasks, TaskNetwork) else _sequence(tasks)
        order = network.linear()
        prog = self.program(self._all_linear and order is not None)
        self._epoch += 1
        epoch = self._epoch
        state = prog.state
        state.reset((a.predicate, a.args) for a in facts)
        goal_test = self._goal(prog, goal) if goal is not None else None
        method_alts = _first if rng is None else _shuffled(rng)
        for roots in self._roots(prog, network, params):
            state.undo(0)
            size = len(roots)
            if prog.total_order:
                position = {s.id: i for i, s in enumerate(network.subtasks)}
                agenda = None
                for sub in reversed(order):  # type: ignore[arg-type]
                    agenda = (roots[position[sub.id]], agenda)
                found = _total_order(prog, agenda, size, run, goal_test, method_alts)
            else:
                found = _partial_order(prog, _network(network, roots), size, run, goal_test, method_alts, rng)
            for steps, decs in found:
                yield build_plan(steps, decs, range(size))
                if self._epoch != epoch:
                    raise RuntimeError("another search ran on this Planner while this one was suspended")
            if run.timed_out:
                return

    def _roots(self, prog: Program, network: TaskNetwork, params: Sequence[Param]) -> Iterator[list[tuple]]:
        """The initial network's task items, once per binding of its variables (usually exactly once)."""
        refs = [prog.ref(s) for s in network.subtasks]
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


def _sequence(tasks: Sequence[Subtask]) -> TaskNetwork:
    """A task list as a total-order network (missing or repeated ids replaced)."""
    subs = tuple(Subtask(f"_t{i}", s.name, s.args, s.pos) for i, s in enumerate(tasks))
    chain = tuple(Ordering(a.id, b.id) for a, b in zip(subs, subs[1:], strict=False))
    return TaskNetwork(subs, chain, ordered=True)


def _network(network: TaskNetwork, roots: list[tuple]) -> tuple:
    """The initial partial-order network: (item, uids of unfinished predecessors) per task."""
    uid = {s.id: i for i, s in enumerate(network.subtasks)}
    preds = network.predecessors()
    return tuple(
        (roots[i], frozenset(uid[p] for p in preds[s.id] if p in uid)) for i, s in enumerate(network.subtasks)
    )


def _failure(run: _Run, timeout: float | None, max_depth: int | None, seconds: float) -> PlanResult:
    if run.timed_out:
        return PlanResult(Status.TIMEOUT, None, f"no plan found within {timeout} s", seconds, run.expansions)
    if run.bounded:
        reason = f"depth bound {max_depth} reached on {run.bounded} branches; no plan within the bound"
        return PlanResult(Status.BOUND, None, reason, seconds, run.expansions)
    reason = "search space exhausted"
    if run.cycles:
        reason += f" ({run.cycles} branches pruned as cycles)"
    return PlanResult(Status.NO_PLAN, None, reason, seconds, run.expansions)


# --- method choice ----------------------------------------------------------------------------------


def _first(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
    """Methods in file order, each method's bindings in the state's (deterministic) order."""
    for m in task.methods:
        for b in m.match(args):
            yield m, b


def _shuffled(rng: random.Random) -> Alternatives:
    """Every applicable (method, binding) pair of a task, in an order drawn from ``rng``."""

    def alternatives(task: CTask, args: tuple[str, ...]) -> Iterator[tuple[CMethod, tuple[str, ...]]]:
        found = [(m, b) for m in task.methods for b in m.match(args)]
        rng.shuffle(found)
        return iter(found)

    return alternatives


def _repeats(
    ctx: tuple | None, task: CTask, args: tuple[str, ...], h: int, same_since: Callable[[int], bool]
) -> bool:
    """Whether ``task(args)`` is already open below itself on this branch in the very same state."""
    while ctx is not None:
        if ctx[2] == h and ctx[0] is task and ctx[1] == args and same_since(ctx[3]):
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
) -> Iterator[tuple[list, list]]:
    state = prog.state
    trail = state.trail
    undo = state.undo
    same_since = state.same_since
    facts_now = _facts_now(prog)
    steps: list = []
    decs: list = []
    stack: list = []
    uid = next_uid
    max_depth = run.max_depth
    deadline = run.deadline
    expansions = 0
    try:
        while True:
            if agenda is not None:
                item, rest = agenda
                if item[0] == PRIMITIVE:
                    if item[1].apply(item[2]):
                        steps.append(item)
                        agenda = rest
                        continue
                else:
                    expansions += 1
                    if deadline is not None and not expansions & 63 and perf_counter() > deadline:
                        run.timed_out = True
                        return
                    task, args, ctx = item[1], item[2], item[4]
                    depth = ctx[4] + 1 if ctx is not None else 1
                    h = trail[-1][3] if trail else 0
                    if max_depth and depth > max_depth:
                        run.bounded += 1
                    elif task.recursive and _repeats(ctx, task, args, h, same_since):
                        run.cycles += 1
                    else:
                        mark = len(trail)
                        here = (task, args, h, mark, depth, ctx)
                        stack.append(
                            (alternatives(task, args), item, rest, here, mark, len(steps), len(decs))
                        )
            elif goal is None or goal():
                yield steps, decs
            # Take the next alternative of the innermost open choice, backtracking as far as needed.
            while stack:
                alts, item, rest, here, mark, n_steps, n_decs = stack[-1]
                if len(trail) > mark:
                    undo(mark)
                del steps[n_steps:]
                del decs[n_decs:]
                alt = next(alts, None)
                if alt is None:
                    stack.pop()
                    continue
                method, b = alt
                decs.append((item, method, b, uid, facts_now(method, b) if method.complex else None))
                agenda = method.expand(b, rest, uid, here)
                uid += method.size
                break
            else:
                return
    finally:
        run.expansions += expansions


# --- partial order ----------------------------------------------------------------------------------
#
# A network is a tuple of ``(item, frozenset of uids of unfinished predecessors)``.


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
                for i, method, b, here in choices:
                    item = net0[i][0]
                    if method is None:
                        if item[1].apply(item[2]):
                            steps.append(item)
                            net = _without(net0, i, item[3])
                            advanced = True
                            break
                        continue
                    decs.append((item, method, b, uid, facts_now(method, b) if method.complex else None))
                    net = _replace(net0, i, item[3], method.subtasks(b, uid, here), method, uid)
                    uid += method.size
                    advanced = True
                    break
                if advanced:
                    break
                stack.pop()
            else:
                return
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
        h = trail[-1][3] if trail else 0
        if run.max_depth and depth > run.max_depth:
            run.bounded += 1
            continue
        if task.recursive and _repeats(ctx, task, args, h, state.same_since):
            run.cycles += 1
            continue
        here = (task, args, h, len(trail), depth, ctx)
        for m, b in alternatives(task, args):
            yield i, m, b, here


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

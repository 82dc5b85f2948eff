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
restored from its trail on backtracking. A domain whose actions have no effects (the behaviour models)
is searched by walking its task tree instead (``treewalk.py``): same first plans, far less work.

Method choice: ``first`` takes methods in file order and bindings in the state's (deterministic) order;
when the problem has a goal, alternatives that may undo goal facts holding now go after the others.
``random`` shuffles the alternatives with a generator seeded by ``seed``.

Recursive domains cannot run forever, and what stopped a search is reported: ``max_depth`` (nesting of
compound tasks, ``Status.BOUND``), ``timeout`` (``Status.TIMEOUT``), cycle pruning and failure memory
(``agenda.py`` says which of their cuts are sound and why); the cuts are counted in the reason.
``Status.NO_PLAN`` (exit 1) is returned only when the search space was exhausted with sound cuts alone,
which proves there is no plan. A search exhausted after a cut that may lose plans is ``Status.BOUND``,
"no plan found under pruning" (exit 3); given a timeout, the planner first searches again without those
cuts, deepening a depth bound round by round (4, 8, 16, ...) until a plan, the deadline, or a round that
exhausts its space without reaching its bound (a proof again).

The time budget, given a timeout: depth first gets ``DEPTH_FIRST_SHARE`` of it. Most problems it
solves, it solves in a fraction of that. When some task has a method that needs fewer actions (TDG-m,
``tdg.py``) than one declared before it, depth first in file order stops at ``FILE_ORDER_SHARE`` and
searches again with each task's methods cheapest first until ``DEPTH_FIRST_SHARE``: a recursion whose
way out is declared last is then left at once (AssemblyHierarchical: the IPC problems up to depth 7
in under a second, none beyond depth 1 in file order). When depth first runs out of its share, greedy
best-first search (``bestfirst.py``) gets the rest, since depth first that has not found a plan by
then is usually stuck under an early wrong choice, which best-first search leaves behind. When depth
first exhausts its space early under unsound cuts, iterative deepening gets the rest instead, as above;
so does it when best-first search exhausts its space early (on a partial-order network that space is
the sequenced one, not every plan: PCP p-pcp02 ends there in a second).
Without a timeout only depth first runs (the behaviour models are walked either way).

One Planner runs one search at a time: it owns a single mutable state.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from time import perf_counter
from typing import Any

import msgspec

from services.planner.agenda import run_agenda
from services.planner.bestfirst import run_bestfirst
from services.planner.choice import cheapest_first, first, protecting, reorders, shuffled
from services.planner.compile import SearchTimeout, conjuncts
from services.planner.draws import Draws, Rng
from services.planner.explain import build_plan
from services.planner.interleave import run_interleaved
from services.planner.limits import Run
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
from services.planner.program import COMPOUND, SEQUENCE, CMethod, CTask, Program
from services.planner.treewalk import walk, walkable

STRATEGIES = ("first", "random")

Alternatives = Callable[[CTask, tuple[str, ...]], Iterator[tuple[CMethod, tuple[str, ...]]]]


class Planner:
    """A domain and its objects compiled once, for many searches over different states and tasks."""

    def __init__(self, domain: Domain, objects: Iterable[Param] = (), *, tree_walk: bool = True) -> None:
        """``tree_walk=False`` keeps an effect-free domain on the agenda search (to compare the two)."""
        self.domain = domain
        self.objects = tuple(objects)
        self._all_linear = all(m.network.linear() is not None for m in domain.methods)
        self._programs: dict[bool, Program] = {}
        self._cache: dict[Any, Any] = {}
        self._networks: dict[Any, tuple[TaskNetwork, tuple[Subtask, ...] | None]] = {}
        self._epoch = 0
        self.program(True)  # the interleaving program is compiled when a search first needs it
        self._walkable = tree_walk and walkable(self.program(True))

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
        rng: Rng | None = None,
    ) -> PlanResult:
        """The first plan ``strategy`` finds: ``first`` tries methods in file order (deterministic),
        ``random`` in an order drawn from ``seed`` (same seed, same plan), or from ``rng`` when given
        (a caller that draws more from the same generator afterwards, such as the wordings)."""
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}; expected one of {', '.join(STRATEGIES)}")
        start = perf_counter()
        run = Run(timeout, max_depth)
        if strategy != "random":
            rng = None
        elif rng is None:
            rng = Draws(seed)
        # Callers that plan a lot hold the cyclic collector off around it (shared/gc_pause.py): the
        # search allocates millions of small acyclic tuples. A library call never flips that switch.
        roots = self._walk_roots(tasks) if self._walkable and goal is None and not params else None
        if roots is not None:
            found = self._walk(facts, roots, run, rng)
        else:
            deadline = run.deadline
            cheap = deadline is not None and rng is None and reorders(self.program(True))
            if deadline is not None:  # depth first gets its share; best first the rest (_best_first)
                share = FILE_ORDER_SHARE if cheap else DEPTH_FIRST_SHARE
                run.deadline = start + share * (deadline - start)
            found = self._first(facts, tasks, run, goal, params, rng)
            if found is None and cheap and run.timed_out:  # the rest of its share: cheapest first
                run.timed_out = False
                run.deadline = start + DEPTH_FIRST_SHARE * (deadline - start)  # type: ignore[operator]
                found = self._first(facts, tasks, run, goal, params, rng, cheap=True)
                if found is None and run.pruned:  # an unsound cut, not a proof: best first next
                    run.timed_out = True
            if found is None and deadline is not None and run.timed_out:
                run.timed_out = False
                run.deadline = deadline
                found = self._best_first(facts, tasks, run, goal, params, rng)
                if found is None and not run.timed_out:  # its space, not every plan, exhausted early
                    found = self._deepen(facts, tasks, run, goal, params, rng, max_depth)
            elif found is None and run.pruned and deadline is not None:
                run.deadline = deadline
                found = self._deepen(facts, tasks, run, goal, params, rng, max_depth)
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
        run = Run(timeout, max_depth)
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
    def _walk_roots(
        self, tasks: Sequence[Subtask] | TaskNetwork
    ) -> list[tuple[CTask, tuple[str, ...]]] | None:
        """The roots of an effect-free tree walk: ground compound tasks in one order (else ``None``)."""
        key = ("walk", tasks if isinstance(tasks, TaskNetwork) else tuple(tasks))
        try:
            return self._cache[key]
        except KeyError:
            pass
        network, order = self._prepared(tasks)
        prog = self.program(True)
        refs = [prog.ref(s) for s in network.subtasks]
        ground = not any(is_var(a) for s in network.subtasks for a in s.args)
        walkable = order == network.subtasks and ground and all(k == COMPOUND for k, _ in refs)
        roots = [(r, s.args) for s, (_, r) in zip(network.subtasks, refs, strict=True)] if walkable else None
        self._cache[key] = roots
        return roots

    def _walk(
        self,
        facts: Iterable[Atom],
        roots: list[tuple[CTask, tuple[str, ...]]],
        run: Run,
        rng: Rng | None,
    ) -> Plan | None:
        prog = self.program(True)
        prog.state.reset([(a.predicate, a.args) for a in facts])
        prog.set_deadline(run.deadline)
        self._epoch += 1  # a suspended agenda search of this Planner is now stale
        return walk(prog, roots, run, rng)

    def _first(
        self,
        facts: Iterable[Atom],
        tasks: Sequence[Subtask] | TaskNetwork,
        run: Run,
        goal: Formula | None,
        params: Sequence[Param],
        rng: Rng | None,
        sound: bool = False,
        cheap: bool = False,
    ) -> Plan | None:
        plans = self._plans(facts, tasks, run, goal, params, rng, sound=sound, cheap=cheap)
        found = next(plans, None)
        plans.close()  # settles the search's counters
        return found

    def _best_first(
        self,
        facts: Iterable[Atom],
        tasks: Sequence[Subtask] | TaskNetwork,
        run: Run,
        goal: Formula | None,
        params: Sequence[Param],
        rng: Rng | None,
    ) -> Plan | None:
        """After a depth-first search that ran out of its share of the time: greedy best-first search
        (``bestfirst.py``) until a plan, the deadline or an exhausted space (no proof, see there)."""
        network, order = self._prepared(tasks)
        prog = self.program(True)
        prog.state.reset([(a.predicate, a.args) for a in facts])
        prog.set_deadline(run.deadline)
        self._epoch += 1
        run.bounded = run.pruned = 0
        goal_test = self._goal(prog, goal) if goal is not None else None
        method_alts = first if rng is None else shuffled(rng)
        if goal is not None:
            method_alts = protecting(method_alts, prog, goal)
        try:
            starts = list(self._starts(prog, network, order, params, False, goal))
        except SearchTimeout:
            run.timed_out = True
            return None
        found = run_bestfirst(prog, starts, run, goal_test, method_alts)
        try:
            branch = next(found, None)
        finally:
            found.close()
        return build_plan(*branch, network.listing()) if branch is not None else None

    def _deepen(
        self,
        facts: Iterable[Atom],
        tasks: Sequence[Subtask] | TaskNetwork,
        run: Run,
        goal: Formula | None,
        params: Sequence[Param],
        rng: Rng | None,
        max_depth: int | None,
    ) -> Plan | None:
        """After a depth-first search that exhausted its space under cycle cuts that may lose plans:
        the same search with only sound cuts, under a depth bound doubled each round, until a plan,
        the deadline, the caller's own bound, or a round that exhausts its space without reaching the
        bound (which proves there is no plan). Complete, where the first search was not: a recursion
        that keeps the state (e.g. a grammar's, as in the PCP domain) is explored level by level."""
        bound = _FIRST_BOUND
        while not run.timed_out:
            run.max_depth = min(bound, max_depth) if max_depth else bound
            found = self._first(facts, tasks, run, goal, params, rng, sound=True)
            if found is not None or not run.bounded or run.max_depth == max_depth:
                return found
            bound *= 2
        return None

    def _plans(
        self,
        facts: Iterable[Atom],
        tasks: Sequence[Subtask] | TaskNetwork,
        run: Run,
        goal: Formula | None,
        params: Sequence[Param],
        rng: Rng | None,
        interleave: bool = False,
        sound: bool = False,
        cheap: bool = False,
    ) -> Iterator[Plan]:
        """Plans in search order. A partial-order problem is first searched *sequenced* (each network's
        tasks run one after another, whole subtree by whole subtree, in any order its ordering allows:
        fast, and every plan it finds is valid), then, if that finds nothing, with every interleaving.
        ``interleave`` skips the sequenced phase (enumeration needs every interleaving anyway);
        ``sound`` makes only the cuts that cannot lose a plan (``agenda.py``, "Cycles"); ``cheap`` tries
        each task's methods cheapest first (``choice.cheapest_first``) instead of in file order."""
        network, order = self._prepared(tasks)
        initial = [(a.predicate, a.args) for a in facts]
        if self._all_linear and order is not None:
            phases = [False]
        else:
            phases = [True] if interleave else [False, True]
        self._epoch += 1
        epoch = self._epoch
        root = network.listing()  # the root line's order: one the network's ordering allows
        for interleaving in phases:
            run.bounded = run.pruned = 0  # what the last phase cut decides what its failure proves
            prog = self.program(not interleaving)
            prog.state.reset(initial)
            prog.set_deadline(run.deadline)
            goal_test = self._goal(prog, goal) if goal is not None else None
            method_alts = first if rng is None else shuffled(rng)
            if cheap:
                method_alts = cheapest_first(prog)
            if goal is not None:
                method_alts = protecting(method_alts, prog, goal)
            found_any = False
            starts = self._starts(prog, network, order, params, interleaving, goal)
            for start, first_uid in starts:
                prog.state.undo(0)
                if interleaving:
                    found = run_interleaved(prog, start, first_uid, run, goal_test, method_alts, rng, sound)
                else:
                    found = run_agenda(
                        prog,
                        start,
                        first_uid,
                        run,
                        goal_test,
                        method_alts,
                        rng,
                        sound,
                        not (interleave or sound),
                    )
                try:
                    for steps, decs in found:
                        found_any = True
                        yield build_plan(steps, decs, root)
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
        goal: Formula | None = None,
    ) -> Iterator[tuple[Any, int]]:
        """Where a search starts (an agenda or a network) and its first free uid. An agenda search of
        a network with variables starts from one synthetic task that binds them as it goes, trying
        first the values the goal suggests (``_goal_values``)."""
        variables = params or any(is_var(a) for s in network.subtasks for a in s.args)
        if variables and not interleaving:
            key = ("top", id(prog), msgspec.msgpack.encode((network, params, goal)))
            top = self._cache.get(key)
            if top is None:
                first = _goal_values(prog, network, params, goal)
                top = self._cache[key] = prog.top_task(network, params, first)
            yield ((COMPOUND, top, (), -1, _TOP), None), len(network.subtasks)
            return
        for roots in self._roots(prog, network, params, goal):
            if interleaving:
                yield _network(network, roots), len(roots)
            else:
                yield _agenda(network, order, roots), len(roots)

    def _roots(
        self, prog: Program, network: TaskNetwork, params: Sequence[Param], goal: Formula | None = None
    ) -> Iterator[list[tuple]]:
        """The initial network's task items, once per binding of its variables (usually exactly once),
        the values the goal suggests first (``_goal_values``)."""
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
        first = _goal_values(prog, network, declared, goal)
        declared = [
            Param(p.name, prog.universe.ordered(p.type, first[p.name]), p.pos) if p.name in first else p
            for p in declared
        ]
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


def _goal_values(
    prog: Program, network: TaskNetwork, params: Sequence[Param], goal: Formula | None
) -> dict[str, tuple[str, ...]]:
    """For the variables of an initial network, the values to try first: those that a ground goal
    fact names together with a constant argument of the same root task (root task ``(process p0 ?c
    ...)`` and goal fact ``(colour p0 blue)``: ``?c`` tries blue first). Only an order: every value
    is still tried. (Woodworking leaves each part's colour and surfaces open in the network and fixes
    them in the goal; in declaration order the search tried every other colour first.)"""
    if goal is None:
        return {}
    facts = [lit.formula.args for lit in conjuncts(goal) if lit.kind == "pos" and not lit.vars]  # type: ignore[union-attr]
    types = {p.name: p.type for p in params}
    out: dict[str, tuple[str, ...]] = {}
    for sub in network.subtasks:
        constants = {a for a in sub.args if not is_var(a)}
        if not constants:
            continue
        for var in sub.args:
            if not is_var(var) or var in out:
                continue
            members = prog.universe.members(types.get(var, "object"))
            first = dict.fromkeys(
                c
                for args in facts
                if constants.intersection(args)
                for c in args
                if c not in constants and c in members
            )
            if first:
                out[var] = tuple(first)
    return out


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


_FIRST_BOUND = 4  # the depth bound of the first round of iterative deepening
# The share of a timeout the depth-first search gets before best-first search takes over.
DEPTH_FIRST_SHARE = 0.8
FILE_ORDER_SHARE = 0.7  # of that, depth first in file order when cheapest first is another order


def _failure(run: Run, timeout: float | None, max_depth: int | None, seconds: float) -> PlanResult:
    """What a search that found nothing proves: ``NO_PLAN`` only for a space exhausted with sound cuts
    alone and no bound reached; otherwise the limit or the pruning that stopped it (exit status 3)."""
    cuts = [f"{run.pruned} branches cut as cycles with other tasks pending"] if run.pruned else []
    cuts += [f"{run.cycles} as exact repeats of an open search node"] if run.cycles else []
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
    if run.pruned:
        reason = f"no plan found under pruning{pruned}; a plan may exist (a timeout lets the search deepen)"
        return PlanResult(Status.BOUND, None, reason, seconds, run.expansions)
    return PlanResult(Status.NO_PLAN, None, f"search space exhausted{pruned}", seconds, run.expansions)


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

"""Greedy best-first progression search over task networks, guided by a task-decomposition-graph heuristic.

When it is used: a problem given a timeout whose depth-first search (``agenda.py``, then
``interleave.py``; in file order, then cheapest first) used up its share of the time without a plan
(``search.py`` splits the budget). Never for the behaviour models (they are walked, ``treewalk.py``)
nor for a search without a timeout.

Why it exists: depth-first search commits to its first choices. When an early choice (which vehicle,
which block to move, which method of a task) leads into a large subtree without a plan, it searches
that whole subtree before it reconsiders, and with a 10 s limit it never does. Best-first search keeps
every open node and expands the one that looks closest to a plan, so a bad early choice is left as soon
as something else looks better. This is the search mode of the strongest HTN planners of the IPC
(PANDA's progression search, Höller et al. 2018 and 2020), with their simplest heuristic:

*TDG-m* (Bercher et al. 2017): the minimum number of primitive actions a task needs, over all its
decompositions, worked out once per compiled domain, bottom-up over the task decomposition graph (a
fixpoint, since tasks are recursive; ``tdg.py``). The heuristic of a search node is the sum over its open tasks. It
reads no state and ignores method preconditions, so it never overestimates what a task needs; a task
with no finite decomposition (none that reaches only primitive actions) makes its node a dead end, a cut
that loses nothing.

A *search node* is a state and a task network, the network as the agenda engine's linked list
(``program.py`` names the items), so the same compiled methods, late bindings and sequenced partial-order
networks are used; actions at the head are applied at once (no choice there). Nodes are ordered by
heuristic, then by fewer actions so far (equal estimates: the shorter plan), then first created. The
state of a node is kept as its difference from the initial state (facts added and deleted), loaded into
the program's one mutable state before the node is expanded. A *visited set* holds every node met, by
state hash (``state.py``) and the network's tasks and arguments: a node met again is not searched again
(it has the same completions), which also ends the loops of recursive tasks that do not change the
state. An exhausted space is reported as "no plan found under pruning", never as a proof: a
partial-order network is searched sequenced here (each network's tasks one whole subtree after another,
as the agenda engine's first phase), which is not every plan, and on a total-order network the
completeness of this search is argued but not yet tested against a solvable instance the others miss.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterator
from time import perf_counter
from typing import Any

from services.planner.choice import Alternatives
from services.planner.compile import SearchTimeout
from services.planner.explain import facts_now
from services.planner.interleave import without
from services.planner.limits import Run
from services.planner.program import BIND, COMPOUND, CTX_DEPTH, PRIMITIVE, SEQUENCE, Program
from services.planner.state import Relation
from services.planner.tdg import INFINITE, costs_of


def run_bestfirst(
    prog: Program,
    starts: list[tuple[Any, int]],
    run: Run,
    goal: Callable[[], bool] | None,
    alternatives: Alternatives,
) -> Iterator[tuple[list, list]]:
    """The first plan of best-first search from ``starts`` (agendas with their first free uid), as
    ``agenda.run_agenda`` yields plans (steps and decomposition records). Sets ``run.timed_out`` on the
    deadline, ``run.pruned`` on an exhausted space, ``run.bounded`` when the depth bound cut a node."""
    state = prog.state
    trail = state.trail
    undo = state.undo
    relations = state.relations
    facts_of = facts_now(prog)
    costs = costs_of(prog)
    task_cost = costs.of_task
    method_cost = costs.method
    max_depth = run.max_depth
    deadline = run.deadline
    initial = {(rel, f) for rel in relations.values() for f in rel.facts}
    visited: set = set()
    heap: list = []
    counter = 0
    expansions = 0
    # A node: [agenda, next uid, parent node, steps, decs, actions so far, estimate, delta], where
    # steps/decs are what was added on the way from the parent and delta {(relation, fact): present}
    # is the state as a difference from the initial one, worked out when the node is expanded (the
    # open nodes, most of them, keep only the few steps that lead to them from their parent).
    loaded: Any = None  # the node whose state is in ``state``

    def load(delta: dict) -> None:
        undo(0)
        for (rel, fact), present in delta.items():
            if present:
                rel.add(fact)
            else:
                rel.delete(fact)

    def delta_after(delta: dict, mark: int) -> dict:
        if len(trail) == mark:
            return delta
        out = dict(delta)
        for fn, fact, _ in trail[mark:]:
            key = (fn.__self__, fact)
            present = fn.__func__ is _REMOVE  # undone by removing: the change added it
            if (key in initial) == present:
                out.pop(key, None)
            else:
                out[key] = present
        return out

    def settle(agenda: Any, h: float, steps: list) -> tuple[Any, float, bool]:
        """Apply the actions at the head of ``agenda``; False if one is not applicable."""
        while agenda is not None:
            item = agenda[0]
            if item[0] != PRIMITIVE:
                break
            if not item[1].apply(item[2]):
                return agenda, h, False
            steps.append(item)
            agenda = agenda[1]
            h -= 1
        return agenda, h, True

    def push(node: list) -> None:
        nonlocal counter
        h = node[6]
        if h == INFINITE:
            return  # a task with no decomposition into actions: a dead end
        key = (trail[-1][2] if trail else 0, hash(_signature(node[0])))
        if key in visited:
            run.repeats += 1
            return
        visited.add(key)
        counter += 1
        heapq.heappush(heap, (h, node[5], counter, node))

    try:
        for agenda, uid in starts:
            undo(0)
            h = 0.0
            cell = agenda
            while cell is not None:
                h += costs.of_item(cell[0])
                cell = cell[1]
            steps: list = []
            agenda, h, ok = settle(agenda, h, steps)
            if ok and agenda is None:
                if goal is None or goal():
                    yield _path([None, uid, None, steps, [], 0, 0, None])
                    return
            elif ok:
                push([agenda, uid, None, steps, [], len(steps), h, delta_after({}, 0)])
        while heap:
            node = heapq.heappop(heap)[3]
            agenda, uid, parent, node_steps, _, g, h, delta = node
            expansions += 1
            if deadline is not None and not expansions & 63 and perf_counter() > deadline:
                run.timed_out = True
                return
            if delta is None:  # from the parent's state (expanded before), its steps applied again
                if loaded is not parent:
                    load(parent[7])
                start = len(trail)
                for step in node_steps:
                    step[1].apply(step[2])
                delta = node[7] = delta_after(parent[7], start)
            elif loaded is not node:
                load(delta)
            loaded = node
            mark = len(trail)
            item, rest = agenda
            kind, ref, args, item_uid, ctx = item
            children: list = []  # (agenda, estimate, uid, decs)
            if kind == COMPOUND:
                depth = ctx[CTX_DEPTH] + 1 if ctx is not None else 1
                if max_depth and depth > max_depth:
                    run.bounded += 1
                    continue
                here = (ref, args, 0, 0, depth, ctx)
                base_h = h - task_cost(ref)
                for method, b in list(alternatives(ref, args)):
                    if item_uid >= 0:
                        base, next_uid = uid, uid + method.size
                    else:
                        base, next_uid = 0, uid  # the synthetic root: its children are the roots
                    rec = (item, method, b, base, facts_of(method, b) if method.complex else None)
                    children.append(
                        (method.expand(b, rest, base, here), base_h + method_cost[method], next_uid, [rec])
                    )
            elif kind == BIND:
                _, step, b, base, bctx = item
                for full in list(step.binder(b)):
                    rec = (None, (base, step.method), full)
                    children.append((step.expand(full, rest, base, bctx), h, uid, [rec]))
            elif kind == SEQUENCE:
                net = ref
                for j, (it, preds) in enumerate(net):
                    if not preds:
                        left = without(net, j, it[3])
                        nxt = (it, ((SEQUENCE, left, None, -1, None), rest) if left else rest)
                        children.append((nxt, h, uid, []))
            else:
                raise AssertionError(f"unexpected item kind {kind} at the head of a best-first node")
            for child, child_h, child_uid, decs in children:
                steps = []
                child, child_h, ok = settle(child, child_h, steps)
                if ok and child is None:
                    if goal is None or goal():
                        yield _path([None, child_uid, node, steps, decs, 0, 0, None])
                        return
                elif ok:
                    push([child, child_uid, node, steps, decs, g + len(steps), child_h, None])
                if len(trail) > mark:
                    undo(mark)
        run.pruned += 1  # exhausting this space is not offered as a proof (see the docstring)
    except SearchTimeout:
        run.timed_out = True
    finally:
        run.expansions += expansions


_REMOVE = Relation.remove


def _signature(agenda: Any) -> tuple:
    """What decides a node's completions besides the state: its tasks and arguments in order (uids and
    contexts only name the plan's records)."""
    out = []
    while agenda is not None:
        kind, ref, args, _, _ = agenda[0]
        if kind == SEQUENCE:
            uids = {it[3]: k for k, (it, _) in enumerate(ref)}
            out.append(
                (SEQUENCE, tuple((it[1], it[2], tuple(sorted(uids[p] for p in preds))) for it, preds in ref))
            )
        else:
            out.append((ref, args))
        agenda = agenda[1]
    return tuple(out)


def _path(node: Any) -> tuple[list, list]:
    """The steps and decomposition records from the start to ``node``."""
    parts = []
    while node is not None:
        parts.append(node)
        node = node[2]
    steps: list = []
    decs: list = []
    for n in reversed(parts):
        steps.extend(n[3])
        decs.extend(n[4])
    return steps, decs

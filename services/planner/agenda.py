"""Depth-first search on an agenda: a linked list ``(item, rest)`` of the tasks still to do.

An item is ``(kind, action-or-task, args, uid, ctx)`` where ``ctx`` is the decomposition context it was
created in: ``(task, args, state hash, trail mark, depth, parent ctx)``. Besides actions and compound
tasks the agenda holds SEQUENCE items (a partial-order network whose tasks run one after another, in
any order its ordering allows), BIND items (a method's late parameters, bound right before the subtask
that first uses them) and END items (closing a recursive task's decomposition, for cycle detection).

The loop is one long function on purpose: it is the hot path, and locals and inline code are what make
CPython fast; calls are kept for what runs rarely.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from time import perf_counter
from typing import Any

from services.planner.choice import Alternatives
from services.planner.compile import SearchTimeout
from services.planner.draws import Rng
from services.planner.explain import facts_now
from services.planner.interleave import without
from services.planner.limits import Run
from services.planner.program import BIND, COMPOUND, PRIMITIVE, SEQUENCE, Program


def run_agenda(
    prog: Program,
    agenda: Any,
    next_uid: int,
    run: Run,
    goal: Callable[[], bool] | None,
    alternatives: Alternatives,
    rng: Rng | None,
) -> Iterator[tuple[list, list]]:
    state = prog.state
    trail = state.trail
    undo = state.undo
    facts_of = facts_now(prog)
    steps: list = []
    decs: list = []
    stack: list = []
    # Open decompositions of recursive tasks on this branch, (task, args, state hash) -> [count, depth
    # of the outermost], so a cycle is found in O(1) however deep the recursion; `opened` undoes its
    # changes on backtracking.
    open_: dict[tuple, list[int]] = {}
    opened: list[tuple[tuple, int, int]] = []
    # Search nodes (task, args, state hash, continuation) whose every alternative failed; the same node
    # met again elsewhere fails too. `tried` holds the open ones, by stack height. Every occurrence of
    # a node lies below the same ancestors down to the outermost node of the tail chain that ends in
    # its continuation (depth `x0`); a failure that a cycle cut against an ancestor between that one and
    # the node helped to cause depends on the path, so it is not remembered. `cuts` holds the depths of
    # the ancestors that cycle cuts below the open choice were made against.
    failed: dict[tuple, Any] = {}
    tried: list[tuple] = []
    cuts: set[int] | None = None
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
                        outer = open_[(task, args, h)][1]
                        if cuts is None:
                            cuts = {outer}
                        else:
                            cuts.add(outer)
                    elif node in failed:
                        run.repeats += 1
                    else:
                        mark = len(trail)
                        here = (task, args, h, mark, depth, ctx)
                        alts = alternatives(task, args)
                        stack.append((alts, item, rest, here, mark, len(steps), len(decs), len(opened)))
                        x0 = rest[0][3] if rest is not None and rest[0][0] == _END else depth
                        tried.append((len(stack), node, after, solutions, run.bounded, cuts, depth, x0))
                        cuts = None
                elif kind == BIND:
                    expansions += 1
                    choices = _late_choices(item, rest, rng)
                    stack.append((choices, item, rest, None, len(trail), len(steps), len(decs), len(opened)))
                elif kind == _END:
                    key = item[1]
                    entry = open_[key]
                    opened.append((key, -1, entry[1]))
                    entry[0] -= 1
                    if not entry[0]:
                        del open_[key]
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
                    key, change, outer = opened.pop()
                    entry = open_.get(key)
                    if entry is None:
                        open_[key] = [1, outer]  # undoing the close of the last open occurrence
                    else:
                        entry[0] -= change
                        if not entry[0]:
                            del open_[key]
                alt = next(alts, None)
                if alt is None:
                    if tried and tried[-1][0] == len(stack):
                        _, node, after, found, bounded, saved, depth, x0 = tried.pop()
                        safe = cuts is None or not any(x0 < d < depth for d in cuts)
                        if safe and found == solutions and bounded == run.bounded:
                            if len(failed) > _MAX_FAILED:
                                failed.clear()
                            failed[node] = after  # keeps `after` alive, so its id stays unique
                        cuts = _merge_cuts(saved, cuts, depth)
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
                decs.append((item, method, b, base, facts_of(method, b) if method.complex else None))
                if here[0].recursive:
                    key = here[:3]
                    entry = open_.get(key)
                    if entry is None:
                        open_[key] = [1, here[4]]
                    else:
                        entry[0] += 1
                    opened.append((key, 1, here[4]))
                    if rest is not None and rest[0][0] == _END:
                        rest = ((_END, key, rest[0][2], rest[0][3], None), rest)
                    else:
                        rest = ((_END, key, rest, here[4], None), rest)
                agenda = method.expand(b, rest, base, here)
                break
            else:
                return
    except SearchTimeout:
        run.timed_out = True
    finally:
        run.expansions += expansions


# Agenda item closing a recursive task's decomposition: ``(_END, key, next, x0, None)`` where ``next``
# is the first item after it that is not an END (the continuation, found in O(1) however deep) and
# ``x0`` the depth of the outermost decomposition of the tail chain that ends in that continuation.
_END = 3
_MAX_FAILED = 2_000_000  # failed search nodes remembered at most (then forgotten all at once)


def _merge_cuts(outer: set[int] | None, inner: set[int] | None, depth: int) -> set[int] | None:
    """The cut depths an enclosing choice inherits from a finished one at ``depth``: only those above
    it (the others were ancestors inside the finished subtree)."""
    if not inner:
        return outer
    above = {d for d in inner if d < depth}
    if not above:
        return outer
    return above if outer is None else outer | above


_LATE = object()  # marks an alternative that completes a method's late bindings


def _late_choices(item: tuple, rest: Any, rng: Rng | None) -> Iterator[tuple]:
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
    left = without(net, j, item[3])
    return (item, ((SEQUENCE, left, None, -1, None), rest) if left else rest)


def _sequence_choices(net: tuple, ready: list[int], rest: Any, rng: Rng | None) -> Iterator[tuple]:
    """Which ready task of a sequence goes next (network order, or shuffled)."""
    if rng is not None:
        ready = list(ready)
        rng.shuffle(ready)
    for j in ready:
        yield None, _next_in_sequence(net, j, rest)

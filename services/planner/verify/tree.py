"""The decomposition checks: ``root`` against the initial task network, and each decomposition line
against its method (task, binding, subtasks, ordering, constraints, precondition, recorded bindings)."""

from __future__ import annotations

from collections.abc import Sequence

from services.planner.model import Formula, Method, Param, TaskNetwork
from services.planner.plan import Decomposition
from services.planner.verify.conditions import condition_failure
from services.planner.verify.context import Context
from services.planner.verify.matching import Match, fit, unify
from services.planner.verify.reasons import label
from services.planner.verify.semantics import Binding, State
from services.planner.verify.signatures import task_of
from services.planner.verify.windows import Spans, Window
from services.planner.verify.world import World

ROOT = "root (the initial task network)"


class TreeCheck:
    """Checks the tree's lines, which must come parents first: a parent settling on how its line
    fits its method is what gives its children their spans."""

    def __init__(self, ctx: Context, states: Sequence[State]) -> None:
        self.ctx, self.states = ctx, states
        self.spans = Spans(ctx)

    def check_root(self, roots: tuple[int, ...]) -> None:
        """Check that the initial tasks ``roots`` are an instance of the initial task network."""
        if any(r not in self.ctx.nodes for r in roots):
            return  # reported as unknown ids
        htn, params = self.ctx.problem.htn, self.ctx.problem.htn_params
        matches = self._fit(None, ROOT, htn, params, {}, roots)
        if matches:
            whole = self.spans.whole()
            self._settle(None, ROOT, htn, params, [("constraints", htn.constraints)], matches, whole, whole)

    def check_line(self, d: Decomposition) -> None:
        """Check one decomposition line against the method it names."""
        method = self._method_of(d)
        if method is None:
            return
        where = f"{label(d)} -> {method.name}"
        types = {p.name: p.type for p in method.params}
        binding, reason = unify(self.ctx.world, method.task_args, d.args, {}, types)
        if binding is None:
            task = " ".join((method.task, *method.task_args))
            self.ctx.report(d.id, f"{where}: the arguments do not fit the method's task ({task}): {reason}")
            return
        network = method.network
        matches = self._fit(d, where, network, method.params, binding, d.children)
        if matches:
            conditions = [("constraints", network.constraints), ("precondition", method.precondition)]
            window, span = self.spans.check_point(d.id), self.spans.span(d.id)
            self._settle(d, where, network, method.params, conditions, matches, window, span)

    def _method_of(self, d: Decomposition) -> Method | None:
        """The line's method, if its task is a compound task of the domain that the method decomposes."""
        if task_of(self.ctx, d) is None:
            return None
        method = self.ctx.methods.get(d.method)
        if method is None:
            self.ctx.report(d.id, f"{label(d)}: unknown method '{d.method}'")
            return None
        if method.task != d.task:
            self.ctx.report(d.id, f"{label(d)}: method {method.name} decomposes {method.task}, not {d.task}")
            return None
        return method

    def _fit(
        self,
        line: Decomposition | None,
        where: str,
        network: TaskNetwork,
        params: Sequence[Param],
        binding: Binding,
        children: Sequence[int],
    ) -> list[Match]:
        """The ways ``children`` fit ``network`` (see :func:`~.matching.fit`); reports why if none does."""
        matches, misfit = fit(self.ctx, where, network, params, binding, children)
        if not matches and misfit:
            self.ctx.report(line.id if line else None, misfit)
        return matches

    def _settle(
        self,
        line: Decomposition | None,
        where: str,
        network: TaskNetwork,
        params: Sequence[Param],
        conditions: Sequence[tuple[str, Formula]],
        matches: Sequence[Match],
        window: Window,
        span: Window,
    ) -> None:
        """Settle on the first match under which ``conditions`` can hold in ``window`` and give its
        children their spans within ``span``; if none can, report the first failure."""
        failure = ""
        for match in matches:
            free = [p for p in params if p.name not in match.binding]
            reason = self._failure(line, where, conditions, match, free, window)
            if reason is None:
                if line is not None:
                    _check_hint(self.ctx, line, match)
                self.spans.set_children(network, match.children, span)
                return
            failure = failure or reason
        self.spans.set_children(network, matches[0].children, span)  # so the tasks below are still checked
        self.ctx.report(line.id if line else None, failure)

    def _failure(
        self,
        line: Decomposition | None,
        where: str,
        conditions: Sequence[tuple[str, Formula]],
        match: Match,
        free: Sequence[Param],
        window: Window,
    ) -> str | None:
        """Why ``conditions`` cannot hold under ``match`` (see :func:`~.conditions.condition_failure`)."""
        hint = _hint(self.ctx.world, line, free) if line is not None else None
        if hint is not None:
            hinted = {**match.binding, **hint}
            if condition_failure(self.ctx, self.states, where, conditions, hinted, [], window) is None:
                return None
        return condition_failure(self.ctx, self.states, where, conditions, match.binding, free, window)


def _hint(world: World, line: Decomposition, free: Sequence[Param]) -> Binding | None:
    """The planner's recorded values (JSON plans) for the ``free`` variables, if it recorded a typed
    value for each: tried first, being cheap and usually right."""
    hint = {p.name: line.bindings[p.name] for p in free if p.name in line.bindings}
    if not free or len(hint) != len(free) or not all(world.has_type(hint[p.name], p.type) for p in free):
        return None
    return hint


def _check_hint(ctx: Context, line: Decomposition, match: Match) -> None:
    """The planner's recorded bindings must agree with what the line itself fixes."""
    for var, value in sorted(line.bindings.items()):
        fixed = match.binding.get(var)
        if fixed is not None and fixed != value:
            ctx.report(
                line.id, f"{label(line)}: recorded binding {var} = {value}, but the line gives {fixed}"
            )

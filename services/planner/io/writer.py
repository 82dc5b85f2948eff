"""Write the model back out as standard, readable IPC-style HDDL (the inverse of the parser).

One declaration per block, two-space indentation, keywords in lower case, names as they are. A task
network whose ordering fixes one sequence is written as ``:ordered-subtasks`` in that sequence; any other
network as ``:subtasks`` plus ``:ordering``. Parsing the output gives back the same model, up to source
positions and up to how a total order was spelled.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from services.planner.model import (
    TRUE,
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
    Ordering,
    Param,
    Predicate,
    Problem,
    Subtask,
    Task,
    TaskNetwork,
    TypeDecl,
    When,
)

INDENT = "  "


def write_domain(domain: Domain) -> str:
    """The domain as one HDDL file."""
    blocks = [
        _requirements(domain.requirements),
        _types(domain.types),
        _typed_section(":constants", domain.constants),
        _predicates(domain.predicates),
        # Task signatures are one line each: listed together, they read as a table of contents.
        "\n".join(_task(t) for t in domain.tasks),
        *(_method(m) for m in domain.methods),
        *(_action(a) for a in domain.actions),
    ]
    return _define(f"(domain {domain.name})", blocks)


def write_problem(problem: Problem) -> str:
    """The problem as one HDDL file."""
    blocks = [
        f"(:domain {problem.domain})",
        _requirements(problem.requirements),
        _typed_section(":objects", problem.objects),
        _htn(problem),
        _init(problem.init),
        _goal(problem.goal),
    ]
    return _define(f"(problem {problem.name})", blocks)


def _define(head: str, blocks: Iterable[str]) -> str:
    body = "\n\n".join(_indent(b) for b in blocks if b)
    return f"(define {head}\n{body}\n)\n"


def _indent(text: str, levels: int = 1) -> str:
    pad = INDENT * levels
    return "\n".join(pad + line if line else line for line in text.splitlines())


# --- declarations ---------------------------------------------------------------------------------


def _requirements(requirements: Sequence[str]) -> str:
    return f"(:requirements {' '.join(requirements)})" if requirements else ""


def _type_ref(parents: Sequence[str]) -> str:
    return parents[0] if len(parents) == 1 else f"(either {' '.join(parents)})"


def _types(types: Sequence[TypeDecl]) -> str:
    if not types:
        return ""
    lines = []
    for parents, names in _runs((t.parents, t.name) for t in types):
        # Always typed: bare names are not `object` when a `- type` follows them, they take that type.
        lines.append(" ".join(names) + f" - {_type_ref(parents)}")
    return _section(":types", lines)


def _typed_section(keyword: str, items: Sequence[Param]) -> str:
    if not items:
        return ""
    lines = [" ".join(names) + f" - {t}" for t, names in _runs((p.type, p.name) for p in items)]
    return _section(keyword, lines)


def _runs(pairs: Iterable[tuple[object, str]]) -> list[tuple[object, list[str]]]:
    """Group consecutive names that share a type, keeping their order (``a b - t`` rather than two lines)."""
    runs: list[tuple[object, list[str]]] = []
    for key, name in pairs:
        if runs and runs[-1][0] == key and len(runs[-1][1]) < 8:
            runs[-1][1].append(name)
        else:
            runs.append((key, [name]))
    return runs


def _section(keyword: str, lines: Sequence[str]) -> str:
    return f"({keyword}\n" + "\n".join(INDENT + line for line in lines) + ")"


def _params(params: Sequence[Param]) -> str:
    # A parameter typed `(either a b)` carries that very text as its type, so it is written as it is.
    return "(" + " ".join(f"{p.name} - {p.type}" for p in params) + ")"


def _predicates(predicates: Sequence[Predicate]) -> str:
    if not predicates:
        return ""
    return _section(
        ":predicates", [_call(p.name, [f"{x.name} - {x.type}" for x in p.params]) for p in predicates]
    )


def _task(task: Task) -> str:
    return f"(:task {task.name} :parameters {_params(task.params)})"


def _method(method: Method) -> str:
    lines = [
        f"(:method {method.name}",
        f"{INDENT}:parameters {_params(method.params)}",
        f"{INDENT}:task {_call(method.task, method.task_args)}",
    ]
    if method.precondition != TRUE:
        lines.append(f"{INDENT}:precondition {_formula(method.precondition)}")
    lines.extend(INDENT + line for line in _network(method.network))
    return "\n".join(lines) + ")"


def _action(action: Action) -> str:
    lines = [f"(:action {action.name}", f"{INDENT}:parameters {_params(action.params)}"]
    if action.precondition != TRUE:
        lines.append(f"{INDENT}:precondition {_formula(action.precondition)}")
    if action.effect != AndEffect():
        lines.append(f"{INDENT}:effect {_effect(action.effect)}")
    return "\n".join(lines) + ")"


# --- task networks --------------------------------------------------------------------------------


def _network(network: TaskNetwork) -> list[str]:
    """The keyword lines of a network: ordered subtasks when the order is total, else subtasks + ordering."""
    lines: list[str] = []
    sequence = network.linear() if network.subtasks else ()
    if sequence is not None and _is_chain(network.ordering, sequence):
        lines.append(":ordered-subtasks " + _subtask_list(sequence, named=_needs_ids(sequence)))
    else:
        lines.append(":subtasks " + _subtask_list(network.subtasks, named=_needs_ids(network.subtasks)))
        if network.ordering:
            lines.append(":ordering " + _and([f"(< {o.before} {o.after})" for o in network.ordering]))
    if network.constraints != TRUE:
        lines.append(":constraints " + _formula(network.constraints))
    return lines


def _is_chain(ordering: Sequence[Ordering], sequence: Sequence[Subtask]) -> bool:
    """Whether ``ordering`` says no more than ``sequence`` does (so ``:ordered-subtasks`` loses nothing)."""
    rank = {s.id: i for i, s in enumerate(sequence)}
    return all(o.before in rank and o.after in rank and rank[o.before] < rank[o.after] for o in ordering)


def _needs_ids(sequence: Sequence[Subtask]) -> bool:
    # The parser names unnamed subtasks `_t0, _t1, …` by position; only other ids need writing out.
    return any(s.id != f"_t{i}" for i, s in enumerate(sequence))


def _subtask_list(subtasks: Sequence[Subtask], *, named: bool) -> str:
    if not subtasks:
        return "()"
    calls = [_call(s.name, s.args) for s in subtasks]
    if named:
        calls = [f"({s.id} {c})" for s, c in zip(subtasks, calls, strict=True)]
    if len(calls) == 1:
        # One subtask needs no `and`; `(and (t))` would also read like a subtask named `and`.
        return calls[0]
    return "(and\n" + "\n".join(INDENT * 2 + c for c in calls) + ")"


def _htn(problem: Problem) -> str:
    network = problem.htn
    if not network.subtasks and not problem.htn_params and network.constraints == TRUE:
        return ""
    lines = ["(:htn"]
    if problem.htn_params:
        lines.append(f"{INDENT}:parameters {_params(problem.htn_params)}")
    lines.extend(INDENT + line for line in _network(network))
    return "\n".join(lines) + ")"


def _init(init: Sequence[Atom]) -> str:
    if not init:
        return "(:init)"
    return _section(":init", [_call(a.predicate, a.args) for a in init])


def _goal(goal: Formula | None) -> str:
    return "" if goal is None else f"(:goal {_formula(goal)})"


# --- formulas and effects -------------------------------------------------------------------------


def _call(head: str, args: Sequence[str]) -> str:
    return "(" + " ".join([head, *args]) + ")"


def _and(parts: Sequence[str]) -> str:
    return parts[0] if len(parts) == 1 else "(and " + " ".join(parts) + ")"


def _formula(f: Formula) -> str:
    match f:
        case Atom():
            return _call(f.predicate, f.args)
        case Equal():
            return f"(= {f.left} {f.right})"
        case Not():
            return f"(not {_formula(f.arg)})"
        case And():
            return _junction("and", f.args)
        case Or():
            return _junction("or", f.args)
        case Imply():
            return f"(imply {_formula(f.condition)} {_formula(f.consequence)})"
        case Exists():
            return f"(exists {_params(f.params)} {_formula(f.body)})"
        case Forall():
            return f"(forall {_params(f.params)} {_formula(f.body)})"
    raise TypeError(f"not a formula: {f!r}")


def _junction(keyword: str, args: Sequence[Formula]) -> str:
    # Always spelled out, even with one argument, so that the parse gives back the same tree.
    return "(" + " ".join([keyword, *(_formula(a) for a in args)]) + ")"


def _effect(e: Effect) -> str:
    match e:
        case Literal():
            atom = _formula(e.atom)
            return atom if e.positive else f"(not {atom})"
        case AndEffect():
            return "(" + " ".join(["and", *(_effect(a) for a in e.args)]) + ")"
        case ForallEffect():
            return f"(forall {_params(e.params)} {_effect(e.body)})"
        case When():
            return f"(when {_formula(e.condition)} {_effect(e.body)})"
    raise TypeError(f"not an effect: {e!r}")

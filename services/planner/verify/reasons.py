"""Formulas and plan lines in words, for the verifier's messages: HDDL text, and why a formula is false."""

from __future__ import annotations

from collections.abc import Mapping

from services.planner.model import And, Atom, Equal, Exists, Forall, Formula, Imply, Not, Or
from services.planner.plan import Decomposition, Step
from services.planner.verify.semantics import State, fact, ground, holds, quantified
from services.planner.verify.world import World


def show(formula: Formula, binding: Mapping[str, str] | None = None) -> str:
    """``formula`` in HDDL syntax, with the variables ``binding`` fixes replaced by their values."""
    b = binding or {}
    match formula:
        case Atom():
            return "(" + " ".join(fact(formula, b)) + ")"
        case Equal(left=left, right=right):
            return f"(= {ground(left, b)} {ground(right, b)})"
        case Not(arg=arg):
            return f"(not {show(arg, b)})"
        case And(args=args) | Or(args=args):
            word = "and" if isinstance(formula, And) else "or"
            return f"({' '.join((word, *(show(a, b) for a in args)))})"
        case Imply(condition=condition, consequence=consequence):
            return f"(imply {show(condition, b)} {show(consequence, b)})"
        case Exists(params=params, body=body) | Forall(params=params, body=body):
            word = "exists" if isinstance(formula, Exists) else "forall"
            # A quantifier's own variables shadow any outer value of the same name.
            inner = {k: v for k, v in b.items() if k not in {p.name for p in params}}
            return f"({word} ({' '.join(f'{p.name} - {p.type}' for p in params)}) {show(body, inner)})"
    return repr(formula)


def why_false(world: World, formula: Formula, state: State, binding: Mapping[str, str]) -> str:
    """A short reason why ``formula`` is false: its first false conjunct, or a counterexample."""
    match formula:
        case And(args=args):
            for a in args:
                if not holds(world, a, state, binding):
                    return why_false(world, a, state, binding)
        case Not(arg=Atom() as atom):
            return f"{show(atom, binding)} is true"
        case Forall(params=params, body=body):
            for b in quantified(world, params, dict(binding)):
                if not holds(world, body, state, b):
                    values = ", ".join(f"{p.name} = {b[p.name]}" for p in params)
                    return f"for {values}: {why_false(world, body, state, b)}"
    return f"{show(formula, binding)} is false"


def label(node: Step | Decomposition) -> str:
    """A plan line as messages name it: its id and what it says."""
    if isinstance(node, Step):
        return f"step {node.id} ({' '.join((node.name, *node.args))})"
    return f"task {node.id} ({' '.join((node.task, *node.args))})"


def count(n: int, noun: str) -> str:
    """``n noun``, the noun in the plural unless ``n`` is 1."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def sub_name(ident: str, index: int) -> str:
    """A subtask as messages name it: its id, or its 1-based place if the parser made the id up."""
    return str(index + 1) if ident == f"_t{index}" else ident

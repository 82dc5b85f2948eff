"""Formulas and effects over a ground state: whether a formula holds, and the state an effect leaves.

Effects follow PDDL: all conditions are evaluated in the state before the action, deletes are applied
before adds. Quantifiers range over the typed objects of the :class:`~.world.World`.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping, Sequence

from services.planner.model import (
    And,
    AndEffect,
    Atom,
    Effect,
    Equal,
    Exists,
    Forall,
    ForallEffect,
    Formula,
    Imply,
    Literal,
    Not,
    Or,
    Param,
    When,
    is_var,
)
from services.planner.verify.world import World

Fact = tuple[str, ...]  # (predicate, *args), ground
State = frozenset[Fact]
Binding = dict[str, str]


def ground(term: str, binding: Mapping[str, str]) -> str:
    """A term's value: a bound variable's value, or the term itself (a constant, or a free variable)."""
    return binding.get(term, term) if is_var(term) else term


def fact(atom: Atom, binding: Mapping[str, str]) -> Fact:
    """``atom`` as a fact, with its variables replaced by their values."""
    return (atom.predicate, *(ground(t, binding) for t in atom.args))


def quantified(world: World, params: Sequence[Param], binding: Binding) -> Iterator[Binding]:
    """Every extension of ``binding`` that gives each of ``params`` an object of its type."""
    for values in itertools.product(*(world.members(p.type) for p in params)):
        yield {**binding, **{p.name: v for p, v in zip(params, values, strict=True)}}


def holds(world: World, formula: Formula, state: State, binding: Mapping[str, str]) -> bool:
    """Whether ``formula`` is true in ``state`` with its free variables bound by ``binding``."""
    match formula:
        case Atom():
            return fact(formula, binding) in state
        case Equal(left=left, right=right):
            return ground(left, binding) == ground(right, binding)
        case Not(arg=arg):
            return not holds(world, arg, state, binding)
        case And(args=args):
            return all(holds(world, a, state, binding) for a in args)
        case Or(args=args):
            return any(holds(world, a, state, binding) for a in args)
        case Imply(condition=condition, consequence=consequence):
            return not holds(world, condition, state, binding) or holds(world, consequence, state, binding)
        case Exists(params=params, body=body):
            return any(holds(world, body, state, b) for b in quantified(world, params, dict(binding)))
        case Forall(params=params, body=body):
            return all(holds(world, body, state, b) for b in quantified(world, params, dict(binding)))
    raise TypeError(f"not a formula: {formula!r}")


def apply(world: World, effect: Effect, state: State, binding: Mapping[str, str]) -> State:
    """The state after ``effect``: conditions read ``state``, deletes go before adds."""
    adds: set[Fact] = set()
    deletes: set[Fact] = set()
    _collect(world, effect, state, dict(binding), adds, deletes)
    deletes &= state
    adds = {a for a in adds if a not in state or a in deletes}
    if not adds and not deletes:
        return state  # unchanged: shared, not copied (states can hold a hundred thousand facts)
    return (state - deletes) | adds


def _collect(
    world: World, effect: Effect, state: State, binding: Binding, adds: set[Fact], deletes: set[Fact]
) -> None:
    # Gathers every add and delete first, so that no condition sees a half-applied effect.
    match effect:
        case Literal(atom=atom, positive=positive):
            (adds if positive else deletes).add(fact(atom, binding))
        case AndEffect(args=args):
            for e in args:
                _collect(world, e, state, binding, adds, deletes)
        case ForallEffect(params=params, body=body):
            for b in quantified(world, params, binding):
                _collect(world, body, state, b, adds, deletes)
        case When(condition=condition, body=body):
            if holds(world, condition, state, binding):
                _collect(world, body, state, binding, adds, deletes)


def conjuncts(formula: Formula) -> list[Formula]:
    """The conjuncts of ``formula``, nested conjunctions flattened (a non-conjunction is its own)."""
    if isinstance(formula, And):
        return [c for a in formula.args for c in conjuncts(a)]
    return [formula]


def variables(formula: Formula) -> set[str]:
    """The variables ``formula`` mentions (quantified ones included: a harmless over-approximation)."""
    match formula:
        case Atom(args=args):
            return {t for t in args if is_var(t)}
        case Equal(left=left, right=right):
            return {t for t in (left, right) if is_var(t)}
        case Not(arg=arg):
            return variables(arg)
        case And(args=args) | Or(args=args):
            return set().union(*(variables(a) for a in args))
        case Imply(condition=condition, consequence=consequence):
            return variables(condition) | variables(consequence)
        case Exists(body=body) | Forall(body=body):
            return variables(body)
    return set()

"""Finding typed values for a formula's free variables that make it true in a state."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence

from services.planner.model import Atom, Formula, Param
from services.planner.verify.semantics import Binding, Fact, State, conjuncts, ground, holds
from services.planner.verify.world import World


def satisfy(
    world: World, formula: Formula, state: State, binding: Binding, free: Sequence[Param]
) -> Binding | None:
    """An extension of ``binding`` giving each of ``free`` a typed value that makes ``formula`` true.

    Positive atoms of the top-level conjunction are matched against the state first (that is where
    free variables usually get their values); whatever is still free is then enumerated by type.
    """
    types = {p.name: p.type for p in free if p.name not in binding}
    if not types:
        return binding if holds(world, formula, state, binding) else None
    return _Search(world, formula, state, types).extend(binding)


class _Search:
    """The backtracking search behind :func:`satisfy`."""

    def __init__(self, world: World, formula: Formula, state: State, types: dict[str, str]) -> None:
        self.world, self.formula, self.state, self.types = world, formula, state, types
        self.atoms = [c for c in conjuncts(formula) if isinstance(c, Atom)]
        self._facts: dict[str, list[Fact]] = {}  # by predicate, for those the atoms ask about

    def facts(self, predicate: str) -> list[Fact]:
        found = self._facts.get(predicate)
        if found is None:
            found = self._facts[predicate] = [f for f in self.state if f[0] == predicate]
        return found

    def extend(self, binding: Binding) -> Binding | None:
        unbound = [v for v in self.types if v not in binding]
        if not unbound:
            return binding if holds(self.world, self.formula, self.state, binding) else None
        atom = next((a for a in self.atoms if any(t in unbound for t in a.args)), None)
        if atom is not None:
            candidates: Iterable[Binding] = self._matches(atom, binding)
        else:
            candidates = ({**binding, unbound[0]: o} for o in self.world.members(self.types[unbound[0]]))
        for extended in candidates:
            found = self.extend(extended)
            if found is not None:
                return found
        return None

    def _matches(self, atom: Atom, binding: Binding) -> Iterator[Binding]:
        """Every extension of ``binding`` under which ``atom`` is one of the state's facts."""
        for fact in self.facts(atom.predicate):
            if len(fact) != len(atom.args) + 1:
                continue
            extended = dict(binding)
            for term, value in zip(atom.args, fact[1:], strict=True):
                if term in self.types and term not in extended:
                    if not self.world.has_type(value, self.types[term]):
                        break
                    extended[term] = value
                elif ground(term, extended) != value:
                    break
            else:
                yield extended

"""The search state: one mutable relation per predicate, with per-position indexes and an undo trail.

The search never copies a state. Every change is recorded on the trail, and backtracking pops it back to
a mark. Relations are insertion-ordered dicts used as sets, so iterating them is deterministic (it does
not depend on string-hash randomisation): the same call gives the same plan in every process.

Every trail entry also carries a running hash of the state (an XOR of the facts toggled since the last
reset), which lets the search compare a state with an earlier one on its branch in O(1) before it
checks the trail exactly.
"""

from __future__ import annotations

from collections.abc import Iterable

Fact = tuple[str, ...]


class Relation:
    """The true facts of one predicate, and an index from (position, value) to facts for the positions
    some precondition looks up."""

    __slots__ = ("name", "facts", "index", "salt", "_state")

    def __init__(self, name: str, state: State) -> None:
        self.name = name
        self.facts: dict[Fact, None] = {}
        self.index: tuple[tuple[int, dict[str, dict[Fact, None]]], ...] = ()
        self.salt = hash(name)
        self._state = state

    def by_position(self, pos: int) -> dict[str, dict[Fact, None]]:
        """The index on ``pos`` (value -> facts), created on first request (at compile time)."""
        for p, ix in self.index:
            if p == pos:
                return ix
        ix: dict[str, dict[Fact, None]] = {}
        for fact in self.facts:
            ix.setdefault(fact[pos], {})[fact] = None
        self.index += ((pos, ix),)
        return ix

    def add(self, fact: Fact) -> None:
        """Make ``fact`` true (recorded on the trail); no-op when it already is."""
        if fact in self.facts:
            return
        self._insert(fact)
        trail = self._state.trail
        h = trail[-1][3] if trail else 0
        trail.append((self, fact, True, h ^ hash(fact) ^ self.salt))

    def delete(self, fact: Fact) -> None:
        """Make ``fact`` false (recorded on the trail); no-op when it already is."""
        if fact not in self.facts:
            return
        self._remove(fact)
        trail = self._state.trail
        h = trail[-1][3] if trail else 0
        trail.append((self, fact, False, h ^ hash(fact) ^ self.salt))

    def _insert(self, fact: Fact) -> None:
        self.facts[fact] = None
        for pos, ix in self.index:
            bucket = ix.get(fact[pos])
            if bucket is None:
                ix[fact[pos]] = {fact: None}
            else:
                bucket[fact] = None

    def _remove(self, fact: Fact) -> None:
        del self.facts[fact]
        for pos, ix in self.index:
            bucket = ix[fact[pos]]
            del bucket[fact]
            if not bucket:
                del ix[fact[pos]]

    def clear(self) -> None:
        self.facts.clear()
        for _, ix in self.index:
            ix.clear()


class State:
    """All relations of a domain, plus the trail that undoes changes."""

    def __init__(self) -> None:
        self.relations: dict[str, Relation] = {}
        # (relation, fact, added?, state hash after the change)
        self.trail: list[tuple[Relation, Fact, bool, int]] = []

    def relation(self, name: str) -> Relation:
        rel = self.relations.get(name)
        if rel is None:
            rel = self.relations[name] = Relation(name, self)
        return rel

    def reset(self, facts: Iterable[tuple[str, Fact]]) -> None:
        """Forget everything and hold exactly ``facts`` (``(predicate, args)`` pairs); facts of
        predicates no formula mentions are dropped, since nothing could ever read them."""
        self.trail.clear()
        for rel in self.relations.values():
            rel.clear()
        relations = self.relations
        for name, args in facts:
            rel = relations.get(name)
            if rel is not None and args not in rel.facts:
                rel._insert(args)

    def mark(self) -> int:
        return len(self.trail)

    def hash(self) -> int:
        trail = self.trail
        return trail[-1][3] if trail else 0

    def undo(self, mark: int) -> None:
        """Take back every change made after ``mark``."""
        trail = self.trail
        while len(trail) > mark:
            rel, fact, added, _ = trail.pop()
            if added:
                rel._remove(fact)
            else:
                rel._insert(fact)

    def same_since(self, mark: int) -> bool:
        """Whether the state equals the one it was at ``mark`` (every fact toggled an even number of times)."""
        trail = self.trail
        if len(trail) == mark:
            return True
        if trail[-1][3] != (trail[mark - 1][3] if mark else 0):
            return False
        odd: set[tuple[str, Fact]] = set()
        for rel, fact, _, _ in trail[mark:]:
            key = (rel.name, fact)
            if key in odd:
                odd.remove(key)
            else:
                odd.add(key)
        return not odd

    def facts(self) -> list[tuple[str, Fact]]:
        """Every true fact as ``(predicate, args)``, relation by relation."""
        return [(rel.name, f) for rel in self.relations.values() for f in rel.facts]

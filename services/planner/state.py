"""The search state: one mutable relation per predicate, with per-position indexes and an undo trail.

The search never copies a state. Every change is recorded on the trail, and backtracking pops it back to
a mark. Relations are insertion-ordered dicts used as sets, so iterating them is deterministic (it does
not depend on string-hash randomisation): the same call gives the same plan in every process.

Every trail entry also carries a running hash of the state: the XOR of a 64-bit hash of every fact
toggled since the last reset (Zobrist hashing), each fact hashed together with its predicate (XORing
the predicate's hash in separately cancelled out over an even number of facts, so that ``p(a), p(b)``
and ``q(a), q(b)`` hashed the same). Two states on one branch are taken to be the same when
their hashes are; a false match would need a 64-bit collision (odds about 2**-64 per comparison).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

Fact = tuple[str, ...]
# (undo the change, the fact, the state hash after the change)
TrailEntry = tuple[Callable[[Fact], None], Fact, int]
TRAIL_UNDO, TRAIL_FACT, TRAIL_HASH = range(3)


class Relation:
    """The true facts of one predicate, and an index from (position, value) to facts for the positions
    some precondition looks up."""

    __slots__ = ("name", "facts", "index", "salt", "trail")

    def __init__(self, name: str, trail: list[TrailEntry]) -> None:
        self.name = name
        self.facts: dict[Fact, None] = {}
        self.index: tuple[tuple[int, dict[str, dict[Fact, None]]], ...] = ()
        self.salt = hash(name)
        self.trail = trail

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
        facts = self.facts
        if fact in facts:
            return
        facts[fact] = None
        for pos, ix in self.index:
            bucket = ix.get(fact[pos])
            if bucket is None:
                ix[fact[pos]] = {fact: None}
            else:
                bucket[fact] = None
        trail = self.trail
        salt = self.salt
        trail.append((self.remove, fact, (trail[-1][2] if trail else 0) ^ hash((salt, fact))))

    def delete(self, fact: Fact) -> None:
        """Make ``fact`` false (recorded on the trail); no-op when it already is."""
        facts = self.facts
        if fact not in facts:
            return
        del facts[fact]
        for pos, ix in self.index:
            bucket = ix[fact[pos]]
            del bucket[fact]
            if not bucket:
                del ix[fact[pos]]
        trail = self.trail
        salt = self.salt
        trail.append((self.insert, fact, (trail[-1][2] if trail else 0) ^ hash((salt, fact))))

    def insert(self, fact: Fact) -> None:
        """Add without recording (for undo and reset)."""
        self.facts[fact] = None
        for pos, ix in self.index:
            bucket = ix.get(fact[pos])
            if bucket is None:
                ix[fact[pos]] = {fact: None}
            else:
                bucket[fact] = None

    def remove(self, fact: Fact) -> None:
        """Delete without recording (for undo)."""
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
        self.trail: list[TrailEntry] = []

    def relation(self, name: str) -> Relation:
        rel = self.relations.get(name)
        if rel is None:
            rel = self.relations[name] = Relation(name, self.trail)
        return rel

    def reset(self, facts: Iterable[tuple[str, Fact]]) -> None:
        """Forget everything and hold exactly ``facts`` (``(predicate, args)`` pairs); facts of
        predicates no formula mentions are dropped, since nothing could ever read them."""
        self.trail.clear()
        for rel in self.relations.values():
            if rel.facts:
                rel.clear()
        relations = self.relations
        for name, args in facts:
            rel = relations.get(name)
            if rel is not None and args not in rel.facts:
                rel.insert(args)

    def hash(self) -> int:
        trail = self.trail
        return trail[-1][2] if trail else 0

    def undo(self, mark: int) -> None:
        """Take back every change made after ``mark``."""
        trail = self.trail
        pop = trail.pop
        for _ in range(len(trail) - mark):
            fn, fact, _ = pop()
            fn(fact)

    def facts(self) -> list[tuple[str, Fact]]:
        """Every true fact as ``(predicate, args)``, relation by relation."""
        return [(rel.name, f) for rel in self.relations.values() for f in rel.facts]

"""The planner's current state: the facts of every state source merged, each checked against the ontology.

Pure (no bus). The last writer of a descriptor wins, in the order updates arrive here (the sources'
clocks are not compared: they are different machines); the store keeps, per descriptor, the value, the
source that wrote it and when. A ``cleared`` descriptor is removed whoever set it: a clear is a write too.

A value outside the ontology is refused on its own: the update's other facts still apply, and the
descriptor keeps its previous value. Sources are independent perception plug-ins that each report several
descriptors; one misread descriptor should not hold back the others. :meth:`StateStore.apply` returns what
it refused, so the service can report each (source, descriptor, value).

Readers never lock: :attr:`StateStore.values` is a dict that is replaced, never changed, on each update.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime

from shared.messages import StateUpdate, StateValue
from shared.ontology import Ontology, StateError


@dataclass(frozen=True, slots=True)
class Held:
    """A descriptor's current value, the source that wrote it and when (the update's time)."""

    value: StateValue
    source: str
    time: datetime


@dataclass(frozen=True, slots=True)
class Refused:
    """A fact the ontology does not allow: the descriptor, the value given and the ontology's reasons."""

    descriptor: str
    value: object
    problems: tuple[str, ...]

    def __str__(self) -> str:
        return f"{self.descriptor} = {self.value!r}: {'; '.join(self.problems)}"


def minimal_state(ontology: Ontology) -> dict[str, StateValue]:
    """The smallest state the ontology allows: each required descriptor at its first value.

    (Only value descriptors are ever required in the ontology; a required relation would need one too.)
    """
    return {
        d.name: ontology.vocabulary_by_name[d.type].values[0].value
        for d in ontology.descriptors
        if d.required and d.kind == "value" and d.type is not None
    }


class Checker:
    """Checks state facts against the ontology, one descriptor at a time, with the ontology's own rules."""

    def __init__(self, ontology: Ontology) -> None:
        self.ontology = ontology
        # The ontology checks whole states, where a required descriptor must be: stand-ins for those let
        # it judge a few facts alone.
        self._stand_ins = minimal_state(ontology)

    def refused(self, facts: Mapping[str, object]) -> list[Refused]:
        """The facts of ``facts`` (descriptor → value) the ontology does not allow; [] when all are fine."""
        if not self._problems(facts):
            return []  # the usual case: one check for all the facts
        found = []
        for descriptor, value in facts.items():
            problems = self._problems({descriptor: value})
            if problems:
                found.append(Refused(descriptor, value, tuple(problems)))
        return found

    def unknown(self, descriptors: tuple[str, ...]) -> list[Refused]:
        """The descriptors the ontology does not define (a source cannot clear those either)."""
        known = self.ontology.descriptor_by_name
        return [Refused(d, None, (f"unknown state descriptor '{d}'",)) for d in descriptors if d not in known]

    def _problems(self, facts: Mapping[str, object]) -> list[str]:
        try:
            self.ontology.facts({**self._stand_ins, **facts})
        except StateError as err:
            return err.problems
        return []


class StateStore:
    """The merged state of every source; :meth:`apply` updates it (thread-safe), :attr:`values` reads it."""

    def __init__(self, ontology: Ontology) -> None:
        self.checker = Checker(ontology)
        self._held: dict[str, Held] = {}
        self._values: dict[str, StateValue] = {}
        self._lock = threading.Lock()

    @property
    def values(self) -> Mapping[str, StateValue]:
        """The current state, descriptor → value: a snapshot that later updates leave as it is."""
        return self._values

    @property
    def held(self) -> Mapping[str, Held]:
        """Each descriptor's value with its source and time: a snapshot, like :attr:`values`."""
        return self._held

    def apply(self, update: StateUpdate) -> list[Refused]:
        """Merge ``update`` in: its allowed facts set, its known ``cleared`` removed; what it refused."""
        refused = self.checker.refused(update.facts) + self.checker.unknown(update.cleared)
        bad = {r.descriptor for r in refused}
        with self._lock:
            held = dict(self._held)  # copy on write: readers may hold the old dict
            for descriptor, value in update.facts.items():
                if descriptor not in bad:
                    held[descriptor] = Held(value, update.source, update.time)
            for descriptor in update.cleared:
                held.pop(descriptor, None)
            self._held = held
            self._values = {d: h.value for d, h in held.items()}
        return refused

    def by_source(self) -> dict[str, dict[str, Held]]:
        """The current state split by the source that wrote each descriptor, sources in name order."""
        out: dict[str, dict[str, Held]] = {}
        for descriptor, h in sorted(self._held.items(), key=lambda item: (item[1].source, item[0])):
            out.setdefault(h.source, {})[descriptor] = h
        return out

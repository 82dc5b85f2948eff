"""A small SDK for perception plug-ins: publish state facts under a source name in a few lines.

A plug-in is any process that knows something about the task or the user and says so on the bus::

    from services.perception.sdk import Perception

    with Perception("gaze-tracker") as p:          # the bus from SAR_* (shared.config); alive/gaze-tracker/...
        p.set(gaze="away")                          # one StateUpdate on sar/<ns>/state/gaze-tracker
        p.set(task_state="error", next_move="small-blue-triangle spin clockwise")   # `_` stands for `-`
        p.update({"task-state": "on-track"}, cleared=["next-move"])                  # both at once
        p.clear("gaze")                             # the source no longer knows where the user looks
        p.perceive(speaking=True, looking="lowerLeft", face=(5.0, -3.0))   # a Percept, for the reactive layer

State (``set``, ``update``, ``clear``) is what the planner and decider reason over. A *percept*
(``perceive``) is what the user does moment to moment, for the reactive layer (``services/reactive``):
whether they speak, where they look (a look direction in the robot's frame, the way the robot would turn
to share it, or ``robot``), where their face is (yaw positive to the robot's left, pitch positive down,
in degrees). It goes on ``sar/<ns>/percept/<source>``.

Descriptors and values are the ontology's (``shared/ontology.toml``): level 1-4, rapport, affect, gaze,
task-state, next-move (``piece move [target]``), utterance, script-step. Everything is checked before it is
sent; a bad value raises :class:`PerceptionError` naming the descriptor and what it allows::

    PerceptionError: 'gaze' cannot be 'sideways' (allowed: task, robot, away)

A runnable plug-in is in ``services/perception/examples/gaze_tracker.py``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from shared import ontology as onto
from shared.bus import Bus
from shared.config import BusConfig
from shared.keys import check_name
from shared.messages import Face, Percept, StateUpdate, StateValue

ROBOT = "robot"  # ``looking`` when the user looks at the robot


class PerceptionError(ValueError):
    """Facts that do not fit the ontology; ``problems`` lists every reason."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        super().__init__("; ".join(problems))


def check_facts(
    facts: Mapping[str, StateValue], cleared: Iterable[str] = (), ontology: onto.Ontology | None = None
) -> None:
    """Raise :class:`PerceptionError` unless every fact and cleared descriptor fits ``ontology``."""
    ontology = ontology or onto.load()
    problems: list[str] = []
    known = ontology.descriptor_by_name
    for name in cleared:
        if name not in known:
            problems.append(f"cannot clear unknown state descriptor {name!r} (known: {', '.join(known)})")
        elif name in facts:
            problems.append(f"{name!r} is both set and cleared")
    try:
        # The ontology checks a whole state, so stand in for the required descriptors not being sent.
        ontology.facts({**_fillers(ontology, facts), **facts})
    except onto.StateError as err:
        problems.extend(err.problems)
    if problems:
        raise PerceptionError(problems)


def _fillers(ontology: onto.Ontology, facts: Mapping[str, StateValue]) -> dict[str, StateValue]:
    """A valid value for each required descriptor ``facts`` leave out (only there to be checked)."""
    fillers: dict[str, StateValue] = {}
    for d in ontology.descriptors:
        if d.required and d.name not in facts and d.kind == "value" and d.type:
            fillers[d.name] = ontology.vocabulary_by_name[d.type].values[0].value
    return fillers


class Perception:
    """A perception source on the bus: ``set`` and ``clear`` its facts; close it (or use ``with``).

    ``service`` names the process in its presence token (default: the source name); ``bus`` is open for
    a plug-in that also listens, e.g. to the robot's scripts.
    """

    def __init__(
        self,
        source: str,
        config: BusConfig | None = None,
        *,
        service: str | None = None,
        ontology: onto.Ontology | None = None,
    ) -> None:
        self.source = check_name(source, "source")
        self.ontology = ontology or onto.load()
        self.bus = Bus(service or source, config)
        self._key = self.bus.keys.state(source)
        self._percept_key = self.bus.keys.percept(source)
        looks = self.ontology.symbols("look-direction").values()
        self._looks = frozenset({*(str(v.value) for v in looks), ROBOT})
        self.bus.announce()

    def set(self, **facts: StateValue) -> StateUpdate:
        """Publish ``facts`` (keyword names with ``_`` for ``-``); the update sent."""
        return self.update({name.replace("_", "-"): value for name, value in facts.items()})

    def clear(self, *descriptors: str) -> StateUpdate:
        """Publish that this source no longer knows ``descriptors``; the update sent."""
        return self.update(cleared=descriptors)

    def update(
        self, facts: Mapping[str, StateValue] | None = None, cleared: Iterable[str] = ()
    ) -> StateUpdate:
        """Publish facts set and descriptors cleared in one update, checked first; the update sent."""
        facts, cleared = dict(facts or {}), tuple(cleared)
        if not facts and not cleared:
            raise PerceptionError(["an update needs a fact to set or a descriptor to clear"])
        check_facts(facts, cleared, self.ontology)
        update = StateUpdate(origin=self.bus.origin, source=self.source, facts=facts, cleared=cleared)
        self.bus.publish(self._key, update)
        return update

    def perceive(
        self,
        *,
        speaking: bool | None = None,
        looking: str | None = None,
        face: tuple[float, float] | Face | None = None,
    ) -> Percept:
        """Publish what the user does now (any of the three; see the module docstring); the percept sent."""
        problems = []
        if looking is not None and looking not in self._looks:
            problems.append(f"looking cannot be {looking!r} (allowed: {', '.join(sorted(self._looks))})")
        if isinstance(face, tuple):
            yaw, pitch = face
            if not (-90 <= yaw <= 90 and -90 <= pitch <= 90):
                problems.append(f"face {face!r}: yaw and pitch are degrees in -90..90")
            face = Face(yaw=float(yaw), pitch=float(pitch))
        if speaking is None and looking is None and face is None:
            problems.append("a percept needs speaking, looking or face")
        if problems:
            raise PerceptionError(problems)
        percept = Percept(
            origin=self.bus.origin, source=self.source, speaking=speaking, looking=looking, face=face
        )
        self.bus.publish(self._percept_key, percept)
        return percept

    def close(self) -> None:
        self.bus.close()

    def __enter__(self) -> Perception:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

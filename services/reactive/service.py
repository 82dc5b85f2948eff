"""The reactive service: percepts from every perception source in, reactive actions for each robot out.

Subscribes ``percept/*``, feeds each :class:`~shared.messages.Percept` to
:class:`~services.reactive.core.Reactions` and checks the timed rules every ``tick-s``; each reaction goes
to every robot it serves as a :class:`~shared.messages.ReactiveAction` on ``robot/<robot>/reactive``,
carrying the percept's id as its ``trigger`` and continuing its trace. What the robot then does with it
(run, hold, drop: ``shared/reactive_arbiter.py``) comes back from its bridge as ``ReactiveEvent``s.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

from services.reactive.core import Reaction, Reactions
from shared import logs
from shared.bus import Bus, Received
from shared.keys import ANY, check_name
from shared.messages import Percept, ReactiveAction

log = logs.get_logger("reactive.service")


class Reactive:
    """The reactive layer on a bus for ``robots``: call :meth:`run` to serve until SIGINT or SIGTERM."""

    def __init__(self, bus: Bus, reactions: Reactions, robots: Sequence[str]) -> None:
        if not robots:
            raise ValueError("the reactive layer needs at least one robot")
        self.bus, self.reactions = bus, reactions
        self.robots = tuple(check_name(robot, "robot") for robot in robots)
        self._keys = {robot: bus.keys.reactive(robot) for robot in self.robots}
        self._lock = threading.Lock()  # the core is not thread-safe: percepts and ticks come on two threads
        self.sent = 0

    def run(self) -> None:
        self.bus.subscribe(self.bus.keys.percept(ANY), Percept, self.on_percept)
        self.bus.serve_ticking(self.reactions.rules.tick_s, self._tick, "reactive-tick")

    def on_percept(self, percept: Percept, received: Received) -> None:
        keyed = self.bus.keys.parse(received.key).source
        if percept.source != keyed:  # the router lets a source write its own key only: the key is who sent it
            log.warning("percept source does not match its key", key=received.key, claimed=percept.source)
            return
        with self._lock:
            reactions = self.reactions.observe(
                now=time.monotonic(), speaking=percept.speaking, looking=percept.looking, face=percept.face
            )
        for reaction in reactions:
            self._send(reaction, trigger=percept.id)

    def _tick(self) -> None:
        with self._lock:
            reactions = self.reactions.tick(time.monotonic())
        for reaction in reactions:
            self._send(reaction)

    def _send(self, reaction: Reaction, trigger: str = "") -> None:
        rule = reaction.rule
        for robot, key in self._keys.items():
            action = ReactiveAction(
                origin=self.bus.origin,
                robot=robot,
                rule=rule.name,
                behaviour=rule.behaviour,
                actionList=reaction.actions,
                when_busy=rule.when_busy,
                hold_ms=round(rule.hold_s * 1000),
                priority=rule.priority,
                trigger=trigger,
            )
            self.bus.publish(key, action)
            self.sent += 1
        log.info(
            "reaction", rule=rule.name, behaviour=rule.behaviour, trigger=trigger, robots=len(self._keys)
        )

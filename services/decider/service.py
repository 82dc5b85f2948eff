"""The decider service: state updates from every perception source in, assistive intents out.

Subscribes ``state/*``, feeds each update to :class:`~services.decider.cueing.Cueing` and checks for
idleness every ``tick`` seconds; each decision goes out on ``intent`` as an :class:`Intent` whose
``conditions`` carry the chosen ``level`` (and the facts that triggered it). The level rides in the intent
rather than in a ``state/decider`` update so the planner cannot plan an intent against the level before
it: its state and intent subscriptions run on separate threads, so two messages on two keys may be
handled in either order. An intent published while handling an update continues that update's trace.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence

from services.decider.cueing import Cueing, Decision
from shared import logs
from shared.bus import Bus, Received
from shared.keys import ANY, check_name
from shared.messages import Intent, StateUpdate

log = logs.get_logger("decider.service")


class Decider:
    """The decider on a bus: call :meth:`run` to serve until SIGINT or SIGTERM."""

    def __init__(self, bus: Bus, cueing: Cueing, robots: Sequence[str] = (), tick_s: float = 0.25) -> None:
        self.bus, self.cueing, self.tick_s = bus, cueing, tick_s
        self.robots = tuple(check_name(robot, "robot") for robot in robots)
        self._lock = threading.Lock()  # the core is not thread-safe: updates and ticks come on two threads

    def run(self) -> None:
        self.bus.subscribe(self.bus.keys.state(ANY), StateUpdate, self.on_state)
        self.bus.serve_ticking(self.tick_s, self._tick, "decider-tick")

    def on_state(self, update: StateUpdate, received: Received) -> None:
        keyed = self.bus.keys.parse(received.key).source
        if update.source != keyed:  # the router lets a source write its own key only: the key is who sent it
            log.warning("state source does not match its key", key=received.key, claimed=update.source)
            return
        with self._lock:
            decision = self.cueing.observe(
                update.facts, update.cleared, source=update.source, now=time.monotonic()
            )
            if decision is not None:
                self._publish(decision)

    def _tick(self) -> None:
        with self._lock:
            decision = self.cueing.tick(time.monotonic())
            if decision is not None:
                self._publish(decision)

    def _publish(self, decision: Decision) -> None:
        intent = Intent(
            origin=self.bus.origin,
            intent=decision.intent,
            robots=self.robots,
            priority=decision.priority,
            conditions=decision.conditions,
        )
        self.bus.publish(self.bus.keys.intent(), intent)
        log.info(
            "intent",
            intent=decision.intent,
            intent_id=intent.id,
            situation=decision.situation,
            help_level=decision.level,  # `level` is the log line's own
            previous_help_level=decision.previous_level,
        )

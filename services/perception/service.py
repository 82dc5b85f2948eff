"""The simulated tangram session on the bus: publishes its state as a tangram perception would.

Each tick (``rate`` per second) steps the :class:`~services.perception.simulated.Session` and publishes
what it observed through the perception SDK (source ``tangram`` by default, service ``perception``). The
session hears every intent a robot is sent a script for (``robot/*/script``; once for all the robots it
goes to), so the robot's behaviour changes what the simulated user does next. With ``repeat``, a finished
figure is followed by a new one (the next seed). Beside the state, each tick publishes the user's
percepts (speaking, where they look, their face: ``services/perception/signals.py``) for the reactive
layer, from the same seed.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import replace

from services.perception.sdk import Perception
from services.perception.signals import Signals
from services.perception.simulated import Session
from shared import logs
from shared.bus import Received
from shared.keys import ANY
from shared.messages import ActionScript

log = logs.get_logger("perception.service")


class SimulatedPerception:
    """A session published through ``perception``; :meth:`run` serves until SIGINT or SIGTERM."""

    def __init__(
        self,
        perception: Perception,
        session: Session,
        rate: float,
        repeat: bool = False,
        signals: Signals | None = None,
    ) -> None:
        self.perception, self.session, self.period, self.repeat = perception, session, 1.0 / rate, repeat
        self.signals = signals
        self._lock = threading.Lock()  # the session is stepped on one thread and hears on another
        self._stop = threading.Event()
        self._heard: deque[str] = deque(maxlen=64)  # intents heard lately

    def run(self) -> None:
        bus = self.perception.bus
        bus.subscribe(bus.keys.script(ANY), ActionScript, self.on_script)
        ticker = threading.Thread(target=self._tick_loop, name="perception-tick", daemon=True)
        ticker.start()
        try:
            bus.serve()
        finally:
            self._stop.set()
            ticker.join(2.0)

    def on_script(self, script: ActionScript, _: Received) -> None:
        with self._lock:
            if script.intent_id in self._heard:
                return  # the same intent on another robot: the user reacts to it once
            self._heard.append(script.intent_id)
            dropped = self.session.dropped
            self.session.hear(script.intent)
            if self.session.dropped > dropped and (
                dropped == 0 or self.session.dropped // 100 > dropped // 100
            ):
                # scripts come faster than the user reacts: say so now and then, not per script
                log.warning("reactions dropped, oldest first", dropped=self.session.dropped)

    def _tick_loop(self) -> None:
        while not self._stop.wait(self.period):
            try:
                with self._lock:
                    self._tick()
            except Exception:  # one bad tick must not end the session for good
                log.exception("session tick failed")

    def _tick(self) -> None:
        if self.session.finished and self.repeat:
            self.session = replace(self.session, seed=self.session.seed + 1)
            log.info("new session", seed=self.session.seed)
        observation = self.session.step()
        if observation is not None:
            self.perception.update(observation.facts, observation.cleared)
            log.info("observed", note=observation.note, facts=observation.facts, cleared=observation.cleared)
        signal = self.signals.step(self.session.gaze) if self.signals is not None else None
        if signal is not None:
            self.perception.perceive(speaking=signal.speaking, looking=signal.looking, face=signal.face)

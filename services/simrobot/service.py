"""The stand-in robot on the bus: scripts in on ``robot/<robot>/script``, events out on ``robot/<robot>/event``.

Cancels come on ``robot/<robot>/cancel``; ``robot/<robot>/capabilities`` answers with every action of the
ontology (the stand-in performs them all, on the timeline of ``timeline.py``).
"""

from __future__ import annotations

from services.simrobot.robot import Robot
from shared import logs
from shared import ontology as onto
from shared.bus import Bus, Received
from shared.keys import check_name
from shared.messages import ActionScript, Cancel, Capabilities, Event

log = logs.get_logger("simrobot.service")


class SimRobot:
    """Robot ``name`` on ``bus``; :meth:`run` serves until SIGINT or SIGTERM."""

    def __init__(
        self, bus: Bus, name: str, *, speed: float = 1.0, ontology: onto.Ontology | None = None
    ) -> None:
        self.bus, self.name = bus, check_name(name, "robot")
        self.actions = tuple(a.name for a in (ontology or onto.load()).actions)
        self.robot = Robot(name, bus.origin, self._emit, frozenset(self.actions), speed=speed)

    def run(self) -> None:
        keys = self.bus.keys
        self.bus.subscribe(keys.script(self.name), ActionScript, self.on_script)
        self.bus.subscribe(keys.cancel(self.name), Cancel, lambda cancel, _: self.robot.cancel(cancel))
        self.bus.queryable(keys.capabilities(self.name), None, lambda *_: self.capabilities())
        try:
            self.bus.serve()
        finally:
            self.robot.close()

    def on_script(self, script: ActionScript, _: Received) -> None:
        if script.robot != self.name:
            log.warning("script names another robot; running it anyway", robot=script.robot)
        log.info("script", intent=script.intent, script_id=script.id, actions=len(script.actionList))
        self.robot.submit(script)

    def capabilities(self) -> Capabilities:
        return Capabilities(origin=self.bus.origin, robot=self.name, actions=self.actions)

    def _emit(self, event: Event) -> None:
        self.bus.publish(self.bus.keys.event(self.name), event)

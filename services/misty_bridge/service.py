"""The Misty bridge: Misty's client and driver in the shared robot bridge (``shared/robot_bridge.py``).

What is Misty's own is here: :class:`MistyConnection` opens the REST + event client (``client.py``) and
the driver (``mapping.py``), against Misty's URL or, without one, a simulated Misty started in this
process. Everything else is the shared shell's, the same as the NAO bridge's:

On the bus: ``robot/<robot>/script`` and ``robot/<robot>/cancel`` in, ``robot/<robot>/event`` out, the
``robot/<robot>/capabilities`` queryable, and ``error/misty-bridge`` for a script or cancel that does not
decode.

Over HTTP (as the original system took scripts), on ``--http HOST:PORT`` (default ``127.0.0.1:8765``):
``POST /script`` takes the paper's ``{intent, description, actionList}`` (or an ActionScript) and runs it
on Misty through the bus (``202 {"script_id", "intent_id"}``), ``POST /cancel`` takes ``{"script_id": …}``
or ``{}`` for everything (``202 {"cancel_id"}``), ``GET /capabilities`` answers what Misty can do; a body
that does not decode is a ``400 {"error": …}`` naming the field (details: ``shared/robot_bridge.py``).

The bridge keeps serving while Misty is unreachable: actions fail naming why, and the client keeps
reconnecting.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

from services.misty_bridge.client import MISTY_LIMITS, MistyClient, Retry
from services.misty_bridge.mapping import MistyDriver, Timing
from services.misty_bridge.simulator.server import MistySim, Running
from services.misty_bridge.simulator.server import start as start_simulator
from shared.bus import Bus
from shared.robot_bridge import LOOPBACK, HttpAddress, RobotBridge
from shared.robot_limits import Limits

SERVICE: Final = "misty-bridge"
HTTP_PORT: Final = 8765  # the script endpoint's default port (the NAO bridge's is another)


@dataclass(frozen=True, slots=True)
class Options:
    """How to run the bridge: the robot's name, Misty's URL (None: a simulator in this process), HTTP."""

    robot: str = "misty"
    misty: str | None = "http://127.0.0.1:8080"
    http: HttpAddress | None = (LOOPBACK, HTTP_PORT)  # None: no HTTP endpoint
    timeout: float = 3.0
    retry: Retry = field(default_factory=Retry)
    limits: Limits = MISTY_LIMITS
    timing: Timing = field(default_factory=Timing)
    queue_size: int = 8
    simulator_speed: float = 1.0


class MistyConnection:
    """Misty's client and driver, opened by the shared bridge (a ``shared.robot_bridge.RobotConnection``)."""

    def __init__(self, options: Options) -> None:
        self.options = options
        self.simulator: Running | None = None
        self.client: MistyClient | None = None

    @property
    def address(self) -> str:
        if self.client is not None:
            return self.client.url
        return self.options.misty or "a simulated Misty in this process"

    async def open(self) -> MistyDriver:
        o = self.options
        url = o.misty
        if url is None:  # the simulator serves on the bridge's loop, like the client
            self.simulator = await start_simulator(MistySim(speed=o.simulator_speed))
            url = self.simulator.url
        self.client = MistyClient(url, limits=o.limits, timeout=o.timeout, retry=o.retry)
        await self.client.start()
        return MistyDriver(self.client, o.timing)

    async def close(self) -> None:
        if self.client is not None:
            await self.client.close()
        if self.simulator is not None:
            await self.simulator.close()


class MistyBridge(RobotBridge):
    """The bridge for ``options.robot`` on ``bus``; :meth:`run` serves until SIGINT or SIGTERM."""

    def __init__(self, bus: Bus, options: Options) -> None:
        self.options = options
        self.misty = MistyConnection(options)
        super().__init__(
            bus, SERVICE, options.robot, self.misty, http=options.http, queue_size=options.queue_size
        )

"""The Reachy Mini bridge: the daemon's client and driver in the shared robot bridge (``shared/robot_bridge.py``).

What is Reachy Mini's own is here: :class:`ReachyConnection` opens the daemon's client (``client.py``),
against the daemon's URL or, without one, the vendor's daemon in its mockup simulation started for this
bridge (``simulator/daemon.py``), and gives the shared script runner the driver (``driver.py``).
Everything else is the shared shell's, the same for every bridge: the script, cancel and event keys, the
capabilities queryable (with the substitutes for ``PointAt`` and ``SetEyes``), ``error/reachy-bridge``
for a message that does not decode, liveliness, and the HTTP endpoint (``--http``, default
``127.0.0.1:8767``, the registry entry's ``http_port``).

The bridge keeps serving while the daemon is unreachable: actions fail naming why, and the client keeps
reconnecting its event stream.
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass, field
from typing import Final

from services.reachy_bridge.client import LIMITS, ReachyClient, Retry
from services.reachy_bridge.driver import ReachyDriver
from services.reachy_bridge.mapping import Timing
from services.reachy_bridge.robot import ROBOT
from shared.bus import Bus
from shared.robot_bridge import LOOPBACK, BridgeOptions, RobotBridge
from shared.robot_limits import Limits

SERVICE: Final = "reachy-bridge"
CONNECT_TIMEOUT: Final = 5.0


@dataclass(frozen=True, slots=True)
class Options:
    """How to run the bridge: the options every bridge has, and Reachy Mini's own (its client, its moves)."""

    bridge: BridgeOptions = field(
        default_factory=lambda: BridgeOptions(
            ROBOT.name, ROBOT.simulator.url(LOOPBACK, ROBOT.simulator.port), (LOOPBACK, ROBOT.http_port)
        )
    )
    timeout: float = 5.0
    retry: Retry = field(default_factory=Retry)
    limits: Limits = LIMITS
    timing: Timing = field(default_factory=Timing)


class ReachyConnection:
    """The daemon's client and driver, opened by the shared bridge (a ``shared.robot_bridge.RobotConnection``).

    Without a URL it starts the vendor's daemon (mockup simulation) and stops it at close. The daemon runs
    in real time, so a simulation at ``--sim-scale`` gets moves of scaled durations, and speech is waited
    for at the scaled length of its sound."""

    def __init__(self, options: Options) -> None:
        self.options = options
        self.daemon: object | None = None
        self.client: ReachyClient | None = None

    @property
    def address(self) -> str:
        if self.client is not None:
            return self.client.url
        return self.options.bridge.url or "the Reachy Mini daemon simulated for this bridge"

    async def open(self) -> ReachyDriver:
        o = self.options
        url = o.bridge.url
        if url is None:
            from services.reachy_bridge.simulator.daemon import Daemon  # only a simulating bridge runs one

            daemon = Daemon()
            self.daemon = daemon
            await asyncio.to_thread(daemon.start)
            url = daemon.url
        self.client = ReachyClient(url, limits=o.limits, timeout=o.timeout, retry=o.retry)
        await self.client.start()
        # the event stream comes up in the background; not having it yet is not fatal
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self.client.listening.wait(), CONNECT_TIMEOUT)
        if self.daemon is None:
            driver = ReachyDriver(self.client, o.timing)
        else:
            scale = o.bridge.sim_scale
            driver = ReachyDriver(
                self.client,
                o.timing.scaled(scale),
                sleep=lambda seconds: asyncio.sleep(seconds * scale),
                speech_scale=scale,
            )
        await driver.load()
        return driver

    async def close(self) -> None:
        if self.client is not None:
            await self.client.close()
        if self.daemon is not None:
            await asyncio.to_thread(self.daemon.stop)  # type: ignore[attr-defined]


class ReachyBridge(RobotBridge):
    """The bridge for ``options.bridge.robot`` on ``bus``; :meth:`run` serves until SIGINT or SIGTERM."""

    def __init__(self, bus: Bus, options: Options) -> None:
        self.options = options
        self.reachy = ReachyConnection(options)
        b = options.bridge
        super().__init__(bus, SERVICE, b.robot, self.reachy, http=b.http, queue_size=b.queue_size)

"""Reachy Mini run simulated, as ``sar compare`` and the benchmarks run it: the harness's :class:`SimulatedRobot`.

Its driver is the bridge's own (``ReachyDriver`` over ``ReachyClient``) against the vendor's daemon in its
mockup simulation (``simulator/daemon.py``), which serves the robot's real HTTP and WebSocket API; every
REST call is noted as ``<METHOD> <path> <body>``, every target streamed as ``WS <path> <pose>``. The daemon has no time scale of its own: at ``scale``
the driver sends each move's duration times ``scale`` (the one difference from a robot's commands) and
waits out a sound's length times ``scale``.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping
from contextlib import AsyncExitStack
from typing import Any, Final

from shared.compare import SimulatedRobot
from shared.script_runner import Driver

CONNECT_TIMEOUT: Final = 10.0


async def open_driver(
    stack: AsyncExitStack, scale: float, url: str | None, note: Callable[[str], None]
) -> Driver:
    """Reachy Mini's driver against the daemon at ``url`` (None: one started here)."""
    from services.reachy_bridge.client import TARGETS, ReachyClient
    from services.reachy_bridge.driver import ReachyDriver
    from services.reachy_bridge.mapping import Pose, Timing
    from services.reachy_bridge.simulator.daemon import Daemon

    class NotedClient(ReachyClient):
        async def call(self, method: str, path: str, body: Mapping[str, Any] | None = None, **kw: Any) -> Any:
            note(f"{method} {path} {dict(body or {})}")
            return await super().call(method, path, body, **kw)

        async def stream_target(self, pose: Pose) -> None:
            note(f"WS {TARGETS} {pose}")
            await super().stream_target(pose)

    if url is None:
        daemon = Daemon()
        await asyncio.to_thread(daemon.start)
        stack.callback(daemon.stop)
        url = daemon.url
    client = NotedClient(url)
    await client.start()
    stack.push_async_callback(client.close)
    await asyncio.wait_for(client.listening.wait(), CONNECT_TIMEOUT)

    def sleep(seconds: float) -> Any:  # a sound's length, in the simulation's time
        return asyncio.sleep(seconds * scale)

    driver = ReachyDriver(client, Timing().scaled(scale), sleep=sleep)
    await driver.load()
    return driver


def simulator_command(scale: float) -> list[str]:
    """The daemon in a process of its own, on a free port (it runs in real time whatever ``scale``: the
    driver scales what it sends)."""
    return ["-m", "services.reachy_bridge.simulator", "--port", "0"]


SIMULATED: Final = SimulatedRobot("reachy", open_driver, simulator_command)

"""NAO run simulated, as ``sar compare`` and the benchmarks run it: the harness's :class:`SimulatedRobot`.

Its driver is the bridge's own (``NaoDriver`` over ``NaoClient``) against the simulated NAO, which speaks
qi; every NAOqi call is noted as ``Service.method(args)`` (a posted one, and a stop, as the method it runs). The simulator's speech and motion run at
``scale`` of their real time.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import Future
from contextlib import AsyncExitStack
from typing import Any, Final

from shared.compare import SimulatedRobot
from shared.script_runner import Driver

CONNECT_TIMEOUT: Final = 20.0


class NotedCalls:
    """The NAO client, noting every call it sends (the driver's :class:`~services.nao_bridge.client.Calls`)."""

    def __init__(self, client: Any, note: Callable[[str], None]) -> None:
        self.client, self.url, self.note = client, client.url, note

    def call(self, service: str, method: str, *args: Any) -> Future[Any]:
        self.note(f"{service}.{method}({', '.join(map(repr, args))})")
        return self.client.call(service, method, *args)

    def post(self, service: str, method: str, *args: Any) -> Any:
        self.note(f"{service}.{method}({', '.join(map(repr, args))})")
        return self.client.post(service, method, *args)

    def stop(self, service: str, method: str, *args: Any) -> Future[Any]:
        self.note(f"{service}.{method}({', '.join(map(repr, args))})")
        return self.client.stop(service, method, *args)

    def has(self, service: str) -> bool:
        return self.client.has(service)

    def next_event(self, name: str) -> Future[Any]:
        return self.client.next_event(name)


async def open_driver(
    stack: AsyncExitStack, scale: float, url: str | None, note: Callable[[str], None]
) -> Driver:
    """NAO's driver against the simulated NAO at ``url`` (None: one started here, at ``scale``)."""
    from services.nao_bridge.client import NaoClient
    from services.nao_bridge.driver import NaoDriver, prepare
    from services.nao_bridge.simulator.server import SimulatedNao

    if url is None:
        url = stack.enter_context(SimulatedNao(scale=scale)).url
    client = NaoClient(url, on_connect=prepare)
    client.start()
    stack.callback(client.close)
    if not await asyncio.to_thread(client.wait_connected, CONNECT_TIMEOUT):
        raise RuntimeError(f"the NAO at {url} did not accept a session")
    return NaoDriver(NotedCalls(client, note))


def simulator_command(scale: float) -> list[str]:
    """The simulator in a process of its own, on a free port, at ``scale``."""
    return ["-m", "services.nao_bridge.simulator", "--port", "0", "--scale", repr(scale)]


SIMULATED: Final = SimulatedRobot("nao", open_driver, simulator_command)

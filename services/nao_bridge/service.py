"""The NAO bridge: the NAOqi client and driver in the shared robot bridge (``shared/robot_bridge.py``).

What is NAO's own is here: :class:`NaoConnection` starts the NAOqi client (``client.py``, which connects in
the background and again after a loss) and gives the shared script runner the NAO driver
(``driver.py``). Everything else is the shared shell's, the same as the Misty bridge's:

On the bus: ``robot/<robot>/script`` and ``robot/<robot>/cancel`` in, ``robot/<robot>/event`` out, the
``robot/<robot>/capabilities`` queryable (with ``TiltHead``'s substitute), and ``error/nao-bridge`` for a
script or cancel that does not decode.

Over HTTP (as the original system took scripts), on ``--http HOST:PORT`` (default ``127.0.0.1:8766``):
``POST /script`` takes the paper's ``{intent, description, actionList}`` (or an ActionScript) and runs it
on NAO through the bus (``202 {"script_id", "intent_id"}``), ``POST /cancel`` takes ``{"script_id": …}``
or ``{}`` for everything (``202 {"cancel_id"}``), ``GET /capabilities`` answers what NAO can do; a body
that does not decode is a ``400 {"error": …}`` naming the field (details: ``shared/robot_bridge.py``).

While NAO is away, actions fail naming why and the bridge serves on.
"""

from __future__ import annotations

import asyncio
from typing import Final

from services.nao_bridge.client import NaoClient
from services.nao_bridge.driver import NaoDriver
from shared.bus import Bus
from shared.robot_bridge import HttpAddress, RobotBridge

SERVICE: Final = "nao-bridge"
HTTP_PORT: Final = 8766  # the script endpoint's default port, next to the Misty bridge's 8765


class NaoConnection:
    """The NAOqi client and driver, opened by the shared bridge (a ``shared.robot_bridge.RobotConnection``)."""

    def __init__(self, client: NaoClient) -> None:
        self.client = client

    @property
    def address(self) -> str:
        return self.client.url

    async def open(self) -> NaoDriver:
        self.client.start()  # its keeper thread connects, now and after every loss
        return NaoDriver(self.client)

    async def close(self) -> None:
        # Closing joins the keeper thread and waits for qi to let go of callbacks: not on the loop.
        await asyncio.to_thread(self.client.close)


class NaoBridge(RobotBridge):
    """Robot ``name`` on ``bus``, driving the NAO behind ``client``; :meth:`run` serves until a signal.

    ``http``: where the script endpoint listens (None: no endpoint)."""

    def __init__(
        self,
        bus: Bus,
        client: NaoClient,
        name: str = "nao",
        *,
        queue_size: int = 8,
        http: HttpAddress | None = None,
    ) -> None:
        self.client = client
        super().__init__(bus, SERVICE, name, NaoConnection(client), http=http, queue_size=queue_size)

"""The NAO bridge on the bus: scripts run by the shared script runner with the NAO driver.

On the bus (keys from ``shared/keys.py``):
- ``robot/<robot>/script`` (ActionScript) → the runner (preempt or queue by priority); a script naming
  another robot runs anyway, with a warning (the key is what addressed it).
- ``robot/<robot>/cancel`` (Cancel) → the runner: the named script, or everything and stop the robot.
- ``robot/<robot>/event`` ← every ScriptEvent and ActionEvent, continuing the script's trace.
- ``robot/<robot>/capabilities`` (queryable) → Capabilities, with ``TiltHead``'s substitute.
- ``error/nao-bridge`` ← an ``Error`` (``malformed``) for a script or cancel that does not decode.

The runner lives on an asyncio loop in its own thread; bus callbacks hand it scripts and cancels with
``call_soon_threadsafe`` in their own context, so logs and each script's events follow its trace. The
NAOqi client reconnects by itself: while NAO is away, actions fail naming why and the bridge serves on.
"""

from __future__ import annotations

import asyncio
import contextvars
import threading
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Final, TypeVar

from services.nao_bridge.client import NaoClient
from services.nao_bridge.driver import NaoDriver
from shared import logs
from shared.bus import Bus, Received
from shared.keys import check_name
from shared.messages import ActionScript, Cancel, Capabilities, Error, Event, MessageError
from shared.script_runner import ScriptRunner

SERVICE: Final = "nao-bridge"
CLOSE_TIMEOUT: Final = 5.0
log = logs.get_logger("nao_bridge.service")
T = TypeVar("T")


class NaoBridge:
    """Robot ``name`` on ``bus``, driving the NAO behind ``client``; :meth:`run` serves until a signal."""

    def __init__(self, bus: Bus, client: NaoClient, name: str = "nao", *, queue_size: int = 8) -> None:
        self.bus, self.client, self.name = bus, client, check_name(name, "robot")
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, name="nao-bridge loop", daemon=True)
        self.runner = ScriptRunner(
            NaoDriver(client), robot=self.name, origin=bus.origin, emit=self._emit, queue_size=queue_size
        )
        self._running: Future[None] | None = None

    def run(self) -> None:
        """Serve scripts, cancels and capabilities until SIGINT or SIGTERM."""
        self.start()
        try:
            self.bus.serve()
        finally:
            self.close()

    def start(self) -> None:
        """Start the runner's loop, the NAOqi client (it connects in the background) and the subscriptions."""
        self._thread.start()
        self._running = asyncio.run_coroutine_threadsafe(self.runner.run(), self.loop)
        self.client.start()
        keys = self.bus.keys
        self.bus.subscribe(keys.script(self.name), ActionScript, self._on_script, on_error=self._on_malformed)
        self.bus.subscribe(keys.cancel(self.name), Cancel, self._on_cancel, on_error=self._on_malformed)
        self.bus.queryable(keys.capabilities(self.name), None, lambda *_: self.capabilities())
        log.info("nao bridge ready", robot=self.name, nao=self.client.url)

    def capabilities(self) -> Capabilities:
        return self.runner.capabilities()

    def close(self) -> None:
        """Cancel what runs and what waits (``shutdown``), then stop the loop and the NAOqi session."""
        if self._thread.is_alive():
            try:
                asyncio.run_coroutine_threadsafe(self.runner.close(), self.loop).result(CLOSE_TIMEOUT)
            except FutureTimeout:
                log.error("the script runner did not stop in time")
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(CLOSE_TIMEOUT)
        self.client.close()

    # ---- the bus -----------------------------------------------------------------------------------
    def _on_script(self, script: ActionScript, _: Received) -> None:
        if script.robot != self.name:
            log.warning("script names another robot; running it anyway", robot=script.robot)
        log.info("script", intent=script.intent, script_id=script.id, actions=len(script.actionList))
        self._hand_over(self.runner.submit, script)

    def _on_cancel(self, cancel: Cancel, _: Received) -> None:
        log.info("cancel", script_id=cancel.script_id, reason=cancel.reason)
        self._hand_over(self.runner.cancel, cancel)

    def _hand_over(self, call: Callable[[T], object], msg: T) -> None:
        """Run ``call(msg)`` on the loop, in this callback's context (logs and trace follow)."""
        self.loop.call_soon_threadsafe(call, msg, context=contextvars.copy_context())

    def _on_malformed(self, err: MessageError, received: Received) -> None:
        log.warning("malformed message", key=received.key, error=str(err))
        error = Error(origin=self.bus.origin, error="malformed", message=str(err), key=received.key)
        self.bus.publish(self.bus.keys.error(SERVICE), error)

    def _emit(self, event: Event) -> None:
        self.bus.publish(self.bus.keys.event(self.name), event)

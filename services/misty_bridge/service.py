"""The Misty bridge as a service: the shared script runner on Misty, fed from the bus and over HTTP.

On the bus (keys from ``shared/keys.py``):
- ``robot/<robot>/script`` (ActionScript) → the runner (preempt or queue by priority); a script naming
  another robot runs anyway, with a warning (the key is what addressed it).
- ``robot/<robot>/cancel`` (Cancel) → the runner: the named script, or everything and stop the robot.
- ``robot/<robot>/event`` ← every ScriptEvent and ActionEvent, continuing the script's trace.
- ``robot/<robot>/capabilities`` (queryable) → Capabilities.
- ``error/misty-bridge`` ← an ``Error`` (``malformed``) for a script or cancel that does not decode.

Over HTTP (as the original system took scripts), on ``--http HOST:PORT``:
- ``POST /script``: an ActionScript's JSON, or the paper's bare ``{intent, description, actionList}``
  (optionally ``priority``), which gets fresh ids; it is put on the bus's script key, so it runs and is
  recorded exactly like one from the planner. ``202 {"script_id", "intent_id"}``, or ``400`` with the error.
- ``POST /cancel``: a Cancel's JSON, or ``{"script_id": …}`` / ``{}`` (everything). ``GET /capabilities``.

The runner, the Misty client and the HTTP server live on one asyncio loop in a background thread; bus
callbacks hand work to it with ``call_soon_threadsafe`` in their context (so logs and the events'
traceparent follow the message). The bridge keeps serving while Misty is unreachable: actions fail
naming why, and the client keeps reconnecting.
"""

from __future__ import annotations

import asyncio
import contextvars
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import msgspec
from aiohttp import web

from services.misty_bridge.client import MISTY_LIMITS, MistyClient, Retry
from services.misty_bridge.mapping import MistyDriver, Timing
from services.misty_bridge.simulator.server import MistySim, Running
from services.misty_bridge.simulator.server import start as start_simulator
from shared import logs
from shared.bus import Bus, Received
from shared.messages import (
    Action,
    ActionScript,
    Cancel,
    Error,
    Event,
    Id,
    IntentName,
    MessageError,
    Priority,
    decode,
    new_id,
)
from shared.robot_limits import Limits
from shared.script_runner import ScriptRunner

SERVICE = "misty-bridge"
log = logs.get_logger("misty_bridge.service")
T = TypeVar("T")


class PaperScript(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The original system's script JSON, as a client of the HTTP endpoint may send it."""

    intent: IntentName
    description: str
    actionList: tuple[Action, ...]
    priority: Priority = 0


class CancelRequest(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    script_id: Id | None = None
    reason: str = ""


@dataclass(frozen=True, slots=True)
class Options:
    """How to run the bridge: the robot's name, Misty's URL (None: a simulator in this process), HTTP."""

    robot: str = "misty"
    misty: str | None = "http://127.0.0.1:8080"
    http_host: str = "127.0.0.1"
    http_port: int | None = 8765  # None: no HTTP endpoint
    timeout: float = 3.0
    retry: Retry = field(default_factory=Retry)
    limits: Limits = MISTY_LIMITS
    timing: Timing = field(default_factory=Timing)
    queue_size: int = 8
    simulator_speed: float = 1.0


class MistyBridge:
    """The bridge for ``options.robot`` on ``bus``; :meth:`run` serves until SIGINT or SIGTERM."""

    def __init__(self, bus: Bus, options: Options) -> None:
        self.bus, self.options = bus, options
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, name="misty-bridge loop", daemon=True)
        self.simulator: Running | None = None
        self.client: MistyClient | None = None
        self.runner: ScriptRunner | None = None
        self._tasks: list[asyncio.Task[Any]] = []
        self._http: web.AppRunner | None = None

    # ---- lifecycle ---------------------------------------------------------------------------------
    def run(self) -> None:
        try:
            self.start()
            self.bus.serve()
        finally:
            self.stop()

    def start(self) -> None:
        """Start the loop thread (client, runner, HTTP) and the bus subscriptions."""
        self._thread.start()
        asyncio.run_coroutine_threadsafe(self._start(), self.loop).result(timeout=10)
        keys, robot = self.bus.keys, self.options.robot
        self.bus.subscribe(keys.script(robot), ActionScript, self._on_script, on_error=self._on_malformed)
        self.bus.subscribe(keys.cancel(robot), Cancel, self._on_cancel, on_error=self._on_malformed)
        self.bus.queryable(keys.capabilities(robot), None, lambda *_: self._runner.capabilities())

    def stop(self) -> None:
        if self._thread.is_alive():
            asyncio.run_coroutine_threadsafe(self._stop(), self.loop).result(timeout=10)
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(5)

    async def _start(self) -> None:
        o = self.options
        url = o.misty
        if url is None:
            self.simulator = await start_simulator(MistySim(speed=o.simulator_speed))
            url = self.simulator.url
        self.client = MistyClient(url, limits=o.limits, timeout=o.timeout, retry=o.retry)
        await self.client.start()
        self.runner = ScriptRunner(
            MistyDriver(self.client, o.timing),
            robot=o.robot,
            origin=self.bus.origin,
            emit=self._emit,
            queue_size=o.queue_size,
        )
        self._tasks.append(asyncio.get_running_loop().create_task(self.runner.run()))
        if o.http_port is not None:
            await self._start_http(o.http_host, o.http_port)
        log.info("misty bridge ready", robot=o.robot, misty=url, http=o.http_port)

    async def _stop(self) -> None:
        if self.runner is not None:
            await self.runner.close()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for closing in (self._http and self._http.cleanup, self.client and self.client.close):
            if closing:
                await closing()
        if self.simulator is not None:
            await self.simulator.close()

    @property
    def _runner(self) -> ScriptRunner:
        assert self.runner is not None, "the bridge is not started"
        return self.runner

    # ---- the bus -----------------------------------------------------------------------------------
    def _on_script(self, script: ActionScript, _: Received) -> None:
        if script.robot != self.options.robot:
            log.warning("script names another robot; running it anyway", robot=script.robot)
        log.info("script", intent=script.intent, script_id=script.id, actions=len(script.actionList))
        self._hand_over(self._runner.submit, script)

    def _on_cancel(self, cancel: Cancel, _: Received) -> None:
        log.info("cancel", script_id=cancel.script_id, reason=cancel.reason)
        self._hand_over(self._runner.cancel, cancel)

    def _hand_over(self, call: Callable[[T], object], msg: T) -> None:
        """Run ``call(msg)`` on the loop, in this callback's context (logs and trace follow)."""
        self.loop.call_soon_threadsafe(call, msg, context=contextvars.copy_context())

    def _on_malformed(self, err: MessageError, received: Received) -> None:
        log.warning("malformed message", key=received.key, error=str(err))
        error = Error(origin=self.bus.origin, error="malformed", message=str(err), key=received.key)
        self.bus.publish(self.bus.keys.error(SERVICE), error)

    def _emit(self, event: Event) -> None:
        self.bus.publish(self.bus.keys.event(self.options.robot), event)

    # ---- HTTP --------------------------------------------------------------------------------------
    async def _start_http(self, host: str, port: int) -> None:
        app = web.Application()
        app.add_routes(
            [
                web.post("/script", self._http_script),
                web.post("/cancel", self._http_cancel),
                web.get("/capabilities", self._http_capabilities),
            ]
        )
        self._http = web.AppRunner(app, access_log=None)
        await self._http.setup()
        await web.TCPSite(self._http, host, port).start()

    async def _http_script(self, request: web.Request) -> web.Response:
        try:
            script = self._script_from(await request.read())
        except (MessageError, msgspec.ValidationError, msgspec.DecodeError) as err:
            return web.json_response({"error": str(err)}, status=400)
        self.bus.publish(self.bus.keys.script(self.options.robot), script)
        return web.json_response({"script_id": script.id, "intent_id": script.intent_id}, status=202)

    def _script_from(self, body: bytes) -> ActionScript:
        """A full ActionScript, or the paper's bare script made into one with fresh ids."""
        fields = msgspec.json.decode(body)
        if isinstance(fields, dict) and "origin" in fields:
            return decode(body, ActionScript)
        paper = msgspec.json.decode(body, type=PaperScript)
        return ActionScript(
            origin=self.bus.origin,
            intent_id=new_id(),
            robot=self.options.robot,
            priority=paper.priority,
            intent=paper.intent,
            description=paper.description,
            actionList=paper.actionList,
        )

    async def _http_cancel(self, request: web.Request) -> web.Response:
        body = await request.read()
        try:
            fields = msgspec.json.decode(body or b"{}")
            if isinstance(fields, dict) and "origin" in fields:
                cancel = decode(body, Cancel)
            else:
                req = msgspec.json.decode(body or b"{}", type=CancelRequest)
                cancel = Cancel(
                    origin=self.bus.origin, robot=self.options.robot, **msgspec.structs.asdict(req)
                )
        except (MessageError, msgspec.ValidationError, msgspec.DecodeError) as err:
            return web.json_response({"error": str(err)}, status=400)
        self.bus.publish(self.bus.keys.cancel(self.options.robot), cancel)
        return web.json_response({"cancel_id": cancel.id}, status=202)

    async def _http_capabilities(self, _: web.Request) -> web.Response:
        return web.Response(
            body=msgspec.json.encode(self._runner.capabilities()), content_type="application/json"
        )

"""The service shell every robot bridge shares: the script runner on its own loop, fed from the bus and HTTP.

A bridge (``services/misty_bridge``, ``services/nao_bridge``, the stand-in ``services/simrobot``) builds
what is its robot's own, its client and its driver, behind a :class:`RobotConnection`, and hands that to
:class:`RobotBridge`, which does the rest the same way for every robot.

On the bus (keys from ``shared/keys.py``):
- ``robot/<robot>/script`` (ActionScript) → the runner (preempt or queue by priority); a script naming
  another robot runs anyway, with a warning (the key is what addressed it).
- ``robot/<robot>/cancel`` (Cancel) → the runner: the named script, or everything and stop the robot.
- ``robot/<robot>/event`` ← every ScriptEvent and ActionEvent, continuing the script's trace.
- ``robot/<robot>/capabilities`` (queryable) → Capabilities (with the robot's substitutes).
- ``robot/<robot>/reactive`` (ReactiveAction) → the reactive arbiter beside the runner
  (``shared/reactive_arbiter.py``); ``robot/<robot>/reactive-event`` ← every ReactiveEvent.
- ``error/<service>`` ← an ``Error`` (``malformed``) for a script or cancel that does not decode.

Across restarts (``docs/architecture.md``, "Restarts"): scripts and cancels come through advanced
subscribers, so a bridge started again is sent what was published for its robot in the last
``REPLAY_WINDOW`` seconds, and one cut off recovers what it missed. Its journal (``shared/delivery.py``)
holds every script it accepted and every one it answered: a replayed script it accepted before is not run
again, and each script an earlier process accepted but never answered (it was killed) is answered
``failed`` ("bridge restarted") when the bridge starts. A script whose Cancel came first (a cancel of
its id, or a cancel of everything sent after it) is answered ``cancelled`` and never run.

Over HTTP (as the original system took scripts), when given an address (``--http HOST:PORT``):
- ``POST /script``: an ActionScript's JSON, or the paper's bare ``{intent, description, actionList}``
  (optionally ``priority``), which gets fresh ids (read by ``shared/paper_script.py``, the rules are
  there); it is put on the bus's script key, so it runs and is recorded exactly like one from the planner. ``202 {"script_id", "intent_id"}``, or ``400
  {"error": …}`` naming the field at fault (``bad PaperScript at $.intent: Expected `str`, got `int```).
- ``POST /cancel``: a Cancel's JSON, or ``{"script_id": …, "reason": …}`` / ``{}`` or no body
  (everything); put on the cancel key. ``202 {"cancel_id"}``, or ``400`` as above.
- ``GET /capabilities``: the Capabilities the bus query answers, as JSON.
Every request passes ``shared/http_guard.py`` first: loopback by default, a token (``SAR_HTTP_TOKEN``)
required when set and for any other address, cross-origin requests refused.

The runner, the robot's client (:meth:`RobotConnection.open` / :meth:`RobotConnection.close`) and the
HTTP server live on one asyncio loop in a background thread, so a bridge's async client needs no loop of
its own; bus callbacks hand work to it with ``call_soon_threadsafe`` in their context (so logs and the
events' traceparent follow the message). The bridge keeps serving while its robot is unreachable: its
actions fail naming why, and the client keeps reconnecting.
"""

from __future__ import annotations

import argparse
import asyncio
import contextvars
import gc
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final, Protocol, TypeVar

import msgspec

from shared import http_guard, logs
from shared.bus import Bus, BusError, Received
from shared.config import BusConfig
from shared.delivery import FINAL_SCRIPT_EVENTS, IdJournal, RecentIds, journal_path
from shared.input_limits import MAX_PAYLOAD_BYTES
from shared.keys import check_name
from shared.messages import (
    ActionScript,
    Cancel,
    Capabilities,
    Error,
    Event,
    Id,
    MessageError,
    ReactiveAction,
    ReactiveEvent,
    ScriptEvent,
    decode,
    encode,
)
from shared.paper_script import is_message, read_script
from shared.reactive_arbiter import Arbiter
from shared.robots import RobotEntry
from shared.script_runner import Driver, ScriptRunner

if TYPE_CHECKING:  # imported by the HTTP endpoint when there is one (a third of a bridge's start-up)
    from aiohttp import web

RESTARTED: Final = (
    "bridge restarted: the bridge stopped while this script was accepted or running; "
    "what it did on the robot is not known"
)
# Opening the connection includes starting a simulated robot (--simulate): a vendor's daemon alone takes
# seconds, and over 10 s on a busy 2-core machine running the tests in parallel.
START_TIMEOUT: Final = 60.0
CLOSE_TIMEOUT: Final = 5.0
LOOPBACK: Final = "127.0.0.1"
log = logs.get_logger("robot_bridge")
T = TypeVar("T")
Opts = TypeVar("Opts")  # a bridge's options

HttpAddress = tuple[str, int]
"""Where the HTTP endpoint listens: host and port (0: a free one, see :attr:`RobotBridge.http_url`)."""


class RobotConnection(Protocol):
    """A bridge's own part: its robot's client, opened and closed on the bridge's loop."""

    @property
    def address(self) -> str:
        """Where the robot is, for the logs (a URL once :meth:`open` has run)."""
        ...

    async def open(self) -> Driver:
        """Start the client (it may connect in the background); the driver the runner drives it with."""
        ...

    async def close(self) -> None:
        """Stop the client. Called once the runner has stopped, also after an :meth:`open` that failed."""
        ...


class CancelRequest(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A cancel as a client of the HTTP endpoint may send it: a script's id, or none for everything."""

    script_id: Id | None = None
    reason: str = ""


@dataclass(frozen=True, slots=True)
class BridgeOptions:
    """The options every bridge takes (:func:`add_bridge_options`), as :func:`bridge_options` reads them."""

    robot: str  # the robot's name in the keys
    url: str | None  # the robot's address; None: a simulator in the bridge's process (``--simulate``)
    http: HttpAddress | None = None  # the script endpoint; None: off
    queue_size: int = 8  # scripts that may wait
    sim_scale: float = 1.0  # --simulate: times every simulated duration (0.5: twice as fast)


def add_bridge_options(parser: argparse.ArgumentParser, entry: RobotEntry) -> None:
    """The options every bridge takes, from its registry entry: where the robot is (``entry.url_option``,
    default ``$SAR_<ROBOT>_URL`` else its simulator's default address on loopback) or ``--simulate``, and
    ``--robot``, ``--http``, ``--queue-size``, ``--sim-scale``."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        entry.url_option,
        dest="url",
        default=os.environ.get(entry.url_env, entry.simulator.url(LOOPBACK, entry.simulator.port)),
        help=f"the {entry.title}'s address, {entry.url_example} (default: ${entry.url_env} or %(default)s)",
    )
    where.add_argument(
        "--simulate", action="store_true", help=f"run a simulated {entry.title} in this process"
    )
    parser.add_argument("--robot", default=entry.name, help="the robot's name in the keys (%(default)s)")
    add_http_option(parser, entry.http_port)
    parser.add_argument("--queue-size", type=int, default=8, help="scripts that may wait (%(default)s)")
    parser.add_argument(
        "--sim-scale",
        type=float,
        default=1.0,
        help="--simulate: times every simulated duration (%(default)s; 0.5: twice as fast)",
    )


def bridge_options(args: argparse.Namespace) -> BridgeOptions:
    """:class:`BridgeOptions` from :func:`add_bridge_options`' arguments; ValueError naming a bad one."""
    check_name(args.robot, "robot")
    if args.queue_size < 1:
        raise ValueError(f"--queue-size {args.queue_size}: must be at least 1")
    if not args.sim_scale > 0:
        raise ValueError(f"--sim-scale {args.sim_scale}: must be positive")
    return BridgeOptions(
        robot=args.robot,
        url=None if args.simulate else args.url,
        http=http_address(args.http),
        queue_size=args.queue_size,
        sim_scale=args.sim_scale,
    )


def add_http_option(parser: argparse.ArgumentParser, port: int) -> None:
    """The ``--http HOST:PORT|off`` option of a bridge's command line, on loopback ``port`` by default."""
    parser.add_argument(
        "--http", default=f"{LOOPBACK}:{port}", help="HOST:PORT of the script endpoint, or off (%(default)s)"
    )


def http_address(text: str) -> HttpAddress | None:
    """``--http``'s value as an address, None for ``off``; ValueError for anything else, and for an
    address beyond the loopback without ``SAR_HTTP_TOKEN`` (see ``shared/http_guard.py``)."""
    if text == "off":
        return None
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or int(port) > 65535:
        raise ValueError(f"--http {text!r}: expected HOST:PORT or off")
    http_guard.check_exposure(host.strip("[]"))
    return host.strip("[]"), int(port)


class RobotBridge:
    """Robot ``robot`` on ``bus`` as service ``service``, driven through ``connection``; :meth:`run`
    serves until SIGINT or SIGTERM (see the module docstring). ``http``: the endpoint's address, or None."""

    def __init__(
        self,
        bus: Bus,
        service: str,
        robot: str,
        connection: RobotConnection,
        *,
        http: HttpAddress | None = None,
        queue_size: int = 8,
    ) -> None:
        self.bus, self.service, self.robot = bus, service, check_name(robot, "robot")
        self.connection, self.http, self.queue_size = connection, http, queue_size
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, name=f"{service} loop", daemon=True)
        self.runner: ScriptRunner | None = None
        self.arbiter: Arbiter | None = None
        self._running: asyncio.Task[None] | None = None
        self._http: web.AppRunner | None = None
        # Scripts accepted and answered, kept in a file for the next process of this bridge (see above).
        self.journal = IdJournal(journal_path(bus.keys.namespace, service, bus.origin.instance))
        self._cancelled: dict[str, str] = {}  # script id -> the Cancel's id, of the last RecentIds' size
        self._cancel_order = RecentIds()
        self._cancel_all: Cancel | None = None  # the latest cancel of everything

    # ---- lifecycle ---------------------------------------------------------------------------------
    def run(self) -> None:
        """Serve scripts, cancels and capabilities until SIGINT or SIGTERM, then :meth:`close`."""
        try:
            self.start()
            self.bus.serve()
        finally:
            self.close()

    def start(self) -> None:
        """Start the loop thread (client, runner, HTTP), then the bus subscriptions and the queryable."""
        self._thread.start()
        started = asyncio.run_coroutine_threadsafe(self._start(), self.loop)
        try:
            started.result(START_TIMEOUT)
        except FutureTimeout:
            started.cancel()
            raise TimeoutError(
                f"the {self.robot} connection ({self.connection.address}) did not open in {START_TIMEOUT:g} s"
            ) from None
        keys, robot = self.bus.keys, self.robot
        self._answer_unfinished()
        # A cancel may be what stops a robot next to a child: never shed, the sender waits instead. Its
        # subscription first, so that what is replayed of cancels tends to come before the scripts.
        self.bus.subscribe(
            keys.cancel(robot),
            Cancel,
            self._on_cancel,
            on_error=self._on_malformed,
            never_shed=True,
            replay=True,
        )
        self.bus.subscribe(
            keys.script(robot),
            ActionScript,
            self._on_script,
            on_error=self._on_malformed,
            on_shed=self._on_shed_script,
            replay=True,
        )
        self.bus.queryable(keys.capabilities(robot), None, lambda *_: self.capabilities())
        self.bus.subscribe(
            keys.reactive(robot),
            ReactiveAction,
            self._on_reactive,
            on_error=self._on_malformed,
            on_shed=self._on_shed_reactive,
        )
        # What is loaded by now lives as long as the bridge: out of the collector's full passes, which
        # would otherwise stop the loop (and the robot's next command) for milliseconds at a time.
        gc.collect()
        gc.freeze()
        log.info("bridge ready", robot=robot, at=self.connection.address, http=self.http_url)

    def close(self) -> None:
        """Cancel what runs and what waits (``shutdown``), close HTTP and the client, stop the loop."""
        if not self._thread.is_alive():
            return
        try:  # the runner's own wait is bounded in _close; this bounds a client that hangs closing
            asyncio.run_coroutine_threadsafe(self._close(), self.loop).result(3 * CLOSE_TIMEOUT)
        except FutureTimeout:
            log.error("the bridge did not stop in time", robot=self.robot)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(CLOSE_TIMEOUT)
        self.journal.close()
        if not self._thread.is_alive():
            self.loop.close()  # and with it the executor thread a connection may have closed in

    def capabilities(self) -> Capabilities:
        """What the robot does, and what it does instead of what it cannot (the runner's answer)."""
        assert self.runner is not None, "the bridge is not started"
        return self.runner.capabilities()

    @property
    def http_url(self) -> str | None:
        """The HTTP endpoint's base URL once it listens (with the port it got), else None."""
        if self._http is None or not self._http.addresses:
            return None
        host, port = self._http.addresses[0][:2]
        return f"http://{host}:{port}"

    async def _start(self) -> None:
        driver = await self.connection.open()
        self.arbiter = Arbiter(driver, robot=self.robot, origin=self.bus.origin, emit=self._emit_reactive)
        self.runner = ScriptRunner(
            driver,
            robot=self.robot,
            origin=self.bus.origin,
            emit=self._emit,
            queue_size=self.queue_size,
            parts=self.arbiter,
        )
        self._running = asyncio.get_running_loop().create_task(self.runner.run())
        if self.http is not None:
            await self._start_http(*self.http)

    async def _close(self) -> None:
        try:
            if self.runner is not None:
                try:
                    await asyncio.wait_for(self.runner.close(), CLOSE_TIMEOUT)
                except TimeoutError:
                    log.error("the script runner did not stop in time", robot=self.robot)
            if self.arbiter is not None:
                await asyncio.wait_for(self.arbiter.close(), CLOSE_TIMEOUT)
            if self._running is not None:
                self._running.cancel()  # done already, unless the runner hung above
                await asyncio.gather(self._running, return_exceptions=True)
            if self._http is not None:
                await self._http.cleanup()
        finally:  # whatever failed before, the robot's client must not outlive the bridge
            await self.connection.close()

    # ---- the bus -----------------------------------------------------------------------------------
    def _on_script(self, script: ActionScript, _: Received) -> None:
        if script.id in self.journal.earlier:  # taken before this bridge started: replayed to it
            log.info("script taken before a restart: not run again", script_id=script.id)
            return
        cancel = self._cancel_of(script)
        if cancel is not None:  # its cancel came first (a replay brings them in no set order)
            log.info("script cancelled before it came", script_id=script.id, by=cancel)
            self._emit(self._event(script, "cancelled", by=cancel))
            return
        if script.robot != self.robot:
            log.warning("script names another robot; running it anyway", robot=script.robot)
        log.info("script", intent=script.intent, script_id=script.id, actions=len(script.actionList))
        self._hand_over(self._started.submit, script)

    def _cancel_of(self, script: ActionScript) -> str | None:
        """The id of a Cancel already seen that stops ``script`` before it runs, if any."""
        by = self._cancelled.get(script.id)
        if by is not None:
            return by
        every = self._cancel_all
        if every is not None and script.time < every.time:
            return every.id
        return None

    def _answer_unfinished(self) -> None:
        """Answer each script an earlier process of this bridge accepted and never answered: it was killed
        (or its machine stopped) with the script accepted or running."""
        for script_id, intent_id in self.journal.unfinished(since=0.0):
            log.warning("script cut off by a restart", script_id=script_id)
            event = ScriptEvent(
                origin=self.bus.origin,
                intent_id=intent_id,
                script_id=script_id,
                robot=self.robot,
                status="failed",
                error=RESTARTED,
            )
            self._emit(event)

    def _event(self, script: ActionScript, status: str, **fields: str) -> ScriptEvent:
        return ScriptEvent(
            origin=self.bus.origin,
            intent_id=script.intent_id,
            script_id=script.id,
            robot=self.robot,
            status=status,  # type: ignore[arg-type]
            **fields,
        )

    def _on_shed_script(self, script: ActionScript, _: Received) -> None:
        """A script that found the bridge's bus queue full: never accepted, answered ``failed`` at once."""
        if script.id in self.journal.earlier:
            return
        log.warning("script shed: the bridge is overloaded", script_id=script.id)
        event = ScriptEvent(
            origin=self.bus.origin,
            intent_id=script.intent_id,
            script_id=script.id,
            robot=self.robot,
            status="failed",
            error=f"overloaded: the bridge's queue of {self.bus.queue_size} scripts is full",
        )
        self._emit(event)

    def _on_cancel(self, cancel: Cancel, _: Received) -> None:
        log.info("cancel", script_id=cancel.script_id, reason=cancel.reason)
        if cancel.script_id is None:
            if self._cancel_all is None or cancel.time > self._cancel_all.time:
                self._cancel_all = cancel
        elif self._cancel_order.add(cancel.script_id):
            self._cancelled[cancel.script_id] = cancel.id
            if len(self._cancelled) > 2 * self._cancel_order.capacity:  # forget what RecentIds forgot
                self._cancelled = {k: v for k, v in self._cancelled.items() if k in self._cancel_order}
        self._hand_over(self._started.cancel, cancel)

    def _on_reactive(self, action: ReactiveAction, _: Received) -> None:
        assert self.arbiter is not None, "the bridge is not started"
        self._hand_over(self.arbiter.submit, action)

    def _on_shed_reactive(self, action: ReactiveAction, _: Received) -> None:
        assert self.arbiter is not None, "the bridge is not started"
        self._hand_over(self.arbiter.shed, action)

    def _emit_reactive(self, event: ReactiveEvent) -> None:
        self.bus.publish(self.bus.keys.reactive_event(self.robot), event)

    @property
    def _started(self) -> ScriptRunner:
        assert self.runner is not None, "the bridge is not started"
        return self.runner

    def _hand_over(self, call: Callable[[T], object], msg: T) -> None:
        """Run ``call(msg)`` on the loop, in this callback's context (logs and trace follow)."""
        self.loop.call_soon_threadsafe(call, msg, context=contextvars.copy_context())

    def _on_malformed(self, err: MessageError, received: Received) -> None:
        log.warning("malformed message", key=received.key, error=str(err))
        error = Error(origin=self.bus.origin, error="malformed", message=str(err), key=received.key)
        self.bus.publish(self.bus.keys.error(self.service), error)

    def _emit(self, event: Event) -> None:
        if isinstance(event, ScriptEvent):  # written down before it is said: a kill right after loses nothing
            if event.status == "accepted":
                self.journal.take(event.script_id, event.intent_id)
            elif event.status in FINAL_SCRIPT_EVENTS:
                self.journal.mark("final", event.script_id)
        self.bus.publish(self.bus.keys.event(self.robot), event)

    # ---- HTTP --------------------------------------------------------------------------------------
    async def _start_http(self, host: str, port: int) -> None:
        from aiohttp import web

        http_guard.check_exposure(host)  # a bridge made in code, not from --http, is held to it too
        app = web.Application(
            middlewares=[http_guard.guard(host, http_guard.token_from())],
            client_max_size=MAX_PAYLOAD_BYTES,  # a bigger body is a 413 before it is read
        )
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
        from aiohttp import web

        body = await request.read()
        try:
            script = read_script(body, origin=self.bus.origin, robot=self.robot)
        except MessageError as err:
            return web.json_response({"error": str(err)}, status=400)
        # Through the bus, not straight to the runner: the recorder and the trace see it like any other.
        self.bus.publish(self.bus.keys.script(self.robot), script)
        return web.json_response({"script_id": script.id, "intent_id": script.intent_id}, status=202)

    async def _http_cancel(self, request: web.Request) -> web.Response:
        from aiohttp import web

        body = await request.read() or b"{}"
        try:
            if is_message(body):
                cancel = decode(body, Cancel)
            else:
                req = decode(body, CancelRequest)
                cancel = Cancel(origin=self.bus.origin, robot=self.robot, **msgspec.structs.asdict(req))
        except MessageError as err:
            return web.json_response({"error": str(err)}, status=400)
        self.bus.publish(self.bus.keys.cancel(self.robot), cancel)
        return web.json_response({"cancel_id": cancel.id}, status=202)

    async def _http_capabilities(self, _: web.Request) -> web.Response:
        from aiohttp import web

        return web.Response(body=encode(self.capabilities()), content_type="application/json")


def run_bridge(service: str, options: Callable[[], Opts], bridge: Callable[[Bus, Opts], RobotBridge]) -> int:
    """What a bridge's ``python -m`` does with its parsed options: build them (``options()``; a bad one,
    or a bad ``SAR_*`` variable, is exit 2 naming it), then serve ``bridge(bus, options)`` on the bus of
    the ``SAR_*`` variables until SIGINT or SIGTERM (exit 1 when the bus or the HTTP port fails)."""
    try:
        config = BusConfig.from_env()
        opts = options()
    except (ValueError, OSError) as err:  # ConfigError, KeyExprError, LimitError; a file not read
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure(service, config.instance, config.log_level)
    try:
        with Bus(service, config) as bus:
            bridge(bus, opts).run()
    except (BusError, OSError) as err:  # OSError: the HTTP port is taken
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0

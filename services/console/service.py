"""The console service: an aiohttp server for the page in ``static/`` and the bus behind it
(``python -m services.console --listen 127.0.0.1:8765``). It talks to the bus and nothing else:

| route | does | on the bus |
|---|---|---|
| `GET /` and `/static/*` | the page (HTML, CSS, JS in this package; no CDN) | |
| `GET /api/events` | server-sent events: every message under `sar/<ns>/**`, numbered, in batches | subscribes `**` |
| `GET /api/vocabulary` | intents and the values each descriptor allows (`shared/ontology.toml`) | |
| `GET /api/robots` | every robot bridge's capabilities | queries `robot/*/capabilities` |
| `GET /api/state` | the planner's merged state | queries `state` |
| `GET /api/coverage` | the model view: intents, methods, behaviours, states with none | queries `planner/coverage` |
| `POST /api/preview` | an intent planned, nothing executed: outcome, scripts, trace | queries `planner/plan` |
| `POST /api/intent` | an intent sent | puts `intent` |
| `POST /api/cancel` | one robot's script, or every robot's, cancelled | puts `robot/<robot>/cancel` |
| `POST /api/session` | a recording (JSONL or MCAP) read into the live view's entries | |

Bad input is a 400 whose ``error`` names the field. Who may call it: ``shared/http_guard.py`` (the
stack's one guard; here with the page's cookie, and JSON for whatever changes something).
The service announces itself (``alive/console/<instance>``) once the page is served.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any, Final

import msgspec
from aiohttp import web

from services.console import vocabulary
from services.console.hub import Hub
from shared import http_guard, logs
from shared.bus import Bus, BusError, RawSample, Received
from shared.config import BusConfig, ConfigError
from shared.messages import (
    ActionScript,
    AnyMessage,
    Cancel,
    Capabilities,
    Coverage,
    Descriptor,
    Error,
    Intent,
    IntentName,
    MessageError,
    Name,
    Outcome,
    Priority,
    StateUpdate,
    StateValue,
    decode,
)
from shared.records import RecordingError, TruncatedRecording, read

SERVICE: Final = "console"
STATIC: Final = Path(__file__).with_name("static")
MAX_RECORDING: Final = 256 * 1024 * 1024
BATCH_SECONDS: Final = 0.05  # server-sent events are flushed this often at most
COOKIE: Final = "sar_console"  # carries the token once the page was opened with /?token=
# What changes something is JSON, which a cross-site form cannot send; a recording is uploaded as bytes.
JSON: Final = frozenset({"application/json"})
BODIES: Final = {"*": JSON, "/api/session": JSON | {"application/octet-stream"}}
log = logs.get_logger("console")


class IntentRequest(msgspec.Struct, forbid_unknown_fields=True):
    """What the page sends to preview or send an intent."""

    intent: IntentName
    robots: tuple[Name, ...] = ()
    priority: Priority = 0
    conditions: dict[Descriptor, StateValue] = {}


class CancelRequest(msgspec.Struct, forbid_unknown_fields=True):
    """One robot (``robot``), or every robot in ``robots`` when ``robot`` is None."""

    robot: Name | None = None
    robots: tuple[Name, ...] = ()


def entry_json(key: str, payload: bytes, received_ns: int) -> str:
    """The page's entry for a message: ``{"key", "t" (ms), "type", "m"}`` or ``{"key", "t", "error"}``."""
    head = f'{{"key":{json.dumps(key)},"t":{received_ns / 1e6:.3f}'
    try:
        msg = decode(payload, AnyMessage)
    except MessageError as err:
        return f'{head},"error":{json.dumps(str(err))}}}'
    body = payload.decode()
    if "\n" in body or "\r" in body:  # a server-sent event's data is one line
        body = json.dumps(json.loads(body), separators=(",", ":"))
    return f'{head},"type":"{type(msg).__name__}","m":{body}}}'


class Console:
    """The bus side and the routes of one console."""

    def __init__(self, bus: Bus, hub: Hub) -> None:
        self.bus = bus
        self.hub = hub
        self.robots: tuple[str, ...] = ()

    def start(self) -> None:
        self.bus.subscribe_raw(self.bus.keys.everything(), self._on_sample)

    def _on_sample(self, sample: RawSample, received: Received) -> None:
        self.hub.push(entry_json(received.key, sample.payload, received.received_ns))

    async def _blocking(self, call: Any, *args: Any) -> Any:
        return await asyncio.get_running_loop().run_in_executor(None, call, *args)

    # ---- routes ------------------------------------------------------------------------------------
    def routes(self, app: web.Application) -> None:
        app.router.add_get("/", self.index)
        app.router.add_static("/static/", STATIC, append_version=False)
        app.router.add_get("/api/events", self.events)
        app.router.add_get("/api/vocabulary", self.vocabulary)
        app.router.add_get("/api/robots", self.capabilities)
        app.router.add_get("/api/state", self.state)
        app.router.add_get("/api/coverage", self.coverage)
        app.router.add_post("/api/preview", self.preview)
        app.router.add_post("/api/intent", self.intent)
        app.router.add_post("/api/cancel", self.cancel)
        app.router.add_post("/api/session", self.session)

    async def index(self, _: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html", headers=_NO_STORE)

    async def vocabulary(self, _: web.Request) -> web.Response:
        return web.json_response(
            {**vocabulary.vocabulary(), "namespace": self.bus.config.namespace, "robots": self.robots}
        )

    async def capabilities(self, _: web.Request) -> web.Response:
        replies = await self._blocking(
            lambda: self.bus.query(self.bus.keys.capabilities("*"), None, Capabilities, timeout=1.0)
        )
        found = sorted((r for r in replies if isinstance(r, Capabilities)), key=lambda c: c.robot)
        self.robots = tuple(c.robot for c in found)
        return _json({"robots": found})

    async def state(self, _: web.Request) -> web.Response:
        replies = await self._blocking(
            lambda: self.bus.query(self.bus.keys.state_query(), None, StateUpdate, timeout=1.0)
        )
        return _json({"sources": [r for r in replies if isinstance(r, StateUpdate)]})

    async def coverage(self, _: web.Request) -> web.Response:
        replies = await self._blocking(
            lambda: self.bus.query(self.bus.keys.coverage(), None, Coverage, timeout=60.0)
        )
        found = [r for r in replies if isinstance(r, Coverage)]
        if not found:
            errors = [r.message for r in replies if isinstance(r, Error)]
            return _error(503, "; ".join(errors) or "no planner answered planner/coverage")
        return _json(found[0])

    async def _intent(self, request: web.Request) -> Intent:
        try:
            body = await request.read()
            asked = msgspec.json.decode(body, type=IntentRequest)
        except (msgspec.ValidationError, msgspec.DecodeError) as err:
            raise _bad(f"bad intent request: {err}") from None
        refused = vocabulary.problems(asked.conditions)
        if refused:
            raise _bad("conditions outside the ontology: " + "; ".join(refused))
        return Intent(
            origin=self.bus.origin,
            intent=asked.intent,
            robots=asked.robots,
            priority=asked.priority,
            conditions=asked.conditions,
        )

    async def preview(self, request: web.Request) -> web.Response:
        intent = await self._intent(request)
        replies = await self._blocking(
            lambda: self.bus.query(self.bus.keys.plan(), intent, Outcome | ActionScript, timeout=5.0)
        )
        outcomes = [r for r in replies if isinstance(r, Outcome)]
        if not outcomes:
            errors = [r.message for r in replies if isinstance(r, Error)]
            return _error(503, "; ".join(errors) or "no planner answered planner/plan")
        return _json(
            {
                "intent": intent,
                "outcome": outcomes[0],
                "scripts": [r for r in replies if isinstance(r, ActionScript)],
            }
        )

    async def intent(self, request: web.Request) -> web.Response:
        intent = await self._intent(request)
        await self._blocking(self.bus.publish, self.bus.keys.intent(), intent)
        return _json({"intent": intent})

    async def cancel(self, request: web.Request) -> web.Response:
        try:
            asked = msgspec.json.decode(await request.read(), type=CancelRequest)
        except (msgspec.ValidationError, msgspec.DecodeError) as err:
            raise _bad(f"bad cancel request: {err}") from None
        robots = (asked.robot,) if asked.robot else (asked.robots or self.robots)
        if not robots:
            raise _bad("no robot to cancel: name one, or list them in `robots`")
        sent = []
        for robot in robots:
            cancel = Cancel(origin=self.bus.origin, robot=robot, reason="cancelled from the console")
            await self._blocking(self.bus.publish, self.bus.keys.cancel(robot), cancel)
            sent.append(cancel)
        return _json({"cancels": sent})

    async def session(self, request: web.Request) -> web.Response:
        if (request.content_length or 0) > MAX_RECORDING:
            raise _bad(f"a recording of at most {MAX_RECORDING // 2**20} MB")
        data = await request.read()
        if not data:
            raise _bad("the recording is empty")
        return web.json_response(await self._blocking(_read_recording, data))

    async def events(self, request: web.Request) -> web.StreamResponse:
        resumed = request.headers.get("Last-Event-ID")
        if resumed is not None:
            after = _int(resumed)
        elif "tail" in request.query:  # a page that opens now: the last few, not the whole ring
            after = max(0, self.hub.last - _int(request.query["tail"]))
        else:
            after = _int(request.query.get("after", "0"))
        backlog, page = self.hub.subscribe(after)
        response = web.StreamResponse(
            headers={
                "Content-Type": "text/event-stream",
                "Cache-Control": "no-store",
                "X-Accel-Buffering": "no",
            }
        )
        await response.prepare(request)
        try:
            await response.write(b"retry: 500\n\n")
            if backlog:
                await response.write(_batch(backlog))
            while True:
                try:
                    batch = await asyncio.wait_for(page.get(), timeout=15)
                except TimeoutError:
                    await response.write(b": keep-alive\n\n")
                    continue
                if batch is None:  # too slow: dropped; the page reconnects from its last id
                    break
                while not page.empty():  # what queued meanwhile goes in the same write
                    more = page.get_nowait()
                    if more is None:
                        break
                    batch = batch + more
                await response.write(_batch(batch))
                await asyncio.sleep(BATCH_SECONDS)
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        finally:
            self.hub.unsubscribe(page)
        return response


_NO_STORE: Final = {"Cache-Control": "no-store"}


def _batch(items: list[tuple[int, str]]) -> bytes:
    """One server-sent event holding a JSON array of entries; its id is the last entry's sequence."""
    return f"id: {items[-1][0]}\ndata: [{','.join(text for _, text in items)}]\n\n".encode()


def _read_recording(data: bytes) -> dict[str, Any]:
    with tempfile.NamedTemporaryFile(prefix="sar-console-", suffix=".rec") as tmp:
        tmp.write(data)
        tmp.flush()
        entries: list[dict[str, Any]] = []
        problem = ""
        try:
            for record in read(Path(tmp.name)):
                sample = record.sample()
                entry = json.loads(entry_json(record.key, sample.payload, record.received))
                entry["seq"] = len(entries) + 1
                entries.append(entry)
        except TruncatedRecording as err:
            problem = f"the recording ends early: {str(err).split(': ', 1)[-1]}"
        except RecordingError as err:
            if not entries:
                raise _bad(f"not a recording (JSONL or MCAP): {str(err).split(': ', 1)[-1]}") from None
            problem = str(err).split(": ", 1)[-1]
    return {"entries": entries, "count": len(entries), "problem": problem}


def _int(text: str) -> int:
    try:
        return max(0, int(text))
    except ValueError:
        return 0


def _json(value: Any, status: int = 200) -> web.Response:
    return web.Response(body=msgspec.json.encode(value), status=status, content_type="application/json")


def _error(status: int, text: str) -> web.Response:
    return web.json_response({"error": text}, status=status)


def _bad(text: str) -> web.HTTPBadRequest:
    return web.HTTPBadRequest(text=json.dumps({"error": text}), content_type="application/json")


# ---- the process ------------------------------------------------------------------------------------
def parse_listen(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT, e.g. 127.0.0.1:8765")
    return host.strip("[]"), int(port)


async def serve(config: BusConfig, host: str, port: int, token: str | None) -> int:
    guard = http_guard.guard(host, token, cookie=COOKIE, bodies=BODIES)
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    hub = Hub(loop)
    with Bus(SERVICE, config) as bus:
        console = Console(bus, hub)
        console.start()
        app = web.Application(middlewares=[guard], client_max_size=MAX_RECORDING)
        console.routes(app)
        runner = web.AppRunner(app, access_log=None, handler_cancellation=True)
        await runner.setup()
        site = web.TCPSite(runner, host, port)
        try:
            await site.start()
        except OSError as err:
            log.error("cannot listen", host=host, port=port, problem=str(err))
            await runner.cleanup()
            return 2
        bound = runner.addresses[0][1] if runner.addresses else port
        shown = f"[{host}]" if ":" in host else host
        url = f"http://{shown}:{bound}/"
        print(f"console on {url}", flush=True)
        log.info("console serving", url=url, namespace=config.namespace, token=bool(token))
        bus.announce()
        await stop.wait()
        await runner.cleanup()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.console", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--listen",
        type=parse_listen,
        default=("127.0.0.1", 8765),
        metavar="HOST:PORT",
        help="where the page is served (default: 127.0.0.1:8765; port 0: any free one)",
    )
    parser.add_argument("--token", help="required beyond the loopback (default: $SAR_HTTP_TOKEN)")
    args = parser.parse_args(argv)
    try:
        config = BusConfig.from_env()
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure(SERVICE, config.instance, config.log_level)
    host, port = args.listen
    try:
        token = http_guard.token_from(given=args.token)
        http_guard.check_exposure(host, given=token, what="the console")
    except http_guard.ExposureError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        return asyncio.run(serve(config, host, port, token))
    except BusError as err:
        log.error("bus failed", problem=str(err))
        return 1

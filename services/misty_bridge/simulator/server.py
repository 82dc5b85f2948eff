"""A simulated Misty II speaking Misty's HTTP + WebSocket API (``docs/robots/misty.md``).

The REST endpoints under ``/api/`` take the same argument names (case-insensitive keys, case-sensitive
values) and answer ``{"status": "Success", "result": true}`` with a ``Misty-Command-Version`` header, or
``{"status": "Failed", "error": ...}`` with HTTP 400 for a missing, mistyped, out-of-range or unknown
argument (stricter than the robot, which ignores unknown keys: a misspelt key is a bridge bug worth
seeing), 404 for an unknown endpoint and 501 for what is not simulated (``Units: position``, skills).

``ws://…/pubsub`` takes Misty's subscribe / unsubscribe messages, acknowledges a subscription first, and
sends ``TextToSpeechComplete`` events (``UtteranceId``, ``Error``, ``Interrupted``) for speech spoken with an
``UtteranceId``. Speech takes ``len(text) / CHARS_PER_SECOND`` seconds (times ``scale``) and queues
unless ``Flush`` is true; ``tts/stop`` interrupts it and everything queued.

For tests and the console, under ``/sim/``:
- ``GET /sim/calls[?since=N]`` the calls (seq, t, method, path, body, status, error) from ``seq`` N on;
  ``DELETE`` clears. The simulator keeps the last :data:`MAX_CALLS` (``seq`` keeps counting), so one
  that serves for hours keeps its memory, and the collector's full passes, bounded.
- ``GET /sim/state`` the pose (head, arms), eye image, LED, blinking, what is being said.
- ``POST /sim/faults`` ``{"path": "head", "status": 500, "delay": 0.0, "times": 1}``: the next ``times``
  calls to ``path`` (``*``: any) wait ``delay`` s, then fail with ``status`` (0: answer normally);
  ``DELETE /sim/faults`` clears them. ``POST /sim/disconnect`` closes every WebSocket.
- ``POST /sim/freeze`` ``{"seconds": 5}``: the robot hangs that long, as a busy or stuck Misty does:
  calls that come meanwhile (and new WebSockets) wait, then run in the order they came; events are
  held and sent after. Speech that was playing goes on (its end's event waits too).
- ``POST /sim/speech/abort``: speech stopped on the robot by someone else (its app, a skill): the
  utterance playing and those queued end with ``Interrupted: true``, as ``tts/stop`` would.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import math
import re
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Final

from aiohttp import WSMsgType, web

CHARS_PER_SECOND: Final = 15.0
MAX_CALLS: Final = 1_000
"""Calls kept for ``/sim/calls``, the most recent: what a test reads back after a script or a few (a
behaviour is at most a few dozen calls). At the soak's pace (about 4 calls a second) these fill in 4
minutes and then hold about 0.7 MiB; 10,000 held 6.8 MiB and took 40 minutes to fill, so a 30-minute
soak saw the simulator grow all along (``benchmarks/results/soak.md``)."""
COMMAND_VERSION: Final = "sim-1"
HEAD: Final = {"pitch": (-40.0, 26.0), "roll": (-40.0, 40.0), "yaw": (-81.0, 81.0)}
ARM: Final = (-29.0, 90.0)
BUILT_IN_EMOTIONS: Final = [
    "Admiration",
    "Aggressiveness",
    "Amazement",
    "Anger",
    "ApprehensionConcerned",
    "Contempt",
    "Disgust",
    "Disoriented",
    "EcstacyHilarious",
    "EcstacyStarryEyed",
    "Fear",
    "Grief",
    "Joy",
    "Joy2",
    "JoyGoofy",
    "JoyGoofy2",
    "JoyGoofy3",
    "Love",
    "Rage",
    "Rage2",
    "Rage3",
    "Rage4",
    "RemorseShame",
    "Sadness",
    "Surprise",
    "Terror",
    "Terror2",
    "TerrorLeft",
    "TerrorRight",
    "DefaultContent",
    "ContentLeft",
    "ContentRight",
    "Sleeping",
    "SleepingZZZ",
    "Sleepy",
]
SYSTEM_IMAGES: Final = ["SystemBlinkLarge", "SystemBlinkStandard"]  # the images Misty blinks with
IMAGES: Final = frozenset(f"e_{name}.jpg" for name in [*BUILT_IN_EMOTIONS, *SYSTEM_IMAGES])
TRANSITIONS: Final = ("Blink", "Breathe", "TransitOnce")
EVENT_TYPES: Final = frozenset({"TextToSpeechComplete"})


class ApiError(Exception):
    """A request Misty refuses: ``status`` is the HTTP code, the text the reply's ``error``."""

    def __init__(self, status: int, error: str) -> None:
        super().__init__(error)
        self.status = status


def bad(error: str) -> ApiError:
    return ApiError(400, error)


# ---- arguments -------------------------------------------------------------------------------------
class Args:
    """A request's arguments by case-insensitive name; :meth:`done` refuses any left unread."""

    def __init__(self, body: dict[str, Any]) -> None:
        self._values = {key.lower(): (key, value) for key, value in body.items()}
        self._read: set[str] = set()

    def _get(self, name: str, required: bool) -> Any:
        self._read.add(name.lower())
        key_value = self._values.get(name.lower())
        if key_value is None or key_value[1] is None:
            if required:
                raise bad(f"missing argument {name}")
            return None
        return key_value[1]

    def number(
        self, name: str, low: float, high: float, *, required: bool = True, integer: bool = False
    ) -> Any:
        value = self._get(name, required)
        if value is None:
            return None
        kinds = int if integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, kinds) or not math.isfinite(value):
            raise bad(f"{name} must be {'an integer' if integer else 'a number'}, not {value!r}")
        if not low <= value <= high:
            raise bad(f"{name} {value} is out of range {low:g}..{high:g}")
        return value

    def boolean(self, name: str, *, required: bool = False) -> bool | None:
        value = self._get(name, required)
        if value is not None and not isinstance(value, bool):
            raise bad(f"{name} must be true or false, not {value!r}")
        return value

    def text(self, name: str, *, required: bool = True, choices: tuple[str, ...] = ()) -> str | None:
        value = self._get(name, required)
        if value is None:
            return None
        if not isinstance(value, str) or (required and not value.strip()):
            raise bad(f"{name} must be a non-empty string, not {value!r}")
        if choices and value not in choices:
            raise bad(f"{name} {value!r} is not one of {', '.join(choices)}")
        return value

    def degrees(self, name: str, limits: tuple[float, float], units: str, *, required: bool = True) -> Any:
        """An angle in ``units`` (degrees or radians), checked against ``limits`` in degrees."""
        value = self.number(name, -math.inf, math.inf, required=required)
        if value is None:
            return None
        deg = math.degrees(value) if units == "radians" else float(value)
        if not limits[0] <= deg <= limits[1]:
            raise bad(f"{name} {value} {units} is out of range {limits[0]:g}..{limits[1]:g} degrees")
        return deg

    def units(self) -> str:
        units = self.text("Units", required=False, choices=("degrees", "radians", "position")) or "degrees"
        if units == "position":
            raise ApiError(501, "Units position is not simulated")
        return units

    def done(self) -> None:
        unknown = [key for lower, (key, _) in self._values.items() if lower not in self._read]
        if unknown:
            raise bad(f"unknown argument(s) {', '.join(unknown)}")


# ---- what the simulated robot is doing --------------------------------------------------------------
@dataclass(slots=True)
class Call:
    seq: int
    t: float
    method: str
    path: str
    body: Any
    status: int = 200
    error: str = ""


@dataclass
class Fault:
    path: str
    status: int = 500
    delay: float = 0.0
    times: int = 1


@dataclass
class State:
    head: dict[str, float] = field(default_factory=lambda: {"pitch": 0.0, "roll": 0.0, "yaw": 0.0})
    arms: dict[str, float] = field(default_factory=lambda: {"left": 90.0, "right": 90.0})
    image: str = "e_DefaultContent.jpg"
    led: tuple[int, int, int] = (0, 0, 0)
    blinking: bool = True
    saying: str = ""
    queued: int = 0
    moving: bool = False


@dataclass
class Utterance:
    text: str
    utterance_id: str | None
    seconds: float


class Speech:
    """Misty's text-to-speech: one utterance at a time, others queued; events on completion or stop."""

    def __init__(self, sim: MistySim) -> None:
        self.sim = sim
        self.queue: deque[Utterance] = deque()
        self.current: Utterance | None = None
        self._task: asyncio.Task[None] | None = None

    def speak(self, utterance: Utterance, flush: bool) -> None:
        if flush:
            self.stop()
        self.queue.append(utterance)
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._play())

    def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            self._task = None
        for utterance in [u for u in (self.current, *self.queue) if u is not None]:
            self.sim.complete(utterance, interrupted=True)
        self.current = None
        self.queue.clear()

    async def _play(self) -> None:
        while self.queue:
            self.current = self.queue.popleft()
            await asyncio.sleep(self.current.seconds)
            done, self.current = self.current, None
            self.sim.complete(done, interrupted=False)


@dataclass(eq=False)
class _Socket:
    ws: web.WebSocketResponse
    subscriptions: dict[str, str] = field(default_factory=dict)  # event name → event type


# ---- the server ------------------------------------------------------------------------------------
class MistySim:
    """The simulated robot and its aiohttp :attr:`app`; ``scale`` < 1 makes speech faster (its durations
    times ``scale``)."""

    def __init__(self, *, scale: float = 1.0, chars_per_second: float = CHARS_PER_SECOND) -> None:
        self.scale, self.chars_per_second = scale, chars_per_second
        self.state = State()
        self.calls: deque[Call] = deque(maxlen=MAX_CALLS)
        self._seq = itertools.count()
        self.faults: list[Fault] = []
        self.speech = Speech(self)
        self.sockets: set[_Socket] = set()
        self._t0: float | None = None
        self._thawed: asyncio.Event | None = None  # set while not frozen (made on the loop)
        self.app = web.Application()
        self.app.add_routes(
            [
                web.route("*", "/api/{path:.*}", self._api),
                web.get("/pubsub", self._pubsub),
                web.get("/sim/calls", self._get_calls),
                web.delete("/sim/calls", self._clear_calls),
                web.get("/sim/state", self._get_state),
                web.post("/sim/faults", self._add_fault),
                web.delete("/sim/faults", self._clear_faults),
                web.post("/sim/disconnect", self._disconnect),
                web.post("/sim/freeze", self._freeze),
                web.post("/sim/speech/abort", self._abort_speech),
            ]
        )
        self.app.on_shutdown.append(self._on_shutdown)

    def now(self) -> float:
        loop = asyncio.get_running_loop()
        if self._t0 is None:
            self._t0 = loop.time()
        return round(loop.time() - self._t0, 4)

    # ---- freezing --------------------------------------------------------------------------------
    def _thaw_event(self) -> asyncio.Event:
        if self._thawed is None:
            self._thawed = asyncio.Event()
            self._thawed.set()
        return self._thawed

    async def unfrozen(self) -> None:
        """Return once the robot is not frozen (at once if it is not)."""
        await self._thaw_event().wait()

    def freeze(self, seconds: float) -> None:
        """Hang the robot for ``seconds`` (see the module docstring)."""
        thawed = self._thaw_event()
        thawed.clear()
        asyncio.get_running_loop().call_later(seconds, thawed.set)

    # ---- REST ------------------------------------------------------------------------------------
    async def _api(self, request: web.Request) -> web.Response:
        path = request.match_info["path"].strip("/").lower()
        try:
            body: Any = await _body(request)  # taken in full, even by a frozen robot
        except ApiError as err:
            body = err
        await self.unfrozen()  # a call that came while frozen runs now, whether its caller waited or not
        call = Call(next(self._seq), self.now(), request.method, path, None)
        self.calls.append(call)
        try:
            if isinstance(body, ApiError):
                raise body
            call.body = body
            await self._inject_fault(path)
            result = self._perform(request.method, path, Args(call.body))
        except ApiError as err:
            call.status, call.error = err.status, str(err)
            return _reply({"status": "Failed", "error": str(err)}, err.status)
        return _reply({"status": "Success", "result": result}, 200)

    async def _inject_fault(self, path: str) -> None:
        fault = next((f for f in self.faults if f.path in ("*", path) and f.times > 0), None)
        if fault is None:
            return
        fault.times -= 1
        if fault.delay:
            await asyncio.sleep(fault.delay)
        if fault.status:
            raise ApiError(fault.status, f"simulated fault: HTTP {fault.status}")

    def _perform(self, method: str, path: str, args: Args) -> Any:
        endpoint = ENDPOINTS.get(path)
        if endpoint is None:
            raise ApiError(404, f"no endpoint {path}")
        if method != "POST":
            raise ApiError(405, f"{path} takes POST, not {method}")
        return endpoint(self, args)

    # ---- events ----------------------------------------------------------------------------------
    def complete(self, utterance: Utterance, *, interrupted: bool) -> None:
        """TextToSpeechComplete for ``utterance`` (Misty sends it only when the speech had an id)."""
        if utterance.utterance_id is None:
            return
        message = {"utteranceId": utterance.utterance_id, "error": "", "interrupted": interrupted}
        self.publish("TextToSpeechComplete", message)

    def publish(self, event_type: str, message: dict[str, Any]) -> None:
        for socket in list(self.sockets):
            for name, kind in socket.subscriptions.items():
                if kind == event_type and not socket.ws.closed:
                    data = json.dumps({"eventName": name, "message": message})
                    asyncio.get_running_loop().create_task(self._send(socket.ws, data))

    async def _send(self, ws: web.WebSocketResponse, data: str) -> None:
        await self.unfrozen()
        with contextlib.suppress(ConnectionError, RuntimeError):  # closed meanwhile: lost, as on Misty
            await ws.send_str(data)

    async def _pubsub(self, request: web.Request) -> web.WebSocketResponse:
        await self.unfrozen()
        ws = web.WebSocketResponse()
        await ws.prepare(request)
        socket = _Socket(ws)
        self.sockets.add(socket)
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await ws.send_str(json.dumps(self._operation(socket, msg.data)))
        finally:
            self.sockets.discard(socket)
        return ws

    def _operation(self, socket: _Socket, data: str) -> dict[str, Any]:
        """Misty's answer to a subscribe / unsubscribe message."""
        try:
            request = {k.lower(): v for k, v in json.loads(data).items()}
        except (ValueError, AttributeError):
            return {"eventName": "", "message": "Registration Status: Failed, not a JSON object"}
        name, kind = str(request.get("eventname") or ""), request.get("type")
        operation = str(request.get("operation", "")).lower()
        if operation == "unsubscribe" and name in socket.subscriptions:
            del socket.subscriptions[name]
            return {"eventName": name, "message": f"Registration Status: API event unregistered: {name}"}
        if operation != "subscribe" or not name or kind not in EVENT_TYPES:
            why = f"operation {operation!r}, type {kind!r}, event name {name!r}"
            return {"eventName": name, "message": f"Registration Status: Failed, {why} not supported"}
        socket.subscriptions[name] = kind
        return {"eventName": name, "message": f"Registration Status: API event registered: {name}"}

    # ---- /sim ------------------------------------------------------------------------------------
    async def _get_calls(self, request: web.Request) -> web.Response:
        since = int(request.query.get("since", "0"))
        return web.json_response([asdict(c) for c in self.calls if c.seq >= since])

    async def _clear_calls(self, _: web.Request) -> web.Response:
        self.calls.clear()
        return web.json_response({"cleared": True})

    async def _get_state(self, _: web.Request) -> web.Response:
        state = self.state
        state.saying = self.speech.current.text if self.speech.current else ""
        state.queued = len(self.speech.queue)
        return web.json_response(asdict(state))

    async def _add_fault(self, request: web.Request) -> web.Response:
        fault = Fault(**await request.json())
        self.faults.append(fault)
        return web.json_response(asdict(fault))

    async def _clear_faults(self, _: web.Request) -> web.Response:
        self.faults.clear()
        return web.json_response({"cleared": True})

    async def _disconnect(self, _: web.Request) -> web.Response:
        for socket in list(self.sockets):
            await socket.ws.close()
        return web.json_response({"closed": True})

    async def _freeze(self, request: web.Request) -> web.Response:
        seconds = float((await request.json()).get("seconds", 0))
        self.freeze(seconds)
        return web.json_response({"frozen": seconds})

    async def _abort_speech(self, _: web.Request) -> web.Response:
        self.speech.stop()
        return web.json_response({"aborted": True})

    async def _on_shutdown(self, _: web.Application) -> None:
        self.speech.stop()
        for socket in list(self.sockets):
            await socket.ws.close()


async def _body(request: web.Request) -> dict[str, Any]:
    if request.method == "GET":
        return dict(request.query)
    text = await request.text()
    if not text.strip():
        return {}
    try:
        body = json.loads(text)
    except ValueError as err:
        raise bad(f"body is not JSON: {err}") from None
    if not isinstance(body, dict):
        raise bad("body must be a JSON object")
    return body


def _reply(body: dict[str, Any], status: int) -> web.Response:
    return web.json_response(body, status=status, headers={"Misty-Command-Version": COMMAND_VERSION})


# ---- endpoints: check every argument, then act -------------------------------------------------------
def _speak(sim: MistySim, args: Args) -> bool:
    text = args.text("Text")
    flush = args.boolean("Flush") or False
    utterance_id = args.text("UtteranceId", required=False)
    args.number("Pitch", -math.inf, math.inf, required=False)
    args.number("SpeechRate", 0, math.inf, required=False)
    args.text("Voice", required=False)
    args.text("Language", required=False)
    args.done()
    assert text is not None
    spoken = re.sub(r"<[^>]*>", "", text)  # SSML tags take no time
    seconds = len(spoken) / sim.chars_per_second * sim.scale
    sim.speech.speak(Utterance(text, utterance_id, seconds), flush)
    return True


def _tts_stop(sim: MistySim, args: Args) -> bool:
    args.done()
    sim.speech.stop()
    return True


def _led(sim: MistySim, args: Args) -> bool:
    rgb = tuple(args.number(c, 0, 255, integer=True) for c in ("red", "green", "blue"))
    args.done()
    sim.state.led = rgb  # type: ignore[assignment]
    return True


def _led_transition(sim: MistySim, args: Args) -> bool:
    colours = [
        args.number(c, 0, 255, integer=True) for c in ("Red", "Green", "Blue", "Red2", "Green2", "Blue2")
    ]
    args.text("TransitionType", choices=TRANSITIONS)
    args.number("TimeMs", 4, math.inf, integer=True)  # Misty: TimeMs > 3
    args.done()
    sim.state.led = tuple(colours[:3])  # type: ignore[assignment]
    return True


def _arm(sim: MistySim, args: Args) -> bool:
    arm = args.text("Arm", choices=("left", "right", "both"))
    units = args.units()
    position = args.degrees("Position", ARM, units)
    args.number("Velocity", 0, 100, required=False)
    args.done()
    for side in ("left", "right") if arm == "both" else (arm,):
        sim.state.arms[str(side)] = position
    return True


def _arms_set(sim: MistySim, args: Args) -> bool:
    units = args.units()
    positions = {
        side: args.degrees(f"{side}ArmPosition", ARM, units, required=False) for side in ("Left", "Right")
    }
    velocities = [args.number(f"{side}ArmVelocity", 0, 100, required=False) for side in ("Left", "Right")]
    duration = args.number("Duration", 0, math.inf, required=False)
    args.done()
    if all(p is None for p in positions.values()):
        raise bad("give LeftArmPosition, RightArmPosition or both")
    if duration is not None and any(v is not None for v in velocities):
        raise bad("give arm velocities or Duration, not both")
    for side, position in positions.items():
        if position is not None:
            sim.state.arms[side.lower()] = position
    return True


def _head(sim: MistySim, args: Args) -> bool:
    units = args.units()
    pose = {axis: args.degrees(axis.title(), HEAD[axis], units, required=False) for axis in HEAD}
    velocity = args.number("Velocity", 0, 100, required=False)
    duration = args.number("Duration", 0, math.inf, required=False)
    args.done()
    if all(v is None for v in pose.values()):
        raise bad("give Pitch, Roll or Yaw")
    if (velocity is None) == (duration is None):
        raise bad("give exactly one of Velocity or Duration")
    sim.state.head.update({axis: value for axis, value in pose.items() if value is not None})
    sim.state.moving = True
    return True


def _display_image(sim: MistySim, args: Args) -> bool:
    name = args.text("FileName")
    args.number("Alpha", 0, 1, required=False)
    args.text("Layer", required=False)
    args.done()
    if name not in IMAGES:
        raise bad(f"no image {name!r} on the robot")
    sim.state.image = str(name)
    return True


def _display_settings(sim: MistySim, args: Args) -> bool:
    revert = args.boolean("RevertToDefault", required=True)
    args.done()
    if revert:
        sim.state.image = "e_DefaultContent.jpg"
    return True


def _blink(sim: MistySim, args: Args) -> bool:
    blink = args.boolean("Blink", required=True)
    args.done()
    sim.state.blinking = bool(blink)
    return True


def _audio_play(sim: MistySim, args: Args) -> bool:
    args.text("FileName")
    args.number("Volume", 0, 100, required=False)
    args.done()
    return True


def _halt(sim: MistySim, args: Args) -> bool:
    args.done()
    sim.state.moving = False
    return True


def _skills(sim: MistySim, args: Args) -> bool:
    raise ApiError(501, "skills are not simulated: the bridge drives Misty over REST")


ENDPOINTS: Final[dict[str, Callable[[MistySim, Args], Any]]] = {
    "tts/speak": _speak,
    "tts/stop": _tts_stop,
    "led": _led,
    "led/transition": _led_transition,
    "arms": _arm,
    "arms/set": _arms_set,
    "head": _head,
    "images/display": _display_image,
    "display/settings": _display_settings,
    "blink": _blink,
    "audio/play": _audio_play,
    "halt": _halt,
    "skills/start": _skills,
    "skills/event": _skills,
}


# ---- running it ------------------------------------------------------------------------------------
class Running:
    """A simulator serving on ``host:port`` (``port`` 0: a free one); :attr:`url` is its base URL."""

    def __init__(self, sim: MistySim, runner: web.AppRunner, port: int, host: str) -> None:
        self.sim, self._runner, self.port = sim, runner, port
        self.url = f"http://{host}:{port}"

    async def close(self) -> None:
        await self._runner.cleanup()


async def start(sim: MistySim | None = None, *, host: str = "127.0.0.1", port: int = 0) -> Running:
    """Serve ``sim`` (a new one by default) until :meth:`Running.close`."""
    sim = sim or MistySim()
    runner = web.AppRunner(sim.app, access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    await site.start()
    bound = runner.addresses[0][1]
    return Running(sim, runner, bound, host)

"""Reachy Mini's daemon as the bridge speaks to it: its REST API and its move WebSockets (aiohttp).

The daemon (``reachy-mini-daemon``, Pollen Robotics' own; ``docs/robots/reachy.md``) is the robot's
API, on the robot's computer or the one it is plugged into, and also its simulation (``--mockup-sim``).
This module speaks only that protocol: no ``reachy_mini`` import. Every pose sent is a whole
:class:`~services.reachy_bridge.mapping.Pose` (head roll, pitch, yaw; body yaw; antennas), every value
clamped into :data:`LIMITS` first (the daemon checks none of them: it took a 115° pitch and moved the
head elsewhere) and converted to radians.

- Targets, the way the driver moves the robot: :meth:`ReachyClient.set_target` (``POST
  /api/move/set_target``) sets a pose at once and answers whether the daemon took it (it ignores targets
  while one of its own moves runs); :meth:`ReachyClient.stream_target` sends one on the WebSocket
  ``/api/move/ws/set_target`` (connected on first use, :meth:`open_target_stream`), which answers nothing
  but a refusal: each refusal's ``detail`` goes to :attr:`ReachyClient.on_target_error`.
- The daemon's own moves (someone else's goto, a recorded move): while one runs, the daemon ignores
  targets. Its move events come on the WebSocket ``/api/move/ws/updates``, kept connected with backoff
  (the client's event stream); every ``move_started`` goes to :attr:`ReachyClient.on_move_started`.
  :meth:`running` (``GET /api/move/running``) lists them, :meth:`stop_move` (``POST /api/move/stop``)
  stops one.
- Sound: :meth:`upload_sound` (``POST /api/media/sounds/upload``, multipart), :meth:`play_sound`,
  :meth:`stop_sound` (``POST /api/media/play_sound`` / ``stop_sound``). The daemon has no text-to-speech.
- State: :meth:`state` (``GET /api/state/full``), the pose the robot reports, in degrees.

The lifecycle (the HTTP session, the event WebSocket kept connected and reconnected at once when the
daemon answers again) is the shared one of ``shared/robot_http.py``: a call that could not be sent
(refused, connect timeout) is tried again with backoff, ``attempts`` times in all; one whose answer was
lost is never sent again (:class:`ReachyAnswerLost`: it may have run); any other failure is a
:class:`ReachyError` naming the call and the daemon's answer.
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Callable, Mapping
from typing import Any, Final

import aiohttp

from services.reachy_bridge.mapping import Pose
from shared import logs
from shared.robot_http import AnswerLost, Reply, Retry, RobotCallError, RobotHttpClient
from shared.robot_limits import Limits, Range

__all__ = ["LIMITS", "ReachyAnswerLost", "ReachyClient", "ReachyError", "ReachyUnreachable", "Retry"]

log = logs.get_logger("reachy_bridge.client")

LIMITS: Final = Limits(
    {
        # Pollen Robotics, Reachy Mini SDK "Core concepts", safety limits (degrees); see docs/robots/reachy-mini.md
        "head.pitch": Range(-40, 40, "deg"),
        "head.roll": Range(-40, 40, "deg"),
        "head.yaw": Range(-180, 180, "deg"),
        "body.yaw": Range(-160, 160, "deg"),
        # the head's yaw relative to the body's: the page and the daemon's kinematics
        # (reachy_mini/kinematics/analytical_kinematics.py, max_relative_yaw) give 65°; measured against
        # the daemon, a tilted head near 65° is out of reach (its IK turns the body instead): within 55°
        # every tilt up to 35° lands (tests/test_reachy.py)
        "head.yaw_from_body": Range(-55, 55, "deg"),
        # the head's tilt from upright, pitch and roll together (acos(cos roll · cos pitch)): the cone of
        # the package's Placo kinematics (reachy_mini/kinematics/placo_kinematics.py, "to avoid the head
        # from looking too far up or down"); roll and pitch of 40° each are out of reach
        "head.tilt": Range(0, 35, "deg"),
        # each antenna's joint range in the package's URDF (descriptions/reachy_mini/urdf/robot.urdf): ±π
        "antenna": Range(-180, 180, "deg"),
        # a goto's duration must be positive (the SDK refuses 0); longer than 10 s is never meant here
        "move.duration": Range(0.01, 10, "s"),
        "volume": Range(0, 100, "%"),
    }
)
MOVE_EVENTS: Final = "/api/move/ws/updates"
TARGETS: Final = "/api/move/ws/set_target"
UPLOAD_TIMEOUT: Final = 30.0  # seconds for a sound upload's answer (see upload_sound)


class ReachyError(RobotCallError):
    """The daemon refused or failed a call; the text names the call and the daemon's error."""


class ReachyUnreachable(ReachyError):
    """The daemon could not be reached for a call, however often it was tried (it never got it)."""


class ReachyAnswerLost(ReachyError, AnswerLost):
    """A call reached the daemon (or may have) but its answer was lost: not sent again."""


class ReachyClient(RobotHttpClient):
    """The daemon at ``url`` (``http://<host>:8000``); use ``async with`` or :meth:`start` / :meth:`close`."""

    robot_title = "the Reachy Mini daemon"
    events_path = MOVE_EVENTS
    error = ReachyError
    unreachable = ReachyUnreachable
    answer_lost = ReachyAnswerLost

    def __init__(
        self,
        url: str,
        *,
        limits: Limits = LIMITS,
        timeout: float = 5.0,
        retry: Retry = Retry(),  # noqa: B008 - frozen
    ) -> None:
        super().__init__(url, timeout=timeout, retry=retry)
        self.limits = limits
        self._targets: aiohttp.ClientWebSocketResponse | None = None
        self._targets_reader: asyncio.Task[None] | None = None
        self._targets_opening = asyncio.Lock()
        self.on_target_error: Callable[[str], None] | None = None
        """Called with the daemon's ``detail`` of each target it refused on the target stream."""
        self.on_move_started: Callable[[str], None] | None = None
        """Called with the uuid of every move the daemon starts (anyone's)."""

    @property
    def listening(self) -> asyncio.Event:
        """The move-event stream is up (:attr:`stream_up`)."""
        return self.stream_up

    # ---- moves -------------------------------------------------------------------------------------
    def clamp(self, pose: Pose) -> Pose:
        """``pose`` inside :data:`LIMITS`: each axis in its range, and the head's yaw within reach of
        the body's (the body is placed first, the head follows)."""
        lim = self.limits
        body = lim.clamp("body.yaw", pose.body_yaw)
        yaw = lim.clamp("head.yaw", pose.yaw)
        yaw = body + lim.clamp("head.yaw_from_body", yaw - body)
        roll, pitch = _within_tilt(
            lim, lim.clamp("head.roll", pose.roll), lim.clamp("head.pitch", pose.pitch)
        )
        return Pose(
            roll=roll,
            pitch=pitch,
            yaw=lim.clamp("head.yaw", yaw),
            body_yaw=body,
            antennas=(lim.clamp("antenna", pose.antennas[0]), lim.clamp("antenna", pose.antennas[1])),
        )

    async def open_target_stream(self) -> None:
        """Connect the target stream (WebSocket ``/api/move/ws/set_target``) unless it is; ReachyError
        naming it if it cannot be."""
        async with self._targets_opening:
            if self._targets is not None and not self._targets.closed:
                return
            if self._http is None:
                raise ReachyError(f"WebSocket {TARGETS}: the client is not started")
            scheme, rest = self.url.split("://", 1)
            url = f"{'wss' if scheme == 'https' else 'ws'}://{rest}{TARGETS}"
            try:
                self._targets = await self._http.ws_connect(
                    url, heartbeat=10, timeout=aiohttp.ClientWSTimeout(ws_receive=None, ws_close=self.timeout)
                )
            except (aiohttp.ClientError, OSError, TimeoutError) as err:
                raise ReachyError(f"no target stream at {url}: {type(err).__name__}: {err}") from None
            self._targets_reader = asyncio.ensure_future(self._read_targets(self._targets))

    async def stream_target(self, pose: Pose) -> None:
        """Send ``pose`` (clamped) on the target stream; nothing is awaited but the sending (the daemon
        answers a refusal only, to :attr:`on_target_error`). ReachyError if it could not be sent."""
        await self.open_target_stream()
        assert self._targets is not None
        head, antennas, body_yaw = _wire(self.clamp(pose))
        body = {"target_head_pose": head, "target_antennas": antennas, "target_body_yaw": body_yaw}
        try:
            await self._targets.send_str(json.dumps(body))
        except (aiohttp.ClientError, ConnectionError, RuntimeError) as err:
            raise ReachyError(f"WebSocket {TARGETS}: {type(err).__name__}: {err} (not sent)") from None

    async def _read_targets(self, ws: aiohttp.ClientWebSocketResponse) -> None:
        async for message in ws:
            if message.type != aiohttp.WSMsgType.TEXT:
                continue
            try:
                answer = json.loads(message.data)
            except ValueError:
                continue
            if isinstance(answer, dict) and answer.get("status") == "error" and self.on_target_error:
                self.on_target_error(str(answer.get("detail") or "no detail"))

    async def close(self) -> None:
        if self._targets is not None:
            await self._targets.close()
        if self._targets_reader is not None:
            await asyncio.gather(self._targets_reader, return_exceptions=True)
        await super().close()

    async def set_target(self, pose: Pose) -> bool:
        """Set ``pose`` (clamped) at once, ``POST /api/move/set_target``; False if the daemon ignored it
        because a move runs (it says so rather than fight the move)."""
        head, antennas, body_yaw = _wire(self.clamp(pose))
        body = {"target_head_pose": head, "target_antennas": antennas, "target_body_yaw": body_yaw}
        reply = await self.call("POST", "/api/move/set_target", body)
        return not (isinstance(reply, dict) and reply.get("status") == "ignored")

    async def stop_move(self, uuid: str) -> bool:
        """Stop the move ``uuid``; False if the daemon no longer runs it (it ended meanwhile)."""
        try:
            await self.call("POST", "/api/move/stop", {"uuid": uuid})
        except ReachyError:
            # the daemon answers a uuid it no longer runs with HTTP 500 (a KeyError inside)
            if uuid not in await self.running():
                return False
            raise
        return True

    async def running(self) -> list[str]:
        """The uuids of the moves the daemon runs now (ours or anyone's)."""
        reply = await self.call("GET", "/api/move/running")
        return [str(m["uuid"]) for m in reply if isinstance(m, dict) and "uuid" in m]

    # ---- sound -------------------------------------------------------------------------------------
    async def upload_sound(self, name: str, data: bytes) -> None:
        """Store ``data`` as the daemon's sound file ``name`` (a ``.wav``; replaced if it exists)."""
        form = aiohttp.FormData()
        form.add_field("file", data, filename=name, content_type="audio/wav")
        # The daemon decodes the whole file (GStreamer) before it answers: seconds for a long phrase on a
        # busy computer, so the answer gets longer than a move's.
        await self.call("POST", "/api/media/sounds/upload", form=form, read_timeout=UPLOAD_TIMEOUT)

    async def play_sound(self, name: str) -> None:
        await self.call("POST", "/api/media/play_sound", {"file": name})

    async def stop_sound(self) -> None:
        await self.call("POST", "/api/media/stop_sound")

    # ---- state -------------------------------------------------------------------------------------
    async def state(self) -> Pose:
        """The pose the daemon reports now (degrees), head position aside."""
        params = {"with_head_pose": "true", "with_antenna_positions": "true", "with_body_yaw": "true"}
        reply = await self.call("GET", "/api/state/full", params=params)
        try:
            head, antennas = reply["head_pose"], reply["antennas_position"]
            return Pose(
                roll=math.degrees(head["roll"]),
                pitch=math.degrees(head["pitch"]),
                yaw=math.degrees(head["yaw"]),
                body_yaw=math.degrees(reply["body_yaw"]),
                antennas=(math.degrees(antennas[0]), math.degrees(antennas[1])),
            )
        except (KeyError, TypeError, IndexError) as err:
            raise ReachyError(f"GET /api/state/full: unexpected reply ({err!r}): {reply!r}") from None

    async def status(self) -> dict[str, Any]:
        reply = await self.call("GET", "/api/daemon/status")
        return reply if isinstance(reply, dict) else {}

    # ---- HTTP --------------------------------------------------------------------------------------
    async def call(
        self,
        method: str,
        path: str,
        body: Mapping[str, Any] | None = None,
        *,
        params: Mapping[str, str] | None = None,
        form: aiohttp.FormData | None = None,
        read_timeout: float | None = None,
    ) -> Any:
        """``method path`` with a JSON ``body`` (or a multipart ``form``); the decoded reply, or
        :class:`ReachyError` (see the module docstring). ``read_timeout``: seconds to wait for the answer,
        when a call's own work takes longer than :attr:`timeout`."""
        kwargs: dict[str, Any] = {"params": params}
        if read_timeout is not None:
            kwargs["timeout"] = aiohttp.ClientTimeout(
                total=None, connect=self.timeout, sock_connect=self.timeout, sock_read=read_timeout
            )
        if form is not None:
            kwargs["data"] = form
        elif body is not None or method == "POST":
            kwargs["json"] = dict(body or {})
        return _result(method, path, await self.request(method, path, **kwargs))

    # ---- events ------------------------------------------------------------------------------------
    def _deliver(self, event: Any) -> None:
        if isinstance(event, dict) and event.get("type") == "move_started" and self.on_move_started:
            self.on_move_started(str(event.get("uuid", "")))


def tilt_of(roll: float, pitch: float) -> float:
    """The head's tilt from upright (degrees) at ``roll`` and ``pitch``: the angle its axis makes with
    the vertical, whatever the yaw."""
    cos = math.cos(math.radians(roll)) * math.cos(math.radians(pitch))
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def _within_tilt(limits: Limits, roll: float, pitch: float) -> tuple[float, float]:
    """``roll`` and ``pitch`` scaled down together, if need be, until the tilt is within ``head.tilt``
    (the head leans the same way, less)."""
    tilt = tilt_of(roll, pitch)
    allowed = limits.clamp("head.tilt", tilt)
    if allowed >= tilt:
        return roll, pitch
    low, high = 0.0, 1.0
    for _ in range(40):  # bisection on the shared factor: tilt grows with it
        mid = (low + high) / 2
        if tilt_of(roll * mid, pitch * mid) <= allowed:
            low = mid
        else:
            high = mid
    return roll * low, pitch * low


def _wire(pose: Pose) -> tuple[dict[str, float], list[float], float]:
    """A clamped pose as the daemon takes it: head pose (metres, radians), antennas, body yaw (radians)."""
    head = {
        "x": 0.0,
        "y": 0.0,
        "z": 0.0,
        "roll": math.radians(pose.roll),
        "pitch": math.radians(pose.pitch),
        "yaw": math.radians(pose.yaw),
    }
    return head, [math.radians(a) for a in pose.antennas], math.radians(pose.body_yaw)


def _result(method: str, path: str, reply: Reply) -> Any:
    body = reply.json()
    if 200 <= reply.status < 300:
        return body
    detail = body.get("detail") if isinstance(body, dict) else reply.body[:200].decode("utf-8", "replace")
    raise ReachyError(f"{method} {path}: HTTP {reply.status} ({detail or 'no detail'})")

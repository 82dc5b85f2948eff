"""An async client of Misty II's REST API and WebSocket event stream (both aiohttp).

The facts it follows are in ``docs/robots/misty.md``, with their sources. Every numeric argument goes
through :data:`MISTY_LIMITS` (or the limits given) before it is sent, so nothing out of range reaches the
robot, whoever calls the client.

- REST: ``POST http://<robot>/api/<path>`` with a JSON body. A reply that is not 2xx, or says
  ``"status": "Failed"``, raises :class:`MistyError` naming the call, the HTTP code and Misty's error.
- The lifecycle (one aiohttp session with keep-alive connections, the event WebSocket kept connected)
  is the shared one of ``shared/robot_http.py``: a call is sent at most once once it may have reached
  the robot (a read timeout or a dropped reply: :class:`MistyAnswerLost`, never re-sent, speech and motion
  alike); one that provably did not (refused, connect timeout) or that Misty answered 503 (updating) is
  tried again with backoff. When the tries run out: :class:`MistyUnreachable`.
- A ``tts/speak`` whose answer was lost may be spoken when Misty resumes: :meth:`MistyClient.speak` then
  sends ``tts/stop`` (harmless if nothing is said) so that it is not, and fails.
- Events: one WebSocket to ``ws://<robot>/pubsub`` subscribed to ``TextToSpeechComplete``, reconnected
  with backoff whenever it drops and at once when Misty answers a call again. :meth:`MistyClient.speak`
  sends an ``UtteranceId`` and returns a future that the event with that id resolves (``Interrupted`` or
  ``Aborted`` → :class:`~shared.script_runner.Interrupted`, whatever ``Error`` says then; another
  ``Error`` → :class:`MistyError`). Speech needs the stream (else no one would know when it ends):
  without it, or if it drops before the event, the speech fails with an error that says so.
"""

from __future__ import annotations

import asyncio
import json
import uuid
from collections.abc import Mapping
from typing import Any, Final

import aiohttp

from shared import logs
from shared.robot_http import AnswerLost, Reply, Retry, RobotCallError, RobotHttpClient, field_of
from shared.robot_limits import Limits, Range
from shared.script_runner import Interrupted

__all__ = ["MISTY_LIMITS", "MistyAnswerLost", "MistyClient", "MistyError", "MistyUnreachable", "Retry"]

log = logs.get_logger("misty_bridge.client")

MISTY_LIMITS: Final = Limits(
    {
        # the documented ranges (degrees); measured ones differ per robot: calibrate with --limits
        "head.pitch": Range(-40, 26, "deg"),  # -40 up … 26 down
        "head.roll": Range(-40, 40, "deg"),  # -40 left … 40 right (the robot's own)
        "head.yaw": Range(-81, 81, "deg"),  # -81 right … 81 left (the robot's own)
        "arm.position": Range(-29, 90, "deg"),  # -29 up, 0 forward, 90 down
        "velocity": Range(0, 100, "%"),
        "head.duration": Range(0.1, 10, "s"),
        "arm.duration": Range(0.1, 10, "s"),
        "led": Range(0, 255),
        "display.alpha": Range(0, 1),
        "audio.volume": Range(0, 100, "%"),
    }
)
TTS_EVENT: Final = "TextToSpeechComplete"
JSON: Final = {"Content-Type": "application/json"}
BUSY: Final = frozenset({503})  # Misty updating: the call was not taken, so it may go again


class MistyError(RobotCallError):
    """Misty refused or failed a call; the text names the call and Misty's error."""


class MistyUnreachable(MistyError):
    """Misty could not be reached for a call, however often it was tried (it never got it)."""


class MistyAnswerLost(MistyError, AnswerLost):
    """A call reached Misty (or may have) but its answer was lost: it may have run, and was not re-sent."""


class MistyClient(RobotHttpClient):
    """Misty at ``url`` (``http://<robot-ip>``); use ``async with`` or :meth:`start` / :meth:`close`."""

    robot_title = "Misty"
    events_path = "/pubsub"
    error = MistyError
    unreachable = MistyUnreachable
    answer_lost = MistyAnswerLost

    def __init__(
        self,
        url: str,
        *,
        limits: Limits = MISTY_LIMITS,
        timeout: float = 3.0,
        retry: Retry = Retry(attempts=4),  # noqa: B008 - frozen
        event_name: str = "sar-bridge-tts",
    ) -> None:
        super().__init__(url, timeout=timeout, retry=retry, retry_statuses=BUSY)
        self.limits, self.event_name = limits, event_name
        self._utterances: dict[str, asyncio.Future[None]] = {}
        self._stops: set[asyncio.Task[None]] = set()

    @property
    def subscribed(self) -> asyncio.Event:
        """The event stream is up and subscribed (:attr:`stream_up`)."""
        return self.stream_up

    # ---- REST --------------------------------------------------------------------------------------
    async def call(self, path: str, body: Mapping[str, Any] | None = None) -> Any:
        """POST ``body`` to ``api/<path>``; Misty's ``result``, or :class:`MistyError` (see the module doc)."""
        data = json.dumps(dict(body or {}))
        try:
            reply = await self.request("POST", f"/api/{path}", data=data, headers=JSON)
        except MistyError as err:  # the shared client names the call by its URL path; Misty's by its own
            raise type(err)(str(err).replace(f"POST /api/{path}", f"POST {path}", 1)) from None
        return _result(path, reply)

    async def speak(
        self, text: str, *, flush: bool = False, utterance_id: str | None = None
    ) -> asyncio.Future[None]:
        """Say ``text`` (queued behind current speech unless ``flush``); the future of its completion."""
        try:
            await self.wait_stream(self.timeout)
        except MistyError as err:
            raise MistyError(f"POST tts/speak: {err}") from None
        uid = utterance_id or f"sar-{uuid.uuid4().hex}"
        done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        done.add_done_callback(_retrieve)
        self._utterances[uid] = done
        try:
            await self.call("tts/speak", {"Text": text, "Flush": flush, "UtteranceId": uid})
        except MistyAnswerLost:
            self._utterances.pop(uid, None)
            done.cancel()
            self._stop_in_background()  # it may be spoken when Misty resumes: it must not be, now
            raise
        except BaseException:
            self._utterances.pop(uid, None)
            done.cancel()
            raise
        return done

    def _stop_in_background(self) -> None:
        task = asyncio.ensure_future(self._quiet_stop())
        self._stops.add(task)
        task.add_done_callback(self._stops.discard)

    async def _quiet_stop(self) -> None:
        try:
            await self.call("tts/stop")
        except MistyError as err:
            log.warning("tts/stop after a lost tts/speak answer failed", error=str(err))

    async def stop_speech(self) -> None:
        await self.call("tts/stop")

    async def move_head(
        self,
        *,
        pitch: float | None = None,
        roll: float | None = None,
        yaw: float | None = None,
        duration: float | None = None,
        velocity: float | None = None,
    ) -> float | None:
        """Move the head (degrees) over ``duration`` s or at ``velocity`` %: exactly one of them. The
        duration sent (after clamping), the time the move takes."""
        if (duration is None) == (velocity is None):
            raise ValueError("give exactly one of duration or velocity")
        body: dict[str, Any] = {"Units": "degrees"}
        for axis, value in (("Pitch", pitch), ("Roll", roll), ("Yaw", yaw)):
            if value is not None:
                body[axis] = self.limits.clamp(f"head.{axis.lower()}", value)
        if duration is not None:
            body["Duration"] = self.limits.clamp("head.duration", duration)
        else:
            body["Velocity"] = self.limits.clamp("velocity", velocity)  # type: ignore[arg-type]
        await self.call("head", body)
        return body.get("Duration")

    async def move_arm(self, arm: str, position: float, *, velocity: float | None = None) -> None:
        """Move one arm (``left``/``right``/``both``, the robot's own) to ``position`` degrees."""
        body: dict[str, Any] = {"Arm": arm, "Position": self.limits.clamp("arm.position", position)}
        body["Units"] = "degrees"
        if velocity is not None:
            body["Velocity"] = self.limits.clamp("velocity", velocity)
        await self.call("arms", body)

    async def move_arms(self, *, left: float | None, right: float | None, duration: float) -> float:
        """Move both arms (degrees) over ``duration`` s; None leaves an arm where it is. The duration
        sent (after clamping)."""
        body: dict[str, Any] = {"Units": "degrees", "Duration": self.limits.clamp("arm.duration", duration)}
        if left is not None:
            body["LeftArmPosition"] = self.limits.clamp("arm.position", left)
        if right is not None:
            body["RightArmPosition"] = self.limits.clamp("arm.position", right)
        await self.call("arms/set", body)
        return body["Duration"]

    async def display_image(self, file_name: str, *, alpha: float = 1.0) -> None:
        await self.call(
            "images/display", {"FileName": file_name, "Alpha": self.limits.clamp("display.alpha", alpha)}
        )

    async def set_led(self, red: int, green: int, blue: int) -> None:
        rgb = {
            name: round(self.limits.clamp("led", v))
            for name, v in zip(("red", "green", "blue"), (red, green, blue), strict=True)
        }
        await self.call("led", rgb)

    async def halt(self) -> None:
        """Stop every motor at once."""
        await self.call("halt")

    # ---- events ------------------------------------------------------------------------------------
    async def _on_connect(self, ws: aiohttp.ClientWebSocketResponse) -> None:
        await ws.send_str(json.dumps(self._subscription()))
        ack = await ws.receive_json(timeout=self.timeout)  # the first message acknowledges, it is no event
        if "fail" in str(field_of(ack, "message")).lower():
            raise ValueError(f"subscription refused: {ack}")

    def _subscription(self) -> dict[str, Any]:
        return {
            "Operation": "subscribe",
            "Type": TTS_EVENT,
            "DebounceMs": 100,
            "EventName": self.event_name,
            "ReturnProperty": None,
            "EventConditions": [],
        }

    def _deliver(self, data: Any) -> None:
        message = field_of(data, "message")
        if field_of(data, "eventName") != self.event_name or not isinstance(message, dict):
            return
        done = self._utterances.pop(str(field_of(message, "UtteranceId")), None)
        if done is None or done.done():
            return
        error = field_of(message, "Error")
        # stopped before its end (tts/stop, a Flush, anyone's): interrupted, whatever Error says with it
        if field_of(message, "Interrupted") or field_of(message, "Aborted"):
            done.set_exception(Interrupted("speech stopped on Misty before its end"))
        elif error:
            done.set_exception(MistyError(f"TextToSpeechComplete: {error}"))
        else:
            done.set_result(None)

    def _on_stream_down(self, why: str) -> None:
        pending, self._utterances = self._utterances, {}
        for done in pending.values():
            if not done.done():
                done.set_exception(MistyError(f"{why} (TextToSpeechComplete)"))


def _result(path: str, reply: Reply) -> Any:
    body = reply.json()
    failed = isinstance(body, dict) and str(field_of(body, "status")).lower() == "failed"
    if 200 <= reply.status < 300 and not failed:
        return field_of(body, "result")
    error = field_of(body, "error") if isinstance(body, dict) else reply.body[:200].decode("utf-8", "replace")
    raise MistyError(f"POST {path}: HTTP {reply.status} ({error or reply.reason})")


def _retrieve(future: asyncio.Future[None]) -> None:
    # A completion nobody awaits any more (a cancelled script) must not log "exception never retrieved".
    if not future.cancelled():
        future.exception()

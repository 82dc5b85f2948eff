"""The client shape every robot spoken to over HTTP and an event WebSocket shares (aiohttp).

A robot client subclasses :class:`RobotHttpClient` and adds its calls and how its events are read; the
lifecycle is here, the same for each:

- :meth:`~RobotHttpClient.start` opens one HTTP session (keep-alive connections) and a background task
  that keeps one event WebSocket (:attr:`~RobotHttpClient.events_path`) connected; :meth:`close` stops both.
- Calls (:meth:`~RobotHttpClient.request`) are **sent at most once** once they may have reached the robot.
  A call that provably did not (connection refused, no route, no connection within the timeout: nothing
  was written) is tried again with backoff, ``Retry.attempts`` times in all; so is one the robot answered
  with a status in ``retry_statuses`` (e.g. 503, "busy, not done"). A call whose answer was lost (a read
  timeout, a dropped connection, a cut-off reply) may have run: it is never sent again, whatever it was
  (speech would be said twice, a motion made twice), and fails with :class:`AnswerLost`.
- The event stream: :attr:`~RobotHttpClient.stream_up` is set while it is connected (and, for a robot
  whose stream needs it, subscribed: :meth:`_on_connect`). It is reconnected with :attr:`Retry.backoff`
  whenever it drops, and at once (whatever the backoff) when the robot shows it is back: any HTTP answer,
  or :meth:`~RobotHttpClient.wait_stream` (which a driver calls before a script starts).
  :meth:`_on_stream_down` is where a subclass fails what was waiting for an event.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Final

import aiohttp

from shared import logs
from shared.backoff import Backoff
from shared.script_runner import DriverError

log = logs.get_logger("robot_http")

# refused, no route, or no connection (or no free one in the pool) within the timeout: never sent
NOT_SENT: Final = (aiohttp.ClientConnectorError, aiohttp.ConnectionTimeoutError)
STREAM_BACKOFF: Final = Backoff(first=0.1, factor=2.0, cap=1.0)  # the event stream's: back within 1 s


class RobotCallError(DriverError):
    """A robot refused or failed a call; the text names the call and the robot's error."""


class RobotUnreachable(RobotCallError):
    """The robot could not be reached for a call, however often it was tried: it never got it."""


class AnswerLost(RobotCallError):
    """The call was sent, but its answer never came (timeout, dropped connection): it may have run on
    the robot, so it was not sent again."""


@dataclass(frozen=True, slots=True)
class Retry:
    """How often to try a call that was not sent (``attempts``) and how long to wait between tries."""

    attempts: int = 3
    backoff: Backoff = Backoff()


@dataclass(frozen=True, slots=True)
class Reply:
    """A robot's HTTP answer: its status, reason and body (the subclass reads them)."""

    status: int
    reason: str
    body: bytes

    def json(self) -> Any:
        try:
            return json.loads(self.body) if self.body else None
        except ValueError:
            return None


class RobotHttpClient:
    """A robot at ``url`` (``http://<host>[:port]``) over HTTP and one event WebSocket; ``async with``
    or :meth:`start` / :meth:`close`. Subclasses set :attr:`robot_title`, :attr:`events_path` and the
    error classes, and override :meth:`_on_connect`, :meth:`_deliver`, :meth:`_on_stream_down`."""

    robot_title: ClassVar[str] = "the robot"
    events_path: ClassVar[str] = "/events"
    error: ClassVar[type[RobotCallError]] = RobotCallError
    unreachable: ClassVar[type[RobotCallError]] = RobotUnreachable
    answer_lost: ClassVar[type[RobotCallError]] = AnswerLost

    def __init__(
        self,
        url: str,
        *,
        timeout: float,
        retry: Retry,
        retry_statuses: frozenset[int] = frozenset(),
        stream_backoff: Backoff = STREAM_BACKOFF,
    ) -> None:
        self.url = url.rstrip("/")
        self.timeout, self.retry, self.retry_statuses = timeout, retry, retry_statuses
        self.stream_backoff = stream_backoff
        self.stream_up = asyncio.Event()  # the event stream is connected (and subscribed)
        self._http: aiohttp.ClientSession | None = None
        self._events: asyncio.Task[None] | None = None
        self._retry_now = asyncio.Event()  # the robot looks back: reconnect the stream without waiting
        self._closing = False

    @property
    def events_url(self) -> str:
        scheme, rest = self.url.split("://", 1)
        return f"{'wss' if scheme == 'https' else 'ws'}://{rest}{self.events_path}"

    async def __aenter__(self) -> RobotHttpClient:
        await self.start()
        return self

    async def __aexit__(self, *_: object) -> None:
        await self.close()

    async def start(self) -> None:
        """Open the HTTP session and start keeping the event stream connected (in the background)."""
        # connect: to open a connection (or wait for a pooled one); sock_read: for the reply to come
        timeout = aiohttp.ClientTimeout(
            total=None, connect=self.timeout, sock_connect=self.timeout, sock_read=self.timeout
        )
        self._http = aiohttp.ClientSession(timeout=timeout)
        self._events = asyncio.get_running_loop().create_task(self._keep_events())

    async def close(self) -> None:
        self._closing = True
        if self._events is not None:
            self._events.cancel()
            await asyncio.gather(self._events, return_exceptions=True)
        self._on_stream_down("the client closed")
        if self._http is not None:
            await self._http.close()

    # ---- calls -------------------------------------------------------------------------------------
    async def request(self, method: str, path: str, **kwargs: Any) -> Reply:
        """``method url+path`` (aiohttp's ``json=``, ``data=``, ``params=``), sent at most once once it
        may have reached the robot (see the module docstring); the robot's :class:`Reply`."""
        label = f"{method} {path}"
        if self._http is None:
            raise self.error(f"{label}: the client is not started")
        last = ""
        for attempt in range(1, self.retry.attempts + 1):
            try:
                async with self._http.request(method, self.url + path, **kwargs) as response:
                    reply = Reply(response.status, response.reason or "", await response.read())
            except NOT_SENT as err:
                last = _transport(err)
            except (aiohttp.ClientError, TimeoutError) as err:  # sent: it may have run on the robot
                raise self.answer_lost(
                    f"{label}: {_transport(err)} (not sent again: it may have run)"
                ) from None
            else:
                self._robot_answered()
                if reply.status not in self.retry_statuses or attempt == self.retry.attempts:
                    return reply
                last = f"HTTP {reply.status} ({reply.reason or 'busy'})"
            log.warning("robot call not taken; retrying", path=path, attempt=attempt, error=last)
            if attempt < self.retry.attempts:
                await asyncio.sleep(self.retry.backoff.delay(attempt))
        raise self.unreachable(
            f"{label}: {self.robot_title} unreachable at {self.url} after {self.retry.attempts} tries: {last}"
        )

    # ---- the event stream --------------------------------------------------------------------------
    async def wait_stream(self, timeout: float) -> None:
        """Return once the event stream is up, reconnecting it now if it is down; the client's error
        naming the stream if it is not up within ``timeout`` s."""
        if self.stream_up.is_set():
            return
        self._retry_now.set()
        try:
            await asyncio.wait_for(self.stream_up.wait(), timeout)
        except TimeoutError:
            raise self.error(
                f"no event stream at {self.events_url} within {timeout:g} s, "
                "so no way to know when an action ends"
            ) from None

    def _robot_answered(self) -> None:
        if not self.stream_up.is_set():
            self._retry_now.set()

    async def _keep_events(self) -> None:
        """Keep one event stream, reconnecting with backoff whenever it drops (sooner if the robot is back)."""
        attempt = 0
        # no overall limit (the stream lives for hours), but a robot that does not answer is given up on
        timeout = aiohttp.ClientTimeout(total=None, connect=self.timeout, sock_connect=self.timeout)
        async with aiohttp.ClientSession(timeout=timeout) as session:
            while not self._closing:
                self._retry_now.clear()  # a wake-up from now on (even during this attempt) cuts the wait
                try:
                    async with session.ws_connect(
                        self.events_url,
                        heartbeat=10,
                        timeout=aiohttp.ClientWSTimeout(ws_receive=None, ws_close=self.timeout),
                    ) as ws:
                        await self._on_connect(ws)
                        self.stream_up.set()
                        attempt = 0
                        log.info("event stream up", url=self.events_url)
                        async for msg in ws:
                            if msg.type == aiohttp.WSMsgType.TEXT:
                                self._deliver(json.loads(msg.data))
                except (aiohttp.ClientError, OSError, TimeoutError, ValueError) as err:
                    log.warning("event stream down; reconnecting", url=self.events_url, error=repr(err))
                finally:
                    self.stream_up.clear()
                    self._on_stream_down("the event stream dropped before the action ended")
                attempt += 1
                with contextlib.suppress(TimeoutError):  # the backoff, cut short when the robot is back
                    await asyncio.wait_for(self._retry_now.wait(), self.stream_backoff.delay(attempt))

    async def _on_connect(self, ws: aiohttp.ClientWebSocketResponse) -> None:
        """Called once the WebSocket is open, before it counts as up (subscribe here); raise to refuse it."""

    def _deliver(self, data: Any) -> None:
        """One event from the stream (decoded JSON)."""

    def _on_stream_down(self, why: str) -> None:
        """The stream is down (or the client closed): fail whatever waits for an event, saying ``why``."""


def field_of(data: Any, name: str) -> Any:
    """``data[name]`` with the key matched case-insensitively (None if ``data`` is no object)."""
    if not isinstance(data, Mapping):
        return None
    lower = name.lower()
    return next((value for key, value in data.items() if str(key).lower() == lower), None)


def _transport(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}" if str(err) else type(err).__name__

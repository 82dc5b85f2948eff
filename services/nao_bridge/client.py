"""The NAOqi client: one qi session to a NAO (or the simulated NAO), kept alive across losses.

    client = NaoClient("tcp://nao.local:9559", on_connect=prepare)
    client.start()                                   # connects in the background, and again after a loss
    done = client.call("ALTextToSpeech", "say", "Hello")   # a concurrent.futures.Future
    done.result()                                    # when NAO has said it (NaoCallError if it failed)
    task = client.post("ALTextToSpeech", "say", "Hello")   # the same, as a task of NAO's own
    task.started.result(), task.done.result()        # its id once NAO started it; when it ended
    client.stop("ALTextToSpeech", "stopAll")         # on the session kept for stops

Every call is asynchronous (qi's ``_async=True``): its future is the call's completion as NAOqi reports
it, so a blocking NAOqi method (``say``, ``angleInterpolation``, ``fadeRGB``) completes when the robot is
done. Nothing outside this module sees qi: futures are ``concurrent.futures.Future``.

A blocking method called so holds one of the robot's qi worker threads until it is done (libqi runs
every call on its thread pool, and "blocking in these threads impacts the whole system": a busy robot's
calls then wait inside it for a worker, stops included). :meth:`NaoClient.post` starts the method as
a task instead, NAOqi's ``post`` (every NAOqi module's ``pCall(method, args…)``, answered with the
task's id once it started), and follows its end with ``wait(id)``, which answers with a future and
holds no worker; so its ``started`` is when the robot started it and nothing of ours sits in the pool.
Stops go through a second session (:meth:`NaoClient.stop`), so they never queue behind our own calls on
the first one.

Losing the session (the robot reboots, the network drops, the simulator stops) fails every pending
call with :class:`NaoCallError` and every new one with :class:`NaoUnavailable` at once, while a keeper
thread connects again with exponential backoff (:class:`shared.backoff.Backoff`). Once a session is up, the
``on_connect`` hook runs (the bridge wakes the robot there) before calls are let through.
"""

from __future__ import annotations

import contextlib
import threading
import weakref
from collections.abc import Callable
from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass, field
from typing import Any, Final, Protocol

import qi

from services.nao_bridge import qi_runtime
from shared import logs
from shared.backoff import Backoff

log = logs.get_logger("nao_bridge.client")

REQUIRED: Final = ("ALTextToSpeech", "ALMotion", "ALLeds", "ALRobotPosture", "ALMemory")
EVENTS: Final = (  # ALMemory events the client follows (see next_event)
    "ALTextToSpeech/TextStarted",
    "ALTextToSpeech/TextDone",
    "ALTextToSpeech/TextInterrupted",
)
STOPPING: Final = ("ALTextToSpeech", "ALMotion", "ALLeds")  # the services the stop session reaches
OPTIONAL: Final = ("ALAutonomousLife",)  # a robot has it; a bare NAOqi may not


class NaoUnavailable(ConnectionError):
    """No session to NAO right now (the keeper is reconnecting), or a service NAO does not offer."""


class NaoCallError(RuntimeError):
    """NAOqi answered a call with an error, or the session was lost before it answered."""


@dataclass(frozen=True, slots=True)
class Posted:
    """A method NAO runs as a task (:meth:`NaoClient.post`): ``started`` gets the task's id once NAO
    started it, ``done`` NAOqi's answer once it ended; both fail with :class:`NaoCallError`."""

    what: str
    started: Future[int]
    done: Future[Any]


class Calls(Protocol):
    """What can call NAO: the client, and the session ``on_connect`` prepares."""

    url: str

    def call(self, service: str, method: str, *args: Any) -> Future[Any]: ...

    def has(self, service: str) -> bool: ...


@dataclass(eq=False, slots=True)
class Link:
    """One live session and the proxies of its services."""

    url: str
    session: Any
    proxies: dict[str, Any]
    watch: int | None = None  # the link of our callback on the session's ``disconnected`` signal
    stopper: Any = None  # the second session, for stops only
    stop_proxies: dict[str, Any] = field(default_factory=dict)
    stop_watch: int | None = None
    held: weakref.WeakSet[Callable[..., None]] = field(default_factory=weakref.WeakSet)
    subscribed: list[tuple[Any, int]] = field(default_factory=list)  # (ALMemory subscriber, signal link)

    def call(self, service: str, method: str, *args: Any) -> Future[Any]:
        """Call ``service.method(*args)`` through this session; see :meth:`NaoClient.call`."""
        what = f"{service}.{method}"
        proxy = self.proxies.get(service)
        if proxy is None:
            raise NaoUnavailable(f"{what}: NAO at {self.url} has no {service}")
        try:
            pending = getattr(proxy, method)(*args, _async=True)
        except (RuntimeError, AttributeError) as err:  # qi raises RuntimeError for a dead socket
            raise NaoCallError(f"{what}: {_first_line(err)}") from None
        return _future(pending, what, self.held)

    def post(self, service: str, method: str, *args: Any) -> Posted:
        """Start ``service.method(*args)`` as a NAO task; see :meth:`NaoClient.post`."""
        what = f"{service}.{method}"
        proxy = self.proxies.get(service)
        if proxy is None:
            raise NaoUnavailable(f"{what}: NAO at {self.url} has no {service}")
        try:
            pending = proxy.pCall(method, *args, _async=True)
        except (RuntimeError, AttributeError) as err:
            raise NaoCallError(f"{what}: {_first_line(err)}") from None
        started = _future(pending, what, self.held)
        done: Future[Any] = Future()

        def follow(task: Future[int]) -> None:  # on a qi thread, once NAO answered the pCall
            error = task.exception()
            if error is not None:
                done.set_exception(error)
                return
            try:
                ended = _future(proxy.wait(task.result(), _async=True), what, self.held)
            except RuntimeError as err:  # the session went meanwhile
                done.set_exception(NaoCallError(f"{what}: {_first_line(err)}"))
                return
            ended.add_done_callback(lambda f: _copy(f, done))

        started.add_done_callback(follow)
        return Posted(what, started, done)

    def stop(self, service: str, method: str, *args: Any) -> Future[Any]:
        """Call ``service.method(*args)`` through the stop session; see :meth:`NaoClient.stop`."""
        what = f"{service}.{method}"
        proxy = self.stop_proxies.get(service)
        if proxy is None:
            raise NaoUnavailable(f"{what}: NAO at {self.url} has no {service}")
        try:
            pending = getattr(proxy, method)(*args, _async=True)
        except (RuntimeError, AttributeError) as err:
            raise NaoCallError(f"{what}: {_first_line(err)}") from None
        return _future(pending, what, self.held)

    def has(self, service: str) -> bool:
        return service in self.proxies

    def close(self) -> None:
        """Close the session, and wait until qi has let go of our callbacks (see ``qi_runtime``)."""
        if self.watch is not None:
            self.session.disconnected.disconnect(self.watch)
            self.watch = None
        if self.stopper is not None:
            if self.stop_watch is not None:
                self.stopper.disconnected.disconnect(self.stop_watch)
                self.stop_watch = None
            _close(self.stopper)
            self.stop_proxies.clear()
        for subscriber, link in self.subscribed:
            with contextlib.suppress(RuntimeError):  # the session is gone: nothing to disconnect from
                subscriber.signal.disconnect(link)
        self.subscribed.clear()
        _close(self.session)
        self.proxies.clear()
        qi_runtime.wait_released([weakref.ref(callback) for callback in list(self.held)])


class NaoClient:
    """A self-healing session to the NAOqi at ``url`` (``tcp://host:9559``); see the module docstring."""

    def __init__(
        self,
        url: str,
        *,
        backoff: Backoff = Backoff(),  # noqa: B008 - frozen
        on_connect: Callable[[Calls], object] | None = None,
    ) -> None:
        qi_runtime.ensure()
        self.url, self.backoff, self.on_connect = url, backoff, on_connect
        self._link: Link | None = None
        self._lock = threading.Lock()
        self._change = threading.Condition(self._lock)
        self._lost = threading.Event()
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._keep, name="nao client", daemon=True)
        self._waiting: dict[str, list[Future[Any]]] = {name: [] for name in EVENTS}

    # ---- life --------------------------------------------------------------------------------------
    def start(self) -> None:
        """Connect in the background, and keep connecting whenever the session is lost."""
        self._thread.start()

    def close(self) -> None:
        """Stop reconnecting and close the session (pending calls fail with :class:`NaoCallError`)."""
        self._closing.set()
        self._lost.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        self._drop()

    @property
    def connected(self) -> bool:
        return self._link is not None

    def wait_connected(self, timeout: float) -> bool:
        """Block until a session is up (and prepared), at most ``timeout`` s; whether it is."""
        with self._change:
            return self._change.wait_for(lambda: self._link is not None, timeout)

    # ---- calls -------------------------------------------------------------------------------------
    def call(self, service: str, method: str, *args: Any) -> Future[Any]:
        """Call ``service.method(*args)`` on NAO; the future completes with NAOqi's answer.

        Raises :class:`NaoUnavailable` at once while there is no session, :class:`NaoCallError` if the
        call cannot be sent; the future fails with :class:`NaoCallError` if NAOqi reports an error.
        """
        link = self._link
        if link is None:
            raise NaoUnavailable(f"{service}.{method}: NAO at {self.url} is not connected (reconnecting)")
        return link.call(service, method, *args)

    def post(self, service: str, method: str, *args: Any) -> Posted:
        """Start ``service.method(*args)`` as a task of NAO's own (``pCall``), followed by ``wait(id)``:
        neither holds a worker thread of the robot while the method runs. Raises as :meth:`call` does."""
        link = self._link
        if link is None:
            raise NaoUnavailable(f"{service}.{method}: NAO at {self.url} is not connected (reconnecting)")
        return link.post(service, method, *args)

    def stop(self, service: str, method: str, *args: Any) -> Future[Any]:
        """:meth:`call` through the session kept for stops (``stopAll``, ``killTasksUsingResources``),
        on which nothing else is ever sent."""
        link = self._link
        if link is None:
            raise NaoUnavailable(f"{service}.{method}: NAO at {self.url} is not connected (reconnecting)")
        return link.stop(service, method, *args)

    def call_sync(self, service: str, method: str, *args: Any, timeout: float = 30.0) -> Any:
        """:meth:`call` and wait for its answer."""
        return self.call(service, method, *args).result(timeout)

    def has(self, service: str) -> bool:
        link = self._link
        return link is not None and link.has(service)

    def next_event(self, name: str) -> Future[Any]:
        """A future of the next value NAO raises on the ALMemory event ``name`` (one of :data:`EVENTS`),
        e.g. ``ALTextToSpeech/TextStarted`` when speech really starts. Ask before the call that causes it.
        A lost session leaves it pending: wait on it with a timeout. Cancel it once it is no longer
        wanted (speech that ended without being stopped never raises ``TextInterrupted``): the client
        forgets cancelled ones, so waiting for an event that never comes holds no memory for long."""
        future: Future[Any] = Future()
        with self._lock:
            waiting = self._waiting[name]
            waiting[:] = [f for f in waiting if not f.done()]
            waiting.append(future)
        return future

    # ---- the keeper thread -------------------------------------------------------------------------
    def _keep(self) -> None:
        delays = self.backoff.delays()
        failures = 0
        while not self._closing.is_set():
            try:
                self._connect()
            except Exception as err:  # qi raises RuntimeError; a prepare hook may raise anything
                failures += 1
                delay = next(delays)
                if failures == 1 or failures % 10 == 0:  # say it once, then now and then
                    log.warning("cannot reach NAO", url=self.url, error=_first_line(err), retry_in=delay)
                self._closing.wait(delay)
                continue
            delays, failures = self.backoff.delays(), 0
            self._lost.wait()
            if not self._closing.is_set():
                log.warning("lost the session to NAO; reconnecting", url=self.url)
            self._drop()

    def _connect(self) -> None:
        self._lost.clear()
        link = Link(self.url, qi.Session(), {})
        try:
            session = link.session
            session.connect(self.url)
            link.proxies = {name: session.service(name) for name in REQUIRED}
            link.proxies |= {name: session.service(name) for name in OPTIONAL if _offers(session, name)}
            link.watch = session.disconnected.connect(self._watch(link))
            link.stopper = qi.Session()
            link.stopper.connect(self.url)
            link.stop_proxies = {name: link.stopper.service(name) for name in STOPPING}
            link.stop_watch = link.stopper.disconnected.connect(self._watch(link))
            if self.on_connect is not None:  # before anyone else may call through the session
                self.on_connect(link)
            for name in EVENTS:  # and the events followed, before any call that raises them
                subscriber = link.proxies["ALMemory"].subscriber(name)
                link.subscribed.append((subscriber, subscriber.signal.connect(self._on_event(link, name))))
        except Exception:
            link.close()
            raise
        with self._change:
            self._link = link
            self._change.notify_all()
        if not (session.isConnected() and link.stopper.isConnected()):  # lost before it was installed
            self._lost.set()
            return
        log.info("connected to NAO", url=self.url, services=sorted(link.proxies))

    def _watch(self, link: Link) -> Callable[[str], None]:
        """The session's ``disconnected`` callback; ``link`` tracks it until qi lets go of it."""

        def lost(_reason: str) -> None:
            self._on_lost(link)

        link.held.add(lost)
        return lost

    def _on_event(self, link: Link, name: str) -> Callable[[Any], None]:
        """The callback of ALMemory event ``name``; ``link`` tracks it until qi lets go of it."""

        def raised(value: Any) -> None:  # on a qi thread
            with self._lock:
                waiting, self._waiting[name] = self._waiting[name], []
            for future in waiting:
                with contextlib.suppress(InvalidStateError):  # cancelled meanwhile: no longer wanted
                    future.set_result(value)

        link.held.add(raised)
        return raised

    def _on_lost(self, link: Link) -> None:
        # On a qi thread: only flag it; the keeper closes the session and reconnects. A session the
        # keeper dropped itself reports its loss late: that must not take down its successor.
        with self._lock:
            if self._link is not link:
                return
            self._link = None
        self._lost.set()

    def _drop(self) -> None:
        with self._lock:
            link, self._link = self._link, None
        if link is not None:
            link.close()


def _future(pending: Any, what: str, held: weakref.WeakSet[Callable[..., None]]) -> Future[Any]:
    """A ``concurrent.futures.Future`` that follows the qi future ``pending``; ``held`` tracks the
    callback qi keeps until it is done with it."""
    future: Future[Any] = Future()

    def settle(done: Any) -> None:  # on a qi thread
        if done.hasError():
            future.set_exception(NaoCallError(f"{what}: {_first_line(done.error())}"))
        elif done.isCanceled():
            future.set_exception(NaoCallError(f"{what}: cancelled"))
        else:
            future.set_result(done.value())

    held.add(settle)
    pending.addCallback(settle)
    return future


def _copy(source: Future[Any], target: Future[Any]) -> None:
    error = source.exception()
    if error is not None:
        target.set_exception(error)
    else:
        target.set_result(source.result())


def _offers(session: Any, name: str) -> bool:
    return any(info["name"] == name for info in session.services())


def _close(session: Any) -> None:
    try:
        session.close()
    except RuntimeError as err:  # closing a session that is already gone is no news
        log.debug("closing the NAO session", error=str(err))


def _first_line(err: object) -> str:
    """qi appends the remote Python traceback ("At: …") to an error: the first line is the message."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__

"""The one bus wrapper over Zenoh: typed publish, subscribe, query and queryable, presence, a router.

Services never touch Zenoh directly; they open a :class:`Bus` and talk in ``shared.messages`` types on
``shared.keys`` keys::

    config = BusConfig.from_env()
    with Bus("planner", config) as bus:
        bus.subscribe(bus.keys.intent(), Intent, on_intent)
        bus.serve()               # announce alive/<service>/<instance>, wait for SIGINT / SIGTERM

How it treats Zenoh (see ``docs/zenoh.md``):

- User code never runs on Zenoh's network threads. Each subscription, queryable and presence watch has
  its own worker thread and bounded queue; Zenoh's callback (a Python thread of its own per subscription
  in zenoh-python 1.10) only copies the sample's bytes out and enqueues them (a queued ``zenoh.Sample``
  would keep its whole receive batch alive, see :class:`_Taken`). A slow callback delays only its own
  subscription. One exception, asked for by ``inline_when_idle`` (the planner's intents): a message
  after a quiet spell, with nothing queued, is handled on that callback thread itself, one thread switch
  fewer; a burst queues as below.
  What a full queue does is the subscription's stated policy (``docs/architecture.md``, "Delivery"):

  - ``on_shed`` given (intents, scripts): the message goes to a second bounded queue whose worker hands it
    to ``on_shed``, which answers it (an ``overloaded`` Outcome, a ``failed`` event) instead of handling
    it; when that queue is full too, Zenoh's callback waits for room (backpressure, below).
  - ``never_shed=True`` (cancels): Zenoh's callback waits for room, so the router holds back the sender
    (every put is congestion control BLOCK): slower, never lost.
  - neither (observers: the recorder, traces, presence): the newest sample is dropped, counted and logged.
- Each message rides with an :class:`~shared.messages.Attachment` (W3C ``traceparent``, message id,
  ``service/instance``, send time in ns). A message published while a callback handles another continues
  that message's trace; otherwise it starts a new one.
- A payload that does not decode goes to the subscription's ``on_error`` (or the log) with its key; the
  subscription carries on. An exception in a callback is logged, and the subscription carries on.
- While a callback runs, logs carry the message's ``message_id``, ``intent_id``, ``traceparent`` and ``key``.
- Queries gather every reply (no consolidation), each decoded, or an :class:`~shared.messages.Error` in its place.
- ``subscribe_raw`` / ``publish_raw`` carry payload and attachment bytes untouched, for the recorder,
  ``sar trace`` and ``sar replay``, which must see and put back malformed payloads too.
- Intents, scripts, cancels, outcomes and events (:data:`REPLAYED`) go out through Zenoh's advanced publishers (zenoh-ext:
  a cache of the last ``REPLAY_SAMPLES`` per key, heartbeats, publisher detection); a subscription with
  ``replay=True`` is an advanced subscriber, which asks the caches for what was sent in the last
  ``REPLAY_WINDOW`` seconds when it (or a publisher) appears, and recovers what it missed while cut off
  (``shared/delivery.py``; ``docs/architecture.md``, "Restarts"). Other subscribers see the same samples.
"""

from __future__ import annotations

import contextvars
import functools
import json
import os
import platform
import queue
import re
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, Final, TypeVar

import msgspec
import zenoh
from zenoh import ext as zenoh_ext

from shared import heap, input_limits, logs
from shared.config import BusConfig, first_line, router_config
from shared.delivery import HEARTBEAT, REPLAY_SAMPLES, REPLAY_WINDOW
from shared.input_limits import MAX_KEYS_REMEMBERED
from shared.keys import ANY, KeyExprError, Keys
from shared.messages import (
    Attachment,
    Error,
    Message,
    MessageError,
    Origin,
    ServiceInfo,
    decode,
    encode,
    intent_id_of,
    random_hex,
)

if TYPE_CHECKING:
    from shared.security import Secrets

T = TypeVar("T")
Q = TypeVar("Q")
log = logs.get_logger("bus")

QUEUE_SIZE: Final = 1024
SHED_QUEUE_BYTES: Final = 8 * 1024 * 1024
"""How many payload bytes of shed messages may wait for their answer before Zenoh's callback waits for
room (about 25,000 intents): so a burst far over what the planner plans is answered without holding
the sender back, and what is planned has waited in the planning queue only."""
IDLE_GAP_NS: Final = 1_000_000
"""How long a subscription with ``inline_when_idle`` must have waited for a message (1 ms) to handle it on
Zenoh's callback thread: a callback thread that waited had nothing behind it in Zenoh's own queue."""
JSON: Final = zenoh.Encoding.APPLICATION_JSON
# Block rather than drop: scripts, events and cancels must not vanish silently. Express skips batching,
# which would add up to a millisecond to every message.
_PUT_OPTIONS: Final = {"encoding": JSON, "congestion_control": zenoh.CongestionControl.BLOCK, "express": True}
REPLAYED: Final = frozenset({"intent", "script", "cancel", "outcome", "event"})
"""The kinds of key (``shared/keys.py``) published for replay: what a planner or bridge must not miss, and
the answers a sender is owed (an outcome, a script's events), which a service cut off and back again
may have put out while its session was gone."""
_TRACEPARENT = re.compile(r"^00-(?!0{32})([0-9a-f]{32})-(?!0{16})[0-9a-f]{16}-([0-9a-f]{2})$")


class BusError(RuntimeError):
    """The bus could not be opened or used (no router to reach, a closed bus, a bad key)."""


@dataclass(frozen=True, slots=True)
class Received:
    """How a message arrived: its key, its attachment's data (empty when the sender gave none) and when
    the bus took it from Zenoh (``received_ns``, before it waited in the subscription's queue)."""

    key: str
    traceparent: str = ""
    message_id: str = ""
    source: str = ""
    sent_ns: int = 0
    received_ns: int = 0


@dataclass(frozen=True, slots=True)
class RawSample:
    """A sample's bytes as they came, undecoded: what a recorder keeps and a replay puts back."""

    payload: bytes
    attachment: bytes | None = None


@dataclass(frozen=True, slots=True)
class Presence:
    """A service instance that appeared (``alive``) or disappeared on the bus."""

    service: str
    instance: str
    alive: bool


_handling: contextvars.ContextVar[Received | None] = contextvars.ContextVar("sar_handling", default=None)


def handling() -> Received | None:
    """The message this thread is handling in a bus callback, if any."""
    return _handling.get()


# ---- trace context ---------------------------------------------------------------------------------
def new_traceparent() -> str:
    """A fresh W3C trace context (version 00, sampled)."""
    trace = random_hex(24)  # the trace id and the parent id, from one draw
    return f"00-{trace[:32]}-{trace[32:]}-01"


def next_traceparent() -> str:
    """The trace context for a message sent now: the handled message's trace continued, else a new one."""
    current = _handling.get()
    match = _TRACEPARENT.match(current.traceparent) if current else None
    if match is None:
        return new_traceparent()
    return f"00-{match[1]}-{random_hex(8)}-{match[2]}"


# ---- workers ---------------------------------------------------------------------------------------
_STOP: Final = object()


class _Worker:
    """A thread that runs ``handle`` on what Zenoh's callbacks ``offer``, in order, off Zenoh's threads.

    A full queue hands the item to ``overflow`` (the shed worker) when there is one; else, with ``block``,
    the offer waits for room; else the item is dropped and counted.

    ``idle_gap_ns`` (see ``Bus.subscribe``, ``inline_when_idle``): an item offered when the worker has
    nothing queued or running, and at least that long after the previous offer returned, is handled
    at once by the offering thread instead, in order all the same (the offering thread is the only one
    that queues, so while it handles an item the worker stays idle).
    """

    def __init__(
        self,
        what: str,
        handle: Callable[[Any, int], None],
        size: int,
        *,
        overflow: _Worker | None = None,
        block: bool = False,
        budget: int | None = None,
        idle_gap_ns: int | None = None,
    ) -> None:
        if idle_gap_ns is not None and block:
            raise ValueError("a worker that makes its offers wait for room handles none of them inline")
        self.what = what
        self.drops = 0
        self.shed = 0
        self.inline = 0
        self._idle_gap = idle_gap_ns
        self._pending = 0  # items queued or being handled by the worker (kept when inline is allowed)
        self._offered = 0  # when the last offer returned (ns)
        self._reported = 0
        self._reported_shed = 0
        self._handle = handle
        self._overflow = overflow
        self._block = block
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=size)
        self._budget = budget  # payload bytes it may hold (a shed queue): bounded by size, not by count
        self._held = 0
        self._lock = threading.Lock()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=f"sar-bus {what}", daemon=True)
        self._thread.start()

    def offer(self, item: Any) -> None:
        """Zenoh's callback: enqueue; when full, shed to ``overflow``, wait for room, or drop (see above)."""
        entry = (item, time.time_ns())
        if self._idle_gap is None:
            self._enqueue(entry)
            return
        try:
            if self._idle(entry[1]):
                self.inline += 1
                self._run_one(entry)
            else:
                self._enqueue(entry)
        finally:
            self._offered = time.time_ns()

    def _idle(self, now: int) -> bool:
        """Whether an item offered ``now`` may be handled by the offering thread (see the class docstring):
        nothing waits here, and the offering thread had been waiting for the item (so nothing waits in
        Zenoh's queue before this one either)."""
        if now - self._offered < self._idle_gap:  # type: ignore[operator]
            return False  # back to back: a burst, which the queue (and its shedding) is for
        with self._lock:
            return self._pending == 0 and not self._stopping

    def _enqueue(self, entry: tuple[Any, int]) -> None:
        if self._idle_gap is not None:
            with self._lock:
                self._pending += 1
        try:
            self._queue.put_nowait(entry)
            return
        except queue.Full:
            if self._idle_gap is not None:
                with self._lock:
                    self._pending -= 1
        if self._overflow is not None:
            with self._lock:
                self.shed += 1
            self._overflow._wait_to_put(entry)
        elif self._block:
            self._wait_to_put(entry)
        else:
            with self._lock:
                self.drops += 1

    def _wait_to_put(self, entry: tuple[Any, int]) -> None:
        """Enqueue ``entry``, waiting for room (Zenoh's thread waits, and the router holds the sender back)."""
        weight = _weight(entry[0]) if self._budget is not None else 0
        while not self._stopping:
            if self._budget is not None and self._held and self._held + weight > self._budget:
                time.sleep(0.001)  # over its bytes: wait for the worker to answer some
                continue
            with suppress(queue.Full):
                self._queue.put(entry, timeout=0.1)  # wake now and then: a closing bus must not hang here
                with self._lock:
                    self._held += weight
                return

    @property
    def queued(self) -> int:
        return self._queue.qsize()

    def stop(self, timeout: float = 2.0) -> None:
        self._stopping = True
        with suppress(queue.Full):  # when full, the worker sees _stopping after the item it is on
            self._queue.put_nowait(_STOP)
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        if self._overflow is not None:
            self._overflow.stop(timeout)

    def _run(self) -> None:
        while not self._stopping:
            try:
                entry = self._queue.get(timeout=1.0)  # wake now and then to report drops
            except queue.Empty:
                self._report_drops()
                continue
            if entry is _STOP or self._stopping:
                return
            self._report_drops()
            if self._budget is not None:
                with self._lock:
                    self._held -= _weight(entry[0])
            self._run_one(entry)
            if self._idle_gap is not None:
                with self._lock:
                    self._pending -= 1

    def _run_one(self, entry: tuple[Any, int]) -> None:
        try:
            self._handle(*entry)
        except Exception:
            log.exception("bus callback failed", subscription=self.what)

    def _report_drops(self) -> None:
        shed = self.shed
        if shed != self._reported_shed:  # one line now and then, not one per message: shedding is busy
            log.warning(
                "bus queue full: messages shed (each answered)",
                subscription=self.what,
                shed=shed - self._reported_shed,
                total=shed,
            )
            self._reported_shed = shed
        drops = self.drops
        if drops != self._reported:
            log.warning(
                "bus queue full: samples dropped",
                subscription=self.what,
                dropped=drops - self._reported,
                total=drops,
            )
            self._reported = drops


class Subscription:
    """A subscriber, queryable or presence watch, with its worker; ``close()`` undeclares it."""

    def __init__(self, key: str, worker: _Worker, entity: Any) -> None:
        self.key = key
        self._worker = worker
        self._entity = entity

    @property
    def drops(self) -> int:
        """Samples dropped because this subscription's queue was full (only without a shed policy)."""
        return self._worker.drops

    @property
    def shed(self) -> int:
        """Messages handed to ``on_shed`` because this subscription's queue was full."""
        return self._worker.shed

    @property
    def inline(self) -> int:
        """Messages handled on Zenoh's callback thread (``inline_when_idle``), not by the worker."""
        return self._worker.inline

    @property
    def queued(self) -> int:
        """Messages waiting in this subscription's queue now (not counting the one being handled)."""
        return self._worker.queued

    def close(self) -> None:
        if self._entity is not None:
            self._entity.undeclare()
            self._entity = None
        self._worker.stop()


# ---- the bus ---------------------------------------------------------------------------------------
class Bus:
    """A service's Zenoh session under the namespace of ``config``; close it (or use ``with``)."""

    def __init__(
        self, service: str, config: BusConfig | None = None, *, queue_size: int = QUEUE_SIZE
    ) -> None:
        self.config = config or BusConfig.from_env()
        self.keys = Keys(self.config.namespace)
        self.origin = Origin(service=service, instance=self.config.instance)
        self.queue_size = queue_size
        self._source = str(self.origin)
        self._publishers: dict[str, zenoh.Publisher | zenoh_ext.AdvancedPublisher] = {}
        self._subscriptions: list[Subscription] = []
        self._token: zenoh.LivelinessToken | None = None
        self._lock = threading.Lock()
        conf = self.config.to_zenoh()
        conf.insert_json5("timestamping/enabled", "true")  # replay by age needs each sample's time
        try:
            self._session = zenoh.open(conf)
        except zenoh.ZError as err:
            raise BusError(f"cannot open the bus ({_where(self.config)}): {first_line(err)}") from None

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # ---- publish -----------------------------------------------------------------------------------
    def publish(self, key: str, msg: msgspec.Struct) -> None:
        """Put ``msg`` on ``key``, with its attachment."""
        self._put(key, encode(msg), self._attachment(msg))

    def publish_raw(self, key: str, sample: RawSample) -> None:
        """Put ``sample``'s payload and attachment on ``key`` byte for byte (a replay): no encoding, no new trace."""
        self._put(key, sample.payload, sample.attachment)

    def _put(self, key: str, payload: bytes, attachment: bytes | None) -> None:
        publisher = self._publisher(key)
        try:
            if publisher is not None:
                publisher.put(payload, attachment=attachment)
            else:
                self._session.put(key, payload, attachment=attachment, **_PUT_OPTIONS)
        except zenoh.ZError as err:
            raise BusError(f"cannot publish on {key!r}: {err}") from None

    def _publisher(self, key: str) -> zenoh.Publisher | zenoh_ext.AdvancedPublisher | None:
        """The declared publisher of ``key``, for the first :data:`MAX_KEYS_REMEMBERED` keys; None past
        them (a put from the session, as fast for one message): a bus told of ever new keys (a robot name
        per intent, say) must not grow without bound, and Zenoh keeps memory for each publisher ever
        declared, even once undeclared (measured over 8,000 keys: about 2 KB a key in the client and 2.5 KB
        in the router; with session puts, nothing)."""
        publisher = self._publishers.get(key)
        if publisher is not None or len(self._publishers) >= MAX_KEYS_REMEMBERED:
            return publisher
        with self._lock:
            publisher = self._publishers.get(key)
            if publisher is None and len(self._publishers) < MAX_KEYS_REMEMBERED:
                publisher = self._declare(key, lambda: self._declare_publisher(key))
                self._publishers[key] = publisher
        return publisher

    def _declare_publisher(self, key: str) -> zenoh.Publisher | zenoh_ext.AdvancedPublisher:
        """A plain publisher, or for a :data:`REPLAYED` key an advanced one that keeps its last samples."""
        if not self._replayed(key):
            return self._session.declare_publisher(key, **_PUT_OPTIONS)
        return zenoh_ext.declare_advanced_publisher(
            self._session,
            key,
            **_PUT_OPTIONS,
            cache=zenoh_ext.CacheConfig(
                max_samples=REPLAY_SAMPLES,
                replies_config=zenoh_ext.RepliesConfig(congestion_control=zenoh.CongestionControl.BLOCK),
            ),
            sample_miss_detection=zenoh_ext.MissDetectionConfig(heartbeat=HEARTBEAT),
            publisher_detection=True,
        )

    def _replayed(self, key: str) -> bool:
        try:
            return self.keys.parse(key).kind in REPLAYED
        except KeyExprError:
            return False

    def _attachment(self, msg: msgspec.Struct | None) -> bytes:
        msg_id = msg.id if isinstance(msg, Message) else ""
        return encode(Attachment(next_traceparent(), msg_id, self._source, time.time_ns()))

    # ---- subscribe ---------------------------------------------------------------------------------
    def subscribe(
        self,
        key: str,
        message_type: type[T],
        on_message: Callable[[T, Received], object],
        *,
        on_error: Callable[[MessageError, Received], object] | None = None,
        on_shed: Callable[[T, Received], object] | None = None,
        never_shed: bool = False,
        queue_size: int | None = None,
        inline_when_idle: bool = False,
        replay: bool = False,
    ) -> Subscription:
        """Call ``on_message(msg, received)`` for each ``message_type`` put on ``key`` (wildcards allowed).

        A payload that is not a valid ``message_type`` goes to ``on_error`` (default: a warning in the log).
        When the queue (``queue_size``, default the bus's) is full: ``on_shed(msg, received)`` answers the
        message instead, on a worker of its own; or with ``never_shed`` the sender is held back; else the
        message is dropped and counted (see the module docstring). With ``replay``, what the publishers of
        ``key`` sent in the last ``REPLAY_WINDOW`` s comes first, and samples missed while cut off are
        recovered (a :data:`REPLAYED` key; see the module docstring).

        ``inline_when_idle``: a message that comes after a quiet spell (:data:`IDLE_GAP_NS` since the last
        one, nothing queued) is handled on the subscription's Zenoh callback thread itself rather than
        handed to the worker, which saves a thread switch (0.07 to 0.12 ms at p50 on the busy test machine,
        ``docs/zenoh.md``). Messages in a burst go through the queue as before, shed when it is full; while
        one is handled inline, the next ones wait in Zenoh's own queue, so the handler must never wait
        long. For a latency-critical subscription (the planner's intents); not with ``never_shed``.
        """
        if on_shed is not None and never_shed:
            raise ValueError("a subscription either sheds (on_shed) or never sheds, not both")

        concrete = "*" not in key and "$" not in key  # then every sample comes on the key itself

        def decoded(handle: Callable[[T, Received], object]) -> Callable[[_Taken, int], None]:
            def deliver(sample: _Taken, received_ns: int) -> None:
                if not sample.put:
                    return  # nothing in this layout is deleted; a delete is no message
                received = _received(sample.key, sample.attachment, received_ns)
                try:
                    msg = decode(_checked(sample, message_type), message_type)
                except MessageError as err:
                    _report(
                        MessageError(err.expected, err.path, err.reason, received.key), received, on_error
                    )
                    return
                with _context(msg, received):
                    handle(msg, received)

            return deliver

        overflow = None
        if on_shed is not None:
            overflow = _Worker(f"{key} (shed)", decoded(on_shed), 0, block=True, budget=SHED_QUEUE_BYTES)
        named = key if concrete else None
        declare = (
            self._replaying(key, named)
            if replay
            else lambda offer: self._session.declare_subscriber(key, _taking(offer, named))
        )
        return self._subscription(
            key,
            decoded(on_message),
            declare,
            size=queue_size,
            overflow=overflow,
            block=never_shed,
            idle_gap_ns=IDLE_GAP_NS if inline_when_idle else None,
        )

    def _replaying(self, key: str, named: str | None) -> Callable[[Callable[[Any], None]], Any]:
        """How to declare an advanced subscriber of ``key``: history on arrival, recovery of misses."""

        def declare(offer: Callable[[Any], None]) -> _Replaying:
            sub = zenoh_ext.declare_advanced_subscriber(
                self._session,
                key,
                _taking(offer, named),
                history=zenoh_ext.HistoryConfig(detect_late_publishers=True, max_age=REPLAY_WINDOW),
                recovery=zenoh_ext.RecoveryConfig(heartbeat=True),
                subscriber_detection=True,
            )
            return _Replaying(sub, sub.sample_miss_listener(lambda miss: _missed(key, miss)))

        return declare

    def subscribe_raw(self, key: str, on_sample: Callable[[RawSample, Received], object]) -> Subscription:
        """Call ``on_sample(sample, received)`` with the bytes of whatever is put on ``key``, undecoded,
        so a payload that is no valid message reaches it too (recorders, traces)."""

        def deliver(sample: _Taken, received_ns: int) -> None:
            if not sample.put:
                return
            received = _received(sample.key, sample.attachment, received_ns)
            assert sample.payload is not None  # taken whole, whatever its size: a recorder keeps it
            with _context(None, received):
                on_sample(RawSample(sample.payload, sample.attachment), received)

        return self._subscription(
            key,
            deliver,
            lambda offer: self._session.declare_subscriber(key, _taking(offer, None, limit=None)),
        )

    # ---- query / queryable -------------------------------------------------------------------------
    def queryable(
        self,
        key: str,
        request_type: type[Q] | None,
        handler: Callable[[Q | None, Received], msgspec.Struct | Iterable[msgspec.Struct] | None],
    ) -> Subscription:
        """Answer queries on ``key`` (a concrete key) with what ``handler(request, received)`` returns.

        ``request`` is the query's payload as ``request_type`` (None when ``request_type`` is None). The
        handler returns one message, several, or None (no reply). A request that does not decode, or a
        handler that raises, is answered with an :class:`Error` reply.
        """
        if "*" in key or "$" in key:
            raise KeyExprError(f"a queryable needs a concrete key to reply on, not {key!r}")

        def answer(query: zenoh.Query, received_ns: int) -> None:
            with query:  # dropping the query tells the querier this queryable is done
                attachment = query.attachment
                received = _received(key, None if attachment is None else attachment.to_bytes(), received_ns)
                try:
                    request = self._request(query, request_type)
                except MessageError as err:
                    self._reply_error(query, received, "malformed", str(err))
                    return
                with _context(request, received):
                    try:
                        result = handler(request, received)
                    except Exception as err:
                        log.exception("queryable handler failed", key=key)
                        self._reply_error(query, received, "internal", f"{type(err).__name__}: {err}")
                        return
                    for msg in _replies(result):
                        query.reply(key, encode(msg), encoding=JSON, attachment=self._attachment(msg))

        return self._subscription(key, answer, lambda offer: self._session.declare_queryable(key, offer))

    def query(
        self, key: str, request: msgspec.Struct | None, reply_type: type[T], *, timeout: float = 2.0
    ) -> list[T | Error]:
        """Every reply to a query on ``key`` within ``timeout`` seconds, each decoded as ``reply_type``.

        A replier's error, or a reply that does not decode, comes back as an :class:`Error` in its place.
        Blocks the calling thread; call it from a bus callback only if that subscription may wait.
        """
        payload = encode(request) if request is not None else None
        try:
            replies = self._session.get(
                key,
                payload=payload,
                encoding=JSON if payload is not None else None,
                attachment=self._attachment(request),
                timeout=timeout,
                consolidation=zenoh.ConsolidationMode.NONE,  # keep every reply, even several on one key
            )
        except zenoh.ZError as err:
            raise BusError(f"cannot query {key!r}: {err}") from None
        return [self._reply(reply, reply_type) for reply in replies]

    def _request(self, query: zenoh.Query, request_type: type[Q] | None) -> Q | None:
        if request_type is None:
            return None
        if query.payload is None:
            raise MessageError(
                getattr(request_type, "__name__", str(request_type)), "$", "the query has no payload"
            )
        return decode(_bytes(query.payload, request_type), request_type)

    def _reply_error(self, query: zenoh.Query, received: Received, code: str, text: str) -> None:
        error = Error(
            origin=self.origin, error=code, message=text, key=received.key, about=received.message_id
        )
        query.reply_err(encode(error), encoding=JSON)

    def _reply(self, reply: zenoh.Reply, reply_type: type[T]) -> T | Error:
        sample = reply.ok
        if sample is not None:
            try:
                return decode(_bytes(sample.payload, reply_type), reply_type)
            except MessageError as err:
                key = str(sample.key_expr)
                return self._error(
                    "malformed", str(MessageError(err.expected, err.path, err.reason, key)), key
                )
        payload = reply.err.payload.to_bytes() if reply.err is not None else b""
        try:
            return decode(payload, Error)
        except MessageError:
            return self._error("remote", payload.decode("utf-8", "replace"))

    def _error(self, code: str, text: str, key: str = "") -> Error:
        return Error(origin=self.origin, error=code, message=text, key=key)

    # ---- presence ----------------------------------------------------------------------------------
    def serve(self) -> signal.Signals:
        """Announce this service and block the main thread until SIGINT or SIGTERM; return the signal.

        The signals are caught before the announcement, so whoever saw it may stop the service at once.
        Meanwhile the main thread gives the heap's free pages back every ``heap.TRIM_SECONDS``
        (``shared/heap.py``): what a burst made the process hold does not stay in its RSS for good.
        """
        with catch_stop() as stop:
            self.announce()
            return stop.wait(every=heap.TRIM_SECONDS, then=heap.trim)

    def serve_ticking(self, period: float, tick: Callable[[], None], name: str) -> signal.Signals:
        """:meth:`serve`, while a thread named ``name`` calls ``tick()`` every ``period`` seconds: a
        service's timed work (the decider's idle checks, the reactive layer's timed rules). An exception
        in one tick is logged and the next tick runs: one bad tick must not end the timed work for good."""
        stopped = threading.Event()

        def loop() -> None:
            while not stopped.wait(period):
                try:
                    tick()
                except Exception:
                    log.exception("tick failed", thread=name)

        ticker = threading.Thread(target=loop, name=name, daemon=True)
        ticker.start()
        try:
            return self.serve()
        finally:
            stopped.set()
            ticker.join(2.0)

    def announce(self) -> None:
        """Declare this service instance alive (``alive/<service>/<instance>``) until the bus closes, and
        answer ``info/<service>/<instance>`` with its versions and clock (a token carries no data)."""
        if self._token is None:
            service, instance = self.origin.service, self.origin.instance
            started = datetime.now(UTC)
            self.queryable(self.keys.info(service, instance), None, lambda *_: self._info(started))
            key = self.keys.alive(service, instance)
            self._token = self._declare(key, lambda: self._session.liveliness().declare_token(key))

    def _info(self, started: datetime) -> ServiceInfo:
        return ServiceInfo(
            origin=self.origin,
            service=self.origin.service,
            instance=self.origin.instance,
            version=sar_version(),
            zenoh=zenoh_version(),
            python=platform.python_version(),
            pid=os.getpid(),
            host=socket.gethostname(),
            started=started,
        )

    def watch(self, on_change: Callable[[Presence], object], service: str = ANY) -> Subscription:
        """Call ``on_change`` for each instance of ``service`` (default: all) present now or later, and
        again when it goes. An arrival may be reported twice. A killed process goes only after Zenoh's
        lease (10 s by default); a closed bus goes at once.

        This is the one way to learn who is present: Zenoh 1.10's liveliness queries miss tokens at
        times on a session that also watches them, so the bus offers none.
        """
        key = self.keys.alive(service, ANY)

        def deliver(sample: _Taken, _: int) -> None:
            route = self.keys.parse(sample.key)
            on_change(Presence(route.service or "", route.instance or "", sample.put))

        liveliness = self._session.liveliness()
        return self._subscription(
            key,
            deliver,
            lambda offer: liveliness.declare_subscriber(key, _taking(offer, None), history=True),
        )

    # ---- plumbing ----------------------------------------------------------------------------------
    def _subscription(
        self,
        key: str,
        handle: Callable[[Any, int], None],
        declare: Callable[[Callable[[Any], None]], Any],
        *,
        size: int | None = None,
        overflow: _Worker | None = None,
        block: bool = False,
        idle_gap_ns: int | None = None,
    ) -> Subscription:
        """A worker running ``handle``, and the Zenoh entity ``declare`` makes to feed it."""
        worker = _Worker(
            key, handle, size or self.queue_size, overflow=overflow, block=block, idle_gap_ns=idle_gap_ns
        )
        try:
            entity = self._declare(key, lambda: declare(worker.offer))
        except BusError:
            worker.stop()
            raise
        sub = Subscription(key, worker, entity)
        with self._lock:
            self._subscriptions.append(sub)
        return sub

    def _declare(self, key: str, declare: Callable[[], T]) -> T:
        try:
            return declare()
        except zenoh.ZError as err:
            raise BusError(f"cannot declare on {key!r}: {err}") from None

    def close(self) -> None:
        """Undeclare everything (presence goes at once) and close the session; safe to call twice."""
        with self._lock:
            subscriptions, self._subscriptions = self._subscriptions, []
            publishers, self._publishers = list(self._publishers.values()), {}
            token, self._token = self._token, None
        if token is not None:
            token.undeclare()
        for sub in subscriptions:
            sub.close()
        for publisher in publishers:
            publisher.undeclare()
        if not self._session.is_closed():
            self._session.close()


class _Replaying:
    """An advanced subscriber and its miss listener, undeclared together."""

    def __init__(self, subscriber: Any, listener: Any) -> None:
        self._subscriber, self._listener = subscriber, listener

    def undeclare(self) -> None:
        self._listener.undeclare()
        self._subscriber.undeclare()


def _missed(key: str, miss: Any) -> None:
    # On Zenoh's thread: a log line only (what a publisher's cache still held was asked for again).
    log.warning("samples missed", key=key, missed=miss.nb, source=str(miss.source))


def _weight(item: Any) -> int:
    """The payload bytes a queued sample holds (for a queue bounded by bytes)."""
    return item.size if isinstance(item, _Taken) else 0


@dataclass(frozen=True, slots=True)
class _Taken:
    """What a subscription keeps of a Zenoh sample: its key, kind and bytes, copied out on Zenoh's callback.

    A queued ``zenoh.Sample`` would keep the whole receive batch it came in alive (Zenoh reads each batch
    into a buffer of its own, about 64 KiB, and a payload is a slice of it): 1,024 queued messages of a
    few hundred bytes held 47 MiB (``tests/test_bus.py``). Copied, a queued message costs its own size,
    so what a full queue holds is :data:`QUEUE_SIZE` (or the subscription's) times the messages' size.
    """

    key: str
    put: bool  # a PUT (else a DELETE, or a liveliness token gone)
    payload: bytes | None  # None: over the size limit, not copied (``size`` says how big it was)
    size: int
    attachment: bytes | None


def _taking(
    offer: Callable[[_Taken], None], key: str | None, *, limit: int | None = input_limits.MAX_PAYLOAD_BYTES
) -> Callable[[zenoh.Sample], None]:
    """Zenoh's callback: ``offer`` each sample as a :class:`_Taken` (on ``key`` when the subscription's is
    concrete, saving its key expression's text); a payload over ``limit`` bytes is not copied."""

    def take(sample: zenoh.Sample) -> None:
        payload, attachment = sample.payload, sample.attachment
        size = len(payload)
        offer(
            _Taken(
                key if key is not None else str(sample.key_expr),
                sample.kind == zenoh.SampleKind.PUT,
                payload.to_bytes() if limit is None or size <= limit else None,
                size,
                None if attachment is None else attachment.to_bytes(),
            )
        )

    return take


def _checked(sample: _Taken, expected: object) -> bytes:
    """A taken payload's bytes, or a MessageError when it was over the size limit (never copied)."""
    if sample.payload is None:
        problem = input_limits.size_problem(sample.size) or "over the size limit"
        raise MessageError(getattr(expected, "__name__", str(expected)), "$", problem)
    return sample.payload


def _bytes(payload: zenoh.ZBytes, expected: object) -> bytes:
    """A payload's bytes, refused (MessageError) before they are copied out when over the size limit."""
    problem = input_limits.size_problem(len(payload))
    if problem is not None:
        raise MessageError(getattr(expected, "__name__", str(expected)), "$", problem)
    return payload.to_bytes()


def _received(key: str, attachment: bytes | None, received_ns: int) -> Received:
    if attachment is None:
        return Received(key, received_ns=received_ns)
    try:
        meta = decode(attachment, Attachment)
    except MessageError as err:
        log.warning("unreadable attachment", key=key, problem=str(err))
        return Received(key, received_ns=received_ns)
    return Received(key, meta.traceparent, meta.id, meta.source, meta.sent, received_ns)


@contextmanager
def _context(msg: object, received: Received) -> Iterator[None]:
    """While a callback handles ``msg``: its trace for what it sends, its ids on what it logs."""
    token = _handling.set(received)
    try:
        with logs.bound(
            message_id=received.message_id or getattr(msg, "id", None),
            intent_id=intent_id_of(msg),
            traceparent=received.traceparent,
            key=received.key,
        ):
            yield
    finally:
        _handling.reset(token)


def _report(
    err: MessageError, received: Received, on_error: Callable[[MessageError, Received], object] | None
) -> None:
    if on_error is None:
        log.warning(
            "malformed message", key=received.key, path=err.path, problem=err.reason, source=received.source
        )
        return
    with logs.bound(key=received.key, message_id=received.message_id, traceparent=received.traceparent):
        on_error(err, received)


def _replies(result: msgspec.Struct | Iterable[msgspec.Struct] | None) -> list[msgspec.Struct]:
    if result is None:
        return []
    if isinstance(result, msgspec.Struct):
        return [result]
    return list(result)


@functools.cache
def sar_version() -> str:
    """The sar package's version, read when first asked (importlib.metadata is slow to import)."""
    from importlib import metadata

    try:
        return metadata.version("sar")
    except metadata.PackageNotFoundError:
        return "unknown"


@functools.cache
def zenoh_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("eclipse-zenoh")
    except metadata.PackageNotFoundError:
        return "unknown"


def _where(config: BusConfig) -> str:
    conf = config.to_zenoh()
    where = (
        f"mode {json.loads(conf.get_json('mode'))}, connect {json.loads(conf.get_json('connect/endpoints'))}"
    )
    user = json.loads(conf.get_json("transport/auth/usrpwd/user"))
    if user:
        # A secured router refusing the user, its password or the TLS handshake looks like no router at all.
        where += f", as user {user} from {config.zenoh_config} (refused credentials look the same)"
    return where


# ---- router and process life -----------------------------------------------------------------------
class Router:
    """A Zenoh router in this process (``sar up``, tests); ``endpoints`` are where it listens.

    ``secure``: a deployment's security folder: the router then takes TLS (``tls/`` endpoints only), user
    and password authentication and the deployment's access control, with its admin space off (so a
    port 0 is chosen here, from the free ones, rather than asked of the admin space). ``base``: a config
    whose Zenoh file and settings the router starts from (``sar up`` passes the ``SAR_*`` environment).
    """

    def __init__(
        self,
        listen: Iterable[str] = ("tcp/127.0.0.1:0",),
        *,
        secure: Secrets | None = None,
        base: BusConfig | None = None,
    ) -> None:
        listen = tuple(listen)
        self.secure = secure
        if secure is not None:
            plain = [e for e in listen if not e.startswith("tls/")]
            if plain:
                raise BusError(f"a secured router listens on tls/ endpoints only, not {', '.join(plain)}")
            listen = tuple(_with_free_port(e) for e in listen)
        config = router_config(listen)
        if base is not None:
            config = replace(
                config,
                connect=base.connect if base.connect is not None else (),
                multicast=base.multicast if base.multicast is not None else False,
                zenoh_config=base.zenoh_config,
            )
        conf = config.to_zenoh()
        for path, value in (secure.router_settings() if secure is not None else {}).items():
            conf.insert_json5(path, json.dumps(value))
        # Port 0 lets the system pick a free port; only the admin space can tell which one it was.
        wildcard_port = any(e.rsplit(":", 1)[-1] == "0" for e in listen)
        if wildcard_port:
            conf.insert_json5("adminspace", json.dumps({"enabled": True, "permissions": {"read": True}}))
        try:
            self.session = zenoh.open(conf)
        except zenoh.ZError as err:
            raise BusError(f"cannot open a router listening on {list(listen)}: {err}") from None
        self.endpoints = self._locators() if wildcard_port else list(listen)

    def _locators(self) -> list[str]:
        for reply in self.session.get(f"@/{self.session.zid()}/router", timeout=2.0):
            if reply.ok is not None:
                return list(json.loads(reply.ok.payload.to_bytes())["locators"])
        raise BusError("the router did not report where it listens")

    def client_config(
        self, namespace: str = "default", instance: str | None = None, *, user: str | None = None
    ) -> BusConfig:
        """The config of a client of this router; of a secured one, as role ``user`` (its credentials)."""
        extra: dict[str, Any] = {"instance": instance} if instance else {}
        if self.secure is not None:
            if user is None:
                raise BusError("a client of a secured router needs a role user")
            extra["zenoh_config"] = self.secure.role_config(user)
        connect = tuple(_reachable(e) for e in self.endpoints)
        return BusConfig(mode="client", connect=connect, multicast=False, namespace=namespace, **extra)

    def close(self) -> None:
        if not self.session.is_closed():
            self.session.close()

    def __enter__(self) -> Router:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def open_router(
    listen: Iterable[str] = ("tcp/127.0.0.1:0",),
    *,
    secure: Secrets | None = None,
    base: BusConfig | None = None,
) -> Router:
    """Open a router in this process listening on ``listen`` (port 0: any free port, see ``endpoints``)."""
    return Router(listen, secure=secure, base=base)


def _with_free_port(endpoint: str) -> str:
    """``endpoint`` with a port 0 made a port free right now (a router without admin space cannot say)."""
    where, _, port = endpoint.rpartition(":")
    if port != "0":
        return endpoint
    host = where.split("/", 1)[1].strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family) as s:
        s.bind((host, 0))
        return f"{where}:{s.getsockname()[1]}"


def _reachable(endpoint: str) -> str:
    """Where a client on this machine reaches a router listening on ``endpoint`` (not a wildcard address,
    which a TLS certificate does not name)."""
    proto, _, rest = endpoint.partition("/")
    host, _, port = rest.rpartition(":")
    if host in ("0.0.0.0", "[::]"):  # noqa: S104
        return f"{proto}/{'127.0.0.1' if host == '0.0.0.0' else '[::1]'}:{port}"  # noqa: S104
    return endpoint


STOP_SIGNALS: Final = (signal.SIGINT, signal.SIGTERM)


class Stop:
    """Set when one of the signals it catches arrives (see :func:`catch_stop`)."""

    def __init__(self) -> None:
        self.signal: signal.Signals | None = None
        self._event = threading.Event()

    def wait(self, every: float | None = None, then: Callable[[], object] | None = None) -> signal.Signals:
        """Block until a caught signal arrives; return it. Meanwhile call ``then()`` every ``every`` s."""
        due = time.monotonic() + every if every is not None else None
        while not self._event.wait(0.5):  # a timed wait keeps the main thread responsive to signals
            if due is not None and then is not None and time.monotonic() >= due:
                try:
                    then()
                except Exception:
                    log.exception("periodic work of a serving service failed")
                due = time.monotonic() + every  # type: ignore[operator]
        assert self.signal is not None
        return self.signal

    def _set(self, signum: int, _: object) -> None:
        self.signal = signal.Signals(signum)
        self._event.set()


@contextmanager
def catch_stop(signals: Iterable[signal.Signals] = STOP_SIGNALS) -> Iterator[Stop]:
    """Catch ``signals`` (main thread only) for the block, so a stop that comes early still ends cleanly."""
    stop = Stop()
    previous = {s: signal.signal(s, stop._set) for s in signals}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)

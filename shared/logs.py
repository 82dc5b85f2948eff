"""The one logging setup: structlog JSON lines on stderr, one per event, with the service, its instance and
the ids of the message being handled.

``configure(service, instance, level)`` once at start-up; then ``get_logger(component)`` anywhere. While
the bus hands a message to a callback it binds ``message_id``, ``intent_id``, ``traceparent`` and ``key``
(see :func:`bound`), so every line logged while handling it carries them. Standard-library ``logging``
records (from libraries) come out as the same JSON.

A line carries at most :data:`MAX_LOG_VALUE_CHARS` of any one value (a string, or a list or mapping as JSON):
a longer one keeps its start and end and says how much was cut, so an input quoted in a log line (a
problem, a reason, a traceback naming a value) never comes out whole.
"""

from __future__ import annotations

import contextvars
import json
import logging
import sys
from collections.abc import Mapping
from types import MappingProxyType, TracebackType
from typing import IO, Any, Final

import structlog
import zenoh
from structlog.typing import EventDict, Processor, WrappedLogger

_zenoh_logs_started = False
MAX_LOG_VALUE_CHARS: Final = 4000
_SCALARS: Final = (int, float, bool, type(None))
# One encoder for every line: ``json.dumps`` with options builds a new JSONEncoder per call.
_JSON: Final = json.JSONEncoder(default=str, ensure_ascii=False)
_NOTHING_BOUND: Final[Mapping[str, str]] = MappingProxyType({})
# The ids bound in this thread (see ``bound``): one variable holding them all, where structlog's own
# contextvars keep one variable per key, and its merge copies the whole context at every line.
_bound: contextvars.ContextVar[Mapping[str, str]] = contextvars.ContextVar(
    "sar_log_ids", default=_NOTHING_BOUND
)


def configure(service: str, instance: str, level: str = "info", *, stream: IO[str] | None = None) -> None:
    """Send every log line of this process, as JSON, to ``stream`` (stderr by default)."""
    out = stream or sys.stderr
    shared: list[Processor] = [
        _merge_bound,
        _origin(service, instance),
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True, key="time"),
    ]
    render = _bounded(structlog.processors.JSONRenderer(serializer=_dumps))
    structlog.configure(
        processors=[
            *shared,
            structlog.processors.StackInfoRenderer(),
            structlog.processors.format_exc_info,
            render,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(_level(level)),
        logger_factory=structlog.WriteLoggerFactory(file=out),
        cache_logger_on_first_use=False,  # so configure() may be called again (tests, `sar up`)
    )
    handler = logging.StreamHandler(out)
    foreign = [*shared, structlog.stdlib.add_logger_name, structlog.processors.format_exc_info]
    handler.setFormatter(structlog.stdlib.ProcessorFormatter(processor=render, foreign_pre_chain=foreign))
    root = logging.getLogger()
    root.handlers = [handler]
    root.setLevel(_level(level))
    _start_zenoh_logs()


def get_logger(component: str) -> structlog.typing.FilteringBoundLogger:
    """A logger whose lines name ``component`` (e.g. ``bus``, ``planner.service``)."""
    return structlog.get_logger(component=component)


class bound:  # noqa: N801 - used as a function: ``with logs.bound(intent_id=...):``
    """Add ``ids`` (those not empty) to every line logged in this thread until the block ends.

    A class rather than a generator-based context manager: the bus enters one per message handled."""

    __slots__ = ("_ids", "_token")

    def __init__(self, **ids: str | None) -> None:
        self._ids = {k: v for k, v in ids.items() if v}
        self._token: contextvars.Token[Mapping[str, str]] | None = None

    def __enter__(self) -> None:
        if self._ids:
            outer = _bound.get()
            self._token = _bound.set({**outer, **self._ids} if outer else self._ids)

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._token is not None:
            _bound.reset(self._token)
            self._token = None


def _merge_bound(_: WrappedLogger, __: str, event: EventDict) -> EventDict:
    """The ids bound in this thread, on the line (a value given to the call itself wins)."""
    for key, value in _bound.get().items():
        event.setdefault(key, value)
    return event


def _origin(service: str, instance: str) -> Processor:
    def add(_: WrappedLogger, __: str, event: EventDict) -> EventDict:
        event.setdefault("service", service)
        event.setdefault("instance", instance)
        return event

    return add


def _level(name: str) -> int:
    level = logging.getLevelName(name.upper())
    if not isinstance(level, int):
        raise ValueError(f"unknown log level {name!r} (debug, info, warning, error)")
    return level


def _bounded(render: Processor) -> Processor:
    """``render`` after cutting every value of the event to :data:`MAX_LOG_VALUE_CHARS`."""

    def bound(logger: WrappedLogger, name: str, event: EventDict) -> Any:
        for key, value in event.items():
            if type(value) is str:  # the usual value first, by exact type (a str subclass goes on below)
                if len(value) <= MAX_LOG_VALUE_CHARS:
                    continue
            elif isinstance(value, _SCALARS):
                continue
            text = value if isinstance(value, str) else _dumps(value)
            if len(text) > MAX_LOG_VALUE_CHARS:
                event[key] = cut(text)
        return render(logger, name, event)

    return bound


def cut(text: str, limit: int = MAX_LOG_VALUE_CHARS) -> str:
    """``text`` in at most about ``limit`` characters: its start and its end, and how much is left out."""
    if len(text) <= limit:
        return text
    half = limit // 2
    return f"{text[:half]} ... ({len(text) - 2 * half:,} characters cut) ... {text[-half:]}"


def _dumps(obj: Any, **_: Any) -> str:
    return _JSON.encode(obj)


def _start_zenoh_logs() -> None:
    """Zenoh's own (Rust) logs go to stdout: keep them to errors unless RUST_LOG asks for more."""
    global _zenoh_logs_started
    if not _zenoh_logs_started:
        zenoh.init_log_from_env_or("error")
        _zenoh_logs_started = True

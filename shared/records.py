"""What a recording holds and the two files that hold it: JSONL lines and MCAP messages, written and read.

Each message seen on the bus becomes one :class:`Record`::

    {"key": "sar/lab/intent", "received": 1718000000123456789,
     "attachment": {"traceparent": "00-…", "id": "…", "source": "decider/main", "sent": 1718000000120000000},
     "type": "Intent", "message": {…the payload, verbatim…}}

A payload that is no valid message keeps its bytes in ``raw`` (base64) with the decode ``error``; so does a
valid one that cannot be embedded verbatim (it spans lines), beside its ``message``. A payload over a limit
of ``shared/input_limits.py`` (its size or nesting) is not kept at all: its record holds the key, its
``size`` and the ``error`` naming the limit, and ``refused`` (a replay skips it), so a hostile message costs
a recording one short line. An attachment that is
not one the bus makes keeps its bytes in ``attachment_raw``. So :meth:`Record.sample` gives back the exact
bytes that were on the bus, and a replay puts back what was recorded.

A JSONL file is one record per line. An MCAP file (JSON message encoding) has one channel per key whose
messages are the same record bytes, and one JSON Schema per channel, generated from the message types the
key carries (``sar.IntentRecord``, ``sar.EventRecord``, … ``sar.AnyMessageRecord`` off the layout), so
Foxglove shows every field. The readers take either file, even one whose writer was killed: they yield
every complete record, then raise :class:`TruncatedRecording`.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, Final

import msgspec
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer

from shared import input_limits
from shared.bus import RawSample
from shared.keys import KeyExprError, Keys
from shared.messages import (
    ActionScript,
    AnyMessage,
    Attachment,
    Cancel,
    Error,
    Event,
    Intent,
    MessageError,
    Outcome,
    Percept,
    ReactiveAction,
    ReactiveEvent,
    StateUpdate,
    decode,
    encode,
)

MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
LIBRARY: Final = "sar recorder"

# What each row of the key layout (shared/keys.py) carries, for the channel's schema; other keys: any message.
_CARRIES: Final[dict[str, tuple[str, Any]]] = {
    "state": ("StateUpdate", StateUpdate),
    "intent": ("Intent", Intent),
    "script": ("ActionScript", ActionScript),
    "event": ("Event", Event),
    "cancel": ("Cancel", Cancel),
    "outcome": ("Outcome", Outcome),
    "error": ("Error", Error),
    "percept": ("Percept", Percept),
    "reactive": ("ReactiveAction", ReactiveAction),
    "reactive-event": ("ReactiveEvent", ReactiveEvent),
}
_ANY: Final = ("AnyMessage", AnyMessage)
_TYPES: Final = dict([*_CARRIES.values(), _ANY])


class RecordingError(ValueError):
    """A file that is not a recording, or a record in it that cannot be read (the message says where)."""


class TruncatedRecording(RecordingError):
    """The file ends in the middle of a record: its writer did not stop cleanly. Everything before was read."""


class Record(msgspec.Struct, kw_only=True, omit_defaults=True, forbid_unknown_fields=True):
    """One message as the recorder saw it; ``received`` is when it took it off the bus (ns since the epoch)."""

    key: str
    received: int
    attachment: Attachment | None = None
    attachment_raw: bytes | None = None  # the attachment's bytes, when `attachment` cannot give them back
    type: str = ""  # the message's type tag; empty when the payload is no valid message
    message: msgspec.Raw = msgspec.Raw()  # the payload, verbatim when `raw` is absent
    raw: bytes | None = None  # the payload's bytes, when `message` cannot give them back
    error: str = ""  # why the payload is no valid message
    refused: bool = False  # over a limit of shared/input_limits.py: neither `message` nor `raw` is kept
    size: int = 0  # the payload's bytes, when refused

    def sample(self) -> RawSample:
        """The payload and attachment bytes that were on the bus."""
        payload = self.raw if self.raw is not None else bytes(self.message)
        attachment = self.attachment_raw
        if attachment is None and self.attachment is not None:
            attachment = encode(self.attachment)
        return RawSample(payload, attachment)


def capture(key: str, sample: RawSample, received_ns: int) -> Record:
    """The record of ``sample`` seen on ``key``: decoded if it is a message, kept as bytes otherwise."""
    attachment, attachment_raw = _attachment(sample.attachment)
    fields: dict[str, Any] = {
        "key": key,
        "received": received_ns,
        "attachment": attachment,
        "attachment_raw": attachment_raw,
    }
    over = input_limits.size_problem(len(sample.payload)) or input_limits.depth_problem(sample.payload)
    if over is not None:
        return Record(**fields, refused=True, size=len(sample.payload), error=f"refused: {over}")
    try:
        msg = decode(sample.payload, AnyMessage)
    except MessageError as err:
        return Record(**fields, raw=sample.payload, error=_why(key, sample.payload, err))
    fields["type"] = type(msg).__name__
    if _embeddable(sample.payload):
        return Record(**fields, message=msgspec.Raw(sample.payload))
    # Pretty-printed JSON would break a JSONL line: keep it compact for reading, and the bytes for replay.
    compact = msgspec.json.encode(msgspec.json.decode(sample.payload))
    return Record(**fields, message=msgspec.Raw(compact), raw=sample.payload)


def _why(key: str, payload: bytes, err: MessageError) -> str:
    """The decode error against the type the key carries, when it carries one: it names the field."""
    expected = carries(key)[1]
    if expected is AnyMessage:
        return str(err)
    try:
        decode(payload, expected)
    except MessageError as precise:
        return str(precise)
    return str(err)


def _attachment(data: bytes | None) -> tuple[Attachment | None, bytes | None]:
    if data is None or input_limits.size_problem(len(data)) is not None:
        return None, None  # an attachment over the size limit is not kept (the bus makes them small)
    try:
        attachment = decode(data, Attachment)
    except MessageError:
        return None, data
    return attachment, (None if encode(attachment) == data else data)


def _embeddable(payload: bytes) -> bool:
    return b"\n" not in payload and b"\r" not in payload and payload == payload.strip()


def to_json(record: Record) -> bytes:
    """The record as one line of JSON (no newline): a JSONL line, and an MCAP message's data."""
    return encode(record)


_RECORD: Final = msgspec.json.Decoder(Record)


def from_json(data: bytes) -> Record:
    try:
        return _RECORD.decode(data)
    except msgspec.DecodeError as err:
        raise RecordingError(f"not a record: {err}") from None


# ---- schemas ---------------------------------------------------------------------------------------
def carries(key: str) -> tuple[str, Any]:
    """The name and type of the messages the layout puts on ``key`` (any message for keys off it)."""
    parts = key.split("/")
    try:
        route = Keys(parts[1]).parse(key) if len(parts) > 2 else None
    except KeyExprError:
        route = None
    return _CARRIES.get(route.kind, _ANY) if route is not None else _ANY


@functools.cache
def record_schema(name: str) -> bytes:
    """The JSON Schema (as bytes) of a record whose message is of type ``name`` (``Intent``, ``Event``,
    ``AnyMessage``, …), generated from the message types by msgspec."""
    message_type = _TYPES[name]
    # A copy of Record whose `message` is typed, only to generate the schema: Raw has none.
    typed = [
        (f.name, message_type | None, None) if f.name == "message" else (f.name, f.type, f.default)
        for f in msgspec.structs.fields(Record)
    ]
    shape = msgspec.defstruct(
        f"{name}Record", typed, kw_only=True, omit_defaults=True, forbid_unknown_fields=True
    )
    (root,), defs = msgspec.json.schema_components([shape])
    # The record's object at the root (viewers read its fields there); what it refers to stays in $defs.
    schema = {**defs.pop(f"{name}Record"), "$defs": defs, "title": f"sar.{name}Record"}
    return json.dumps(schema, sort_keys=True).encode()


# ---- JSONL -----------------------------------------------------------------------------------------
class JsonlWriter:
    """Records as JSON lines in a new file; every line is flushed, so a crash loses at most the last one."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file = open(path, "xb")  # noqa: SIM115 - closed in close(); x: never overwrite a recording

    def write(self, record: Record) -> None:
        self._file.write(to_json(record) + b"\n")
        self._file.flush()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_jsonl(stream: IO[bytes]) -> Iterator[Record]:
    for number, line in enumerate(stream, 1):
        if not line.endswith(b"\n"):
            raise TruncatedRecording(f"line {number} is cut short")
        if line.strip():
            try:
                yield from_json(line)
            except RecordingError as err:
                raise RecordingError(f"line {number}: {err}") from None


# ---- MCAP ------------------------------------------------------------------------------------------
class McapWriter:
    """Records as MCAP messages, a channel per key and a schema per message type, in a new file.

    Messages gather in compressed chunks; :meth:`flush` writes the chunk so far (a crash loses what came
    after), :meth:`close` writes the summary and index that make the file complete.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file = open(path, "xb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file)
        self._writer.start(library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0

    def write(self, record: Record) -> None:
        self._sequence += 1
        sent = record.attachment.sent if record.attachment is not None else record.received
        self._writer.add_message(
            channel_id=self._channel(record.key),
            log_time=record.received,
            publish_time=sent,
            data=to_json(record),
            sequence=self._sequence,
        )

    def _channel(self, key: str) -> int:
        channel = self._channels.get(key)
        if channel is None:
            name, _ = carries(key)
            schema = self._schemas.get(name)
            if schema is None:
                schema = self._writer.register_schema(
                    name=f"sar.{name}Record", encoding=SchemaEncoding.JSONSchema, data=record_schema(name)
                )
                self._schemas[name] = schema
            channel = self._writer.register_channel(key, MessageEncoding.JSON, schema)
            self._channels[key] = channel
        return channel

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        self._writer.finish()
        self._file.close()


def read_mcap(stream: IO[bytes]) -> Iterator[Record]:
    # The streaming reader, in file order: it needs no summary, so it reads a file cut short too.
    reader = NonSeekingReader(stream)
    count = 0
    try:
        for _, channel, message in reader.iter_messages(log_time_order=False):
            count += 1
            try:
                yield from_json(message.data)
            except RecordingError as err:
                raise RecordingError(f"message {count} on {channel.topic}: {err}") from None
    except McapError as err:  # EndOfFile and friends: the rest of the file is missing or broken
        raise TruncatedRecording(f"ends after message {count} ({type(err).__name__} {err})") from None


# ---- either ----------------------------------------------------------------------------------------
def read(path: Path) -> Iterator[Record]:
    """Every record of a JSONL or MCAP recording (told apart by content), in the order they were seen."""
    with open(path, "rb") as stream:
        is_mcap = stream.read(len(MCAP_MAGIC)) == MCAP_MAGIC
        stream.seek(0)
        try:
            yield from (read_mcap(stream) if is_mcap else read_jsonl(stream))
        except RecordingError as err:
            raise type(err)(f"{path}: {err}") from None

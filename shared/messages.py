"""The messages services exchange over the bus, and the one codec for them (JSON, decoded strictly).

Every message carries an ``id``, its ``origin`` (service and instance) and a ``time`` (UTC): required on
the wire, filled in (id, time) when built in Python. A ``type`` tag names its class, so a recorder can
decode anything it sees with ``decode(data, AnyMessage)``. An
intent's ``id`` flows into its script and every event of that script as ``intent_id``, so a trace can be
followed from state to robot motion. :class:`Attachment` is the correlation data that rides beside each
message in the Zenoh attachment (see ``shared/bus.py``).

``decode`` rejects unknown fields, wrong types and broken invariants (a failed action without an error,
say) with a :class:`MessageError` that names the field (``$.actionList[0].args[1]``) and what was wrong.
"""

from __future__ import annotations

import functools
import os
import threading
import typing
from datetime import UTC, datetime
from typing import Annotated, Any, Final, Literal, TypeVar

import msgspec

from shared import input_limits as limits
from shared.keys import NAME_PATTERN

T = TypeVar("T")

# ---- field vocabularies ----------------------------------------------------------------------------
Name = Annotated[str, msgspec.Meta(pattern=NAME_PATTERN, description="a key chunk: robot, source, service")]
Id = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.:\-]{0,127}$")]
IntentName = Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9\-]{0,63}$", description="e.g. instruct")]
ActionName = Annotated[
    str, msgspec.Meta(pattern=r"^[A-Za-z][A-Za-z0-9_\-]{0,63}$", description="e.g. SayText")
]
Descriptor = Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9\-]{0,63}$", description="e.g. level")]
Priority = Annotated[int, msgspec.Meta(ge=0, le=100, description="0 (lowest) to 100")]
Time = Annotated[datetime, msgspec.Meta(tz=True)]
# A state value as the ontology reads it: a vocabulary value, or one or more relation spellings.
Value = Annotated[str, msgspec.Meta(max_length=limits.MAX_VALUE_CHARS)]
StateValue = (
    Value
    | int
    | Annotated[list[Value | dict[Value, Value]], msgspec.Meta(max_length=limits.MAX_FACTS)]
    | Annotated[dict[Value, Value], msgspec.Meta(max_length=limits.MAX_FACTS)]
)
Facts = Annotated[dict[Descriptor, StateValue], msgspec.Meta(max_length=limits.MAX_FACTS)]
Descriptors = Annotated[tuple[Descriptor, ...], msgspec.Meta(max_length=limits.MAX_FACTS)]
Arg = Annotated[str, msgspec.Meta(max_length=limits.MAX_TEXT_CHARS)] | int


class _Entropy:
    """The operating system's random bytes (``os.urandom``), read 4 KiB at a time and handed out in order.

    Every message made carries a fresh id and every put a fresh trace context: one system call for each
    costs microseconds on a busy machine, one for every 4 KiB costs nothing. The bytes are the same
    cryptographic ones; none is handed out twice, and a forked child starts on bytes of its own.
    """

    SIZE: Final = 4096

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pool = b""
        self._at = 0
        os.register_at_fork(after_in_child=self._forget)

    def take(self, n: int) -> bytes:
        with self._lock:
            if self._at + n > len(self._pool):
                self._pool, self._at = os.urandom(max(self.SIZE, n)), 0
            start = self._at
            self._at += n
            return self._pool[start : self._at]

    def _forget(self) -> None:
        self._lock = threading.Lock()
        self._pool, self._at = b"", 0


_ENTROPY: Final = _Entropy()


def random_hex(n: int) -> str:
    """``n`` random bytes (from the operating system's generator) as hex: ids, W3C trace contexts."""
    return _ENTROPY.take(n).hex()


def new_id() -> str:
    """A fresh message id: a random (version 4) UUID in hex, as ``uuid.uuid4().hex`` makes it."""
    raw = bytearray(_ENTROPY.take(16))
    raw[6] = raw[6] & 0x0F | 0x40  # version 4
    raw[8] = raw[8] & 0x3F | 0x80  # the RFC 4122 variant
    return raw.hex()


def now() -> datetime:
    return datetime.now(UTC)


class Origin(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Who sent a message: the service and which running copy of it."""

    service: Name
    instance: Name

    def __str__(self) -> str:
        return f"{self.service}/{self.instance}"


class Message(
    msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True, tag=True, tag_field="type"
):
    """What every message carries; ``id`` and ``time`` default to fresh values when one is built."""

    id: Id = msgspec.field(default_factory=new_id)
    origin: Origin
    time: Time = msgspec.field(default_factory=now)


def _require(ok: bool, problem: str) -> None:
    """Raise the ValueError msgspec turns into a ValidationError when a decoded message breaks a rule."""
    if not ok:
        raise ValueError(problem)


# ---- state and intents -----------------------------------------------------------------------------
class StateUpdate(Message, kw_only=True):
    """Facts a source sets (descriptor → value, as in the ontology) and the descriptors it clears."""

    source: Name
    facts: Facts = {}
    cleared: Descriptors = ()

    def __post_init__(self) -> None:
        both = sorted(set(self.facts) & set(self.cleared))
        _require(not both, f"`facts` and `cleared` both name {', '.join(both)}")


class Intent(Message, kw_only=True):
    """An assistive intent for some robots; ``conditions`` override the current state for this intent only.

    An empty ``robots`` means every robot the planner knows. A higher ``priority`` preempts a lower one.
    """

    intent: IntentName
    robots: Annotated[tuple[Name, ...], msgspec.Meta(max_length=limits.MAX_ROBOTS)] = ()
    priority: Priority = 0
    conditions: Facts = {}


# ---- scripts ---------------------------------------------------------------------------------------
# The script and trace parts hold only strings, numbers and tuples that never refer back up, so they cannot
# form reference cycles: they stay out of the cyclic garbage collector (``gc=False``), which would otherwise
# walk the thousands of them a busy planner makes, time and again, for nothing.
class Action(msgspec.Struct, frozen=True, forbid_unknown_fields=True, gc=False):
    """One robot action in the paper's format; ``args`` are JSON strings or integers."""

    name: ActionName
    args: tuple[Arg, ...] = ()

    def __post_init__(self) -> None:
        check_args(self.args)


def check_args(args: tuple[str | int, ...]) -> None:
    """Refuse (ValueError, which decoding reports as the field's error) text an action may not carry."""
    for i, arg in enumerate(args):
        problem = limits.text_problem(arg) if isinstance(arg, str) else None
        _require(problem is None, f"args[{i}] {problem}")


ActionList = Annotated[tuple[Action, ...], msgspec.Meta(max_length=limits.MAX_ACTIONS)]


class Step(msgspec.Struct, frozen=True, forbid_unknown_fields=True, gc=False):
    """A primitive step of a plan, in execution order; in a script, step ``i`` became ``actionList[i]``."""

    id: int
    name: str
    args: tuple[str, ...] = ()


class Decomposition(msgspec.Struct, frozen=True, forbid_unknown_fields=True, gc=False):
    """How one compound task was refined: the method chosen, its bindings, the facts that satisfied its
    precondition (HDDL atoms as text, e.g. ``"(level l3)"``) and the ids of the subtasks it produced."""

    id: int
    task: str
    args: tuple[str, ...]
    method: str
    children: tuple[int, ...] = ()
    bindings: dict[str, str] = {}
    facts: tuple[str, ...] = ()


class Trace(msgspec.Struct, frozen=True, forbid_unknown_fields=True, gc=False):
    """The decomposition tree that explains a script, in the IPC 2020 id scheme: ``steps`` and ``tasks``
    share one id space, steps first (``0..len(steps)-1``); ``root`` lists the top tasks' ids.

    The planner's :class:`~services.planner.plan.Plan` is made of these same entries, so a plan becomes a
    trace without conversion."""

    root: tuple[int, ...] = ()
    tasks: tuple[Decomposition, ...] = ()
    steps: tuple[Step, ...] = ()


class ActionScript(Message, kw_only=True):
    """A behaviour for one robot: the paper's ``intent``, ``description`` and ``actionList``, plus ids and trace."""

    intent_id: Id
    robot: Name
    priority: Priority = 0
    intent: IntentName
    description: Annotated[str, msgspec.Meta(max_length=limits.MAX_TEXT_CHARS)]
    actionList: ActionList  # the paper's field name, kept on the wire
    trace: Trace = Trace()


# ---- execution -------------------------------------------------------------------------------------
ActionStatus = Literal["started", "completed", "failed", "skipped", "substituted", "interrupted"]
ScriptStatus = Literal[
    "accepted", "started", "finished", "failed", "cancelled", "preempted", "interrupted", "refused"
]
"""``accepted`` and ``started`` say a script goes on; every other status is its final event
(``shared.delivery.FINAL_SCRIPT_EVENTS``, ``docs/architecture.md`` "Delivery")."""


class ActionEvent(Message, kw_only=True):
    """What became of one action of a script (``index`` into its ``actionList``).

    ``failed`` carries an ``error``; ``skipped`` a ``reason`` (e.g. unsupported); ``substituted`` the
    actions done instead, in ``substitute``; ``interrupted`` (stopped on the robot by something outside the
    stack, e.g. someone else stopped its speech) a ``reason`` naming what the robot reported.
    """

    intent_id: Id
    script_id: Id
    robot: Name
    index: Annotated[int, msgspec.Meta(ge=0)]
    action: ActionName
    status: ActionStatus
    error: str = ""
    reason: str = ""
    substitute: tuple[Action, ...] = ()

    def __post_init__(self) -> None:
        _require(
            (self.status == "failed") == bool(self.error), "`error` is given exactly when status is failed"
        )
        _require(self.status != "skipped" or bool(self.reason), "a skipped action needs a `reason`")
        _require(
            (self.status == "substituted") == bool(self.substitute),
            "`substitute` is given exactly when status is substituted",
        )


class ScriptEvent(Message, kw_only=True):
    """What became of a script on a robot. Final: ``finished`` (every action completed), ``failed`` (an
    action failed, or the bridge was overloaded: ``error`` says which), ``cancelled`` (``by`` the Cancel's
    id, or ``shutdown``), ``preempted`` (``by`` the higher-priority script that displaced it),
    ``interrupted`` (stopped on the robot by something outside the stack, e.g. someone stopped its speech)
    and ``refused`` (never accepted: a second script with an accepted one's id; ``error`` says why)."""

    intent_id: Id
    script_id: Id
    robot: Name
    status: ScriptStatus
    error: str = ""
    by: str = ""

    def __post_init__(self) -> None:
        _require(
            (self.status in ("failed", "refused")) == bool(self.error),
            "`error` is given exactly when status is failed or refused",
        )


class Cancel(Message, kw_only=True):
    """Stop a robot's script (``script_id``), or, without one, whatever it runs and has queued."""

    robot: Name
    script_id: Id | None = None
    reason: str = ""


class Capabilities(Message, kw_only=True):
    """What a robot's bridge can do: the actions it performs, and what it does instead of others."""

    robot: Name
    actions: tuple[ActionName, ...]
    substitutes: dict[ActionName, str] = {}


# ---- outcomes and errors ---------------------------------------------------------------------------
OutcomeStatus = Literal["planned", "no-behaviour", "rejected", "overloaded", "undeliverable"]


class Outcome(Message, kw_only=True):
    """What became of an intent, once (``docs/architecture.md``, "Delivery"): ``planned`` (the script id
    per robot), ``no-behaviour`` (the ``unmet`` conditions that left no applicable method), ``rejected``
    (the ``reason``: a bad or duplicate intent), ``overloaded`` (not planned: the planner's queue was full;
    the ``reason`` says so, and the same intent may be sent again) or ``undeliverable`` (planned for no
    robot: none of its robots has a bridge alive; ``reason``). ``undeliverable`` names the robots left
    out, also beside ``planned`` when only some of them are alive."""

    intent_id: Id
    intent: IntentName
    status: OutcomeStatus
    scripts: dict[Name, Id] = {}
    unmet: tuple[str, ...] = ()
    reason: str = ""
    undeliverable: tuple[Name, ...] = ()

    def __post_init__(self) -> None:
        _require((self.status == "planned") == bool(self.scripts), "`scripts` are given exactly when planned")
        _require(
            self.status != "no-behaviour" or bool(self.unmet), "no-behaviour needs the `unmet` conditions"
        )
        _require(
            self.status not in ("rejected", "overloaded", "undeliverable") or bool(self.reason),
            f"a {self.status} intent needs a `reason`",
        )
        _require(
            self.status != "undeliverable" or bool(self.undeliverable),
            "an undeliverable intent names its robots in `undeliverable`",
        )
        _require(
            self.status in ("planned", "undeliverable") or not self.undeliverable,
            "`undeliverable` goes with planned or undeliverable only",
        )


class Error(Message, kw_only=True):
    """Something went wrong: ``error`` is a short code (``malformed``, ``internal``, ...), ``about`` the id
    of the message at fault when known, ``key`` the key it came on."""

    error: Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9\-]{0,63}$")]
    message: str
    key: str = ""
    about: str = ""


# ---- models ----------------------------------------------------------------------------------------
class Models(Message, kw_only=True):
    """The HDDL domain files a planner serves. As a reload request: the ``files`` to serve instead (none:
    the same files, read again); as the reply: the files now served and the ``intents`` they plan."""

    files: tuple[str, ...] = ()
    intents: tuple[IntentName, ...] = ()


# ---- introspection ---------------------------------------------------------------------------------
class ServiceInfo(Message, kw_only=True):
    """What a running service says about itself (``sar nodes``, ``sar doctor``): the versions it runs, and
    its clock (the message's own ``time``, read when it answered)."""

    service: Name
    instance: Name
    version: str  # the sar package's
    zenoh: str
    python: str
    pid: int
    host: str
    started: Time


class IntentCoverage(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One intent in the planner's models: its methods, how many states of the census space it was tried
    in, how many distinct behaviours they give, and (up to a bound) the states that give none."""

    intent: IntentName
    task: str
    methods: tuple[str, ...]
    states: int
    behaviours: int
    no_behaviour: int
    examples: tuple[dict[Descriptor, StateValue], ...] = ()  # some states with no behaviour


class Coverage(Message, kw_only=True):
    """What the planner's models cover over the census state space (``planner/coverage``)."""

    intents: tuple[IntentCoverage, ...]
    states: int
    behaviours: int
    seconds: float


# ---- the reactive layer ----------------------------------------------------------------------------
LookTarget = Annotated[
    str,
    msgspec.Meta(
        pattern=r"^[A-Za-z][A-Za-z]{0,31}$",
        description="a look-direction wire value (upperLeft … lowerRight), or robot",
    ),
]


class Face(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Where the user's face is, seen from the robot: degrees in the robot's own frame, ``yaw`` positive to
    the robot's left, ``pitch`` positive down (where the robot turns its head to look the user in the face)."""

    yaw: Annotated[float, msgspec.Meta(ge=-90, le=90)]
    pitch: Annotated[float, msgspec.Meta(ge=-90, le=90)]


class Percept(Message, kw_only=True):
    """What a perception source sees of the user at this moment, for the reactive layer (no planning):
    whether the user is ``speaking``, where the user is ``looking`` (a look direction in the robot's frame,
    the way the robot would look to share it, or ``robot``), and where the user's ``face`` is. A field left
    out is not known by this message; the rest of the source's picture stands."""

    source: Name
    speaking: bool | None = None
    looking: LookTarget | None = None
    face: Face | None = None

    def __post_init__(self) -> None:
        known = (self.speaking, self.looking, self.face)
        _require(any(v is not None for v in known), "a percept says at least one of speaking, looking, face")


OptionalId = Annotated[str, msgspec.Meta(pattern=r"^([A-Za-z0-9][A-Za-z0-9_.:\-]{0,127})?$")]
ReactivePolicy = Literal["drop", "hold"]
ReactiveStatus = Literal["started", "completed", "held", "dropped", "preempted", "cancelled", "failed"]


class ReactiveAction(Message, kw_only=True):
    """A reaction for one robot, without planning: a few ontology actions (``actionList``, Pauses between)
    that ``rule`` of the reactive layer chose for ``behaviour`` (gaze-following, backchannel, idle, blink).

    ``when_busy`` says what the robot does while a script uses a part the reaction needs: ``drop`` it, or
    ``hold`` it (the newest of its rule) and run it once the part is free, unless ``hold_ms`` passed since
    ``time``. ``trigger`` is the id of the percept that caused it (empty for a timed one), ``priority``
    decides between two reactions on one part (the newer wins unless it is lower)."""

    robot: Name
    rule: Name
    behaviour: Name
    actionList: Annotated[tuple[Action, ...], msgspec.Meta(min_length=1, max_length=16)]
    when_busy: ReactivePolicy = "drop"
    hold_ms: Annotated[int, msgspec.Meta(ge=0, le=60_000)] = 0
    priority: Priority = 0
    trigger: OptionalId = ""


class ReactiveEvent(Message, kw_only=True):
    """What became of a reactive action on a robot (``action_id``), its own kind of event so that a study can
    tell reactive motion from planned: ``started``, ``completed``; ``held`` (a script uses its ``parts``),
    ``dropped`` (``reason``: the part was busy, it waited too long, the robot cannot do it), ``preempted``
    (``by`` the script or reaction that took the part), ``cancelled`` (``by`` a Cancel), ``failed``
    (``error``). Every reactive action a bridge took ends with exactly one of the last five."""

    robot: Name
    action_id: Id
    rule: Name
    behaviour: Name
    status: ReactiveStatus
    parts: tuple[Name, ...] = ()
    reason: str = ""
    by: str = ""
    error: str = ""
    trigger: OptionalId = ""

    def __post_init__(self) -> None:
        _require(
            (self.status == "failed") == bool(self.error), "`error` is given exactly when status is failed"
        )
        _require(self.status != "dropped" or bool(self.reason), "a dropped reactive action needs a `reason`")


Event = ActionEvent | ScriptEvent
AnyMessage = (
    StateUpdate
    | Intent
    | ActionScript
    | ActionEvent
    | ScriptEvent
    | Cancel
    | Capabilities
    | Outcome
    | Error
    | Models
    | ServiceInfo
    | Coverage
    | Percept
    | ReactiveAction
    | ReactiveEvent
)
MESSAGE_TYPES: Final = typing.get_args(AnyMessage)


def intent_id_of(msg: object) -> str | None:
    """The id of the intent a message belongs to: an intent's own id, else its ``intent_id``, if any."""
    if isinstance(msg, Intent):
        return msg.id
    return getattr(msg, "intent_id", None)


# ---- attachment ------------------------------------------------------------------------------------
class Attachment(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Correlation data in the Zenoh attachment, readable without decoding the body.

    ``traceparent`` is a W3C trace context, ``id`` the message id, ``source`` ``service/instance`` and
    ``sent`` the send time in nanoseconds since the epoch.
    """

    traceparent: str
    id: str
    source: str
    sent: int


# ---- codec -----------------------------------------------------------------------------------------
class MessageError(ValueError):
    """Bytes that are not a valid message of the expected type: ``path`` is the field, ``reason`` why."""

    def __init__(self, expected: str, path: str, reason: str, key: str = "") -> None:
        self.expected, self.path, self.reason, self.key = expected, path, reason, key
        where = f" on {key}" if key else ""
        super().__init__(f"bad {expected}{where} at {path}: {reason}")


class _Envelope(msgspec.Struct):
    """The fields every message must carry on the wire, though they have defaults in Python."""

    id: str
    origin: Any
    time: Any


_ENCODER: Final = msgspec.json.Encoder()
_ENVELOPE: Final = msgspec.json.Decoder(_Envelope)


def encode(msg: msgspec.Struct) -> bytes:
    """The JSON bytes of a message (or of an :class:`Attachment`)."""
    return _ENCODER.encode(msg)


def decode(data: bytes | bytearray | memoryview | str, type: type[T]) -> T:
    """The message of ``type`` (a class or a union such as :data:`AnyMessage`) in ``data``, strictly.

    Raises :class:`MessageError` naming the field that is missing, unknown or wrong, or the limit of
    ``shared/input_limits.py`` that ``data`` is over (size and nesting, checked before decoding).
    """
    raw = data.encode() if isinstance(data, str) else data
    problem = limits.size_problem(len(raw)) or limits.depth_problem(bytes(raw))
    if problem is not None:
        raise MessageError(_name(type), "$", problem)
    decoder, enveloped = _decoder(type)
    try:
        if enveloped:
            _ENVELOPE.decode(data)
        return decoder.decode(data)
    except msgspec.ValidationError as err:
        path, reason = _where(str(err))
        # The decoder quotes a wrong type tag, enum value or unknown field name whole: cut it short.
        raise MessageError(_name(type), limits.shown(path), limits.shown(limits.named(reason))) from None
    except msgspec.DecodeError as err:
        raise MessageError(_name(type), "$", limits.shown(f"not JSON: {err}")) from None


@functools.cache
def _decoder(kind: Any) -> tuple[msgspec.json.Decoder, bool]:
    """The decoder of ``kind`` and whether it must check the envelope (every member is a Message)."""
    members = typing.get_args(kind) or (kind,)
    enveloped = all(isinstance(m, type) and issubclass(m, Message) for m in members)
    return msgspec.json.Decoder(kind), enveloped


def _name(kind: Any) -> str:
    members = typing.get_args(kind) or (kind,)
    return " | ".join(getattr(m, "__name__", str(m)) for m in members)


def _where(text: str) -> tuple[str, str]:
    """Split msgspec's "reason - at `$.path`" and name the field in "missing/unknown field `x`" reasons."""
    reason, sep, path = text.partition(" - at `")
    path = path.rstrip("`") if sep else "$"
    if path.startswith("key` in `"):  # a dict key, e.g. a descriptor name in `facts`
        path = f"{path[len('key` in `') :]} (a key)"
    for prefix in ("Object missing required field `", "Object contains unknown field `"):
        if reason.startswith(prefix):
            path = f"{path}.{reason[len(prefix) :].rstrip('`')}"
    return path, reason

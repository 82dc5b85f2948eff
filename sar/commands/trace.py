"""`sar trace`: follow a live stack, one readable line per message, grouped by the intent it serves.

    10:31:02.114  state      tangram: level=l3 task-state=started

    10:31:02.130  intent     3f2a9c1d instruct → misty (priority 10) from decider/main
      3f2a9c1d   +0.004s  outcome    planned: misty 8a1b2c3d
      3f2a9c1d   +0.006s  script     misty 8a1b2c3d "Instruct the next move": SayText, Pause, SayText
      3f2a9c1d   +0.010s  event      misty 8a1b2c3d script started
      3f2a9c1d   +0.011s  event      misty 8a1b2c3d [0] SayText started

    10:31:03.201  percept    tangram: looking=lowerLeft
    10:31:03.202  reaction   misty 5e6f7a8b follow-gaze (gaze-following, hold 1500 ms): LookInDirection lowerLeft
    10:31:03.204  reactive   misty 5e6f7a8b follow-gaze started [head]

Messages of no intent (state, cancels, errors) show their own time; those of an intent are indented under
it, with its short id and the time since the intent (from the messages' own ``time``). A payload that is
no valid message shows as ``malformed`` with the reason. The reactive layer's messages are kinds of their
own (``percept``, ``reaction``, ``reactive``), so planned and reactive motion never read alike. ``--json`` prints each message as the recorder's
JSON line instead. Ctrl-C (or SIGTERM) stops it.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import replace
from datetime import UTC, datetime
from typing import Any, Final

from sar.cli import BAD_INPUT, OK
from shared import logs
from shared.bus import Bus, BusError, RawSample, Received, catch_stop
from shared.config import BusConfig, ConfigError
from shared.messages import (
    ActionEvent,
    ActionScript,
    AnyMessage,
    Cancel,
    Capabilities,
    Error,
    Intent,
    Message,
    Outcome,
    Percept,
    ReactiveAction,
    ReactiveEvent,
    ScriptEvent,
    StateUpdate,
    decode,
    intent_id_of,
)
from shared.records import Record, capture, to_json

SHORT: Final = 8  # characters of an id shown
REMEMBERED: Final = 1000  # intents whose start is kept, the oldest forgotten first


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trace", help="follow a live stack: one line per message, grouped by intent")
    p.add_argument("--ns", help="the namespace to follow (default: $SAR_NAMESPACE or 'default')")
    p.add_argument("--json", action="store_true", help="print each message as a JSON line (the recorder's)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        config = BusConfig.from_env()
        if args.ns:
            config = replace(config, namespace=args.ns)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return BAD_INPUT
    logs.configure("trace", config.instance, config.log_level)
    view = TraceView()
    show: Callable[[Record], list[str]] = (lambda r: [to_json(r).decode()]) if args.json else view.lines
    try:
        with catch_stop() as stop, Bus("trace", config) as bus:
            key = bus.keys.everything()
            bus.subscribe_raw(key, lambda sample, received: _print(show(_record(sample, received))))
            print(f"following {key} (Ctrl-C to stop)", file=sys.stderr, flush=True)
            stop.wait()
    except BusError as err:
        print(f"error: {err}", file=sys.stderr)
        return BAD_INPUT
    return OK


def _record(sample: RawSample, received: Received) -> Record:
    return capture(received.key, sample, received.received_ns)


def _print(lines: list[str]) -> None:
    try:
        for line in lines:
            print(line, flush=True)
    except BrokenPipeError:  # the reader went (`sar trace | head`): stop as on Ctrl-C
        os.kill(os.getpid(), signal.SIGTERM)


class TraceView:
    """Turns records into lines as they come, remembering when each intent began."""

    def __init__(self) -> None:
        self._started: OrderedDict[str, datetime] = OrderedDict()

    def lines(self, record: Record) -> list[str]:
        if not record.type:
            when = datetime.fromtimestamp(record.received / 1e9, UTC)
            return [f"{_clock(when)}  {'malformed':<10} {record.key}: {record.error}"]
        msg = decode(bytes(record.message), AnyMessage)
        text = describe(msg)
        intent_id = intent_id_of(msg)
        if intent_id is None:
            return [f"{_clock(msg.time)}  {_kind(msg):<10} {text}"]
        out: list[str] = []
        start = self._started.get(intent_id)
        if start is None:
            start = self._begin(intent_id, msg.time)
            header = text if isinstance(msg, Intent) else f"(first seen from its {_kind(msg)})"
            out += ["", f"{_clock(msg.time)}  {'intent':<10} {_short(intent_id)} {header}"]
            if isinstance(msg, Intent):
                return out
        elapsed = (msg.time - start).total_seconds()
        out.append(f"  {_short(intent_id):<{SHORT}}   {elapsed:+.3f}s  {_kind(msg):<10} {text}")
        return out

    def _begin(self, intent_id: str, when: datetime) -> datetime:
        self._started[intent_id] = when
        while len(self._started) > REMEMBERED:
            self._started.popitem(last=False)
        return when


# ---- one message, in words -------------------------------------------------------------------------
def describe(msg: Message) -> str:
    """What ``msg`` says, on one line (without its kind or time)."""
    describer = _DESCRIBE.get(type(msg))
    return describer(msg) if describer else f"from {msg.origin}"


def _state(msg: StateUpdate) -> str:
    parts = [f"{name}={_value(value)}" for name, value in msg.facts.items()]
    if msg.cleared:
        parts.append(f"cleared {', '.join(msg.cleared)}")
    return f"{msg.source}: {' '.join(parts)}" if parts else msg.source


def _intent(msg: Intent) -> str:
    robots = ", ".join(msg.robots) or "every robot"
    priority = f" (priority {msg.priority})" if msg.priority else ""
    conditions = " ".join(f"{name}={_value(value)}" for name, value in msg.conditions.items())
    given = f" given {conditions}" if conditions else ""
    return f"{msg.intent} → {robots}{priority}{given} from {msg.origin}"


def _outcome(msg: Outcome) -> str:
    if msg.status == "planned":
        planned = "planned: " + ", ".join(f"{robot} {_short(sid)}" for robot, sid in msg.scripts.items())
        gone = f" (undeliverable: {', '.join(msg.undeliverable)})" if msg.undeliverable else ""
        return planned + gone
    if msg.status == "no-behaviour":
        return f"no behaviour: unmet {', '.join(msg.unmet)}"
    return f"{msg.status}: {msg.reason}"  # rejected, overloaded, undeliverable: each with its reason


def _script(msg: ActionScript) -> str:
    actions = ", ".join(action.name for action in msg.actionList) or "no actions"
    return f'{msg.robot} {_short(msg.id)} "{msg.description}": {actions}'


def _action_event(msg: ActionEvent) -> str:
    detail = msg.error or msg.reason
    if msg.substitute:
        detail = "by " + ", ".join(action.name for action in msg.substitute)
    tail = f": {detail}" if detail else ""
    return f"{msg.robot} {_short(msg.script_id)} [{msg.index}] {msg.action} {msg.status}{tail}"


def _script_event(msg: ScriptEvent) -> str:
    tail = f": {msg.error}" if msg.error else (f" by {_short(msg.by)}" if msg.by else "")
    return f"{msg.robot} {_short(msg.script_id)} script {msg.status}{tail}"


def _cancel(msg: Cancel) -> str:
    what = f"script {_short(msg.script_id)}" if msg.script_id else "everything"
    reason = f": {msg.reason}" if msg.reason else ""
    return f"{msg.robot} {what}{reason} from {msg.origin}"


def _capabilities(msg: Capabilities) -> str:
    return f"{msg.robot}: {', '.join(msg.actions)}"


def _error(msg: Error) -> str:
    about = f" (about {_short(msg.about)})" if msg.about else ""
    return f"{msg.origin} {msg.error}: {msg.message}{about}"


def _percept(msg: Percept) -> str:
    parts = [] if msg.speaking is None else ["speaking" if msg.speaking else "silent"]
    parts += [f"looking={msg.looking}"] if msg.looking else []
    parts += [f"face=({msg.face.yaw:g},{msg.face.pitch:g})"] if msg.face else []
    return f"{msg.source}: {' '.join(parts)}"


def _reaction(msg: ReactiveAction) -> str:
    actions = ", ".join(" ".join([a.name, *map(str, a.args)]) for a in msg.actionList)
    busy = f"hold {msg.hold_ms} ms" if msg.when_busy == "hold" else "drop if busy"
    return f"{msg.robot} {_short(msg.id)} {msg.rule} ({msg.behaviour}, {busy}): {actions}"


def _reactive_event(msg: ReactiveEvent) -> str:
    detail = msg.error or msg.reason
    tail = f": {detail}" if detail else (f" by {_short(msg.by)}" if msg.by else "")
    parts = f" [{', '.join(msg.parts)}]" if msg.parts and msg.status in ("started", "held") else ""
    return f"{msg.robot} {_short(msg.action_id)} {msg.rule} {msg.status}{parts}{tail}"


_DESCRIBE: Final[dict[type, Callable[[Any], str]]] = {
    StateUpdate: _state,
    Intent: _intent,
    Outcome: _outcome,
    ActionScript: _script,
    ActionEvent: _action_event,
    ScriptEvent: _script_event,
    Cancel: _cancel,
    Capabilities: _capabilities,
    Error: _error,
    Percept: _percept,
    ReactiveAction: _reaction,
    ReactiveEvent: _reactive_event,
}
_KINDS: Final = {
    ReactiveAction: "reaction",
    ReactiveEvent: "reactive",
    StateUpdate: "state",
    ActionScript: "script",
    ActionEvent: "event",
    ScriptEvent: "event",
}


def _kind(msg: Message) -> str:
    return _KINDS.get(type(msg), type(msg).__name__.lower())


def _value(value: object) -> str:
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))


def _short(identifier: str | None) -> str:
    return (identifier or "")[:SHORT]


def _clock(when: datetime) -> str:
    return when.astimezone().strftime("%H:%M:%S.%f")[:-3]

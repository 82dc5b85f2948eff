"""The Zenoh key-expression layout of the stack: every key a service uses is built here, and checked.

All keys live under one namespace, ``sar/<ns>/`` (a deployment, e.g. one study room).

| key | kind | message | from → to |
|---|---|---|---|
| `sar/<ns>/state/<source>` | put | `StateUpdate` | perception → planner, decider |
| `sar/<ns>/intent` | put | `Intent` | decider, console → planner |
| `sar/<ns>/robot/<robot>/script` | put | `ActionScript` | planner → bridge |
| `sar/<ns>/robot/<robot>/event` | put | `ScriptEvent`, `ActionEvent` | bridge → anyone |
| `sar/<ns>/robot/<robot>/cancel` | put | `Cancel` | anyone → bridge |
| `sar/<ns>/outcome` | put | `Outcome` | planner → anyone |
| `sar/<ns>/planner/plan` | queryable | `Intent` → `Outcome`, `ActionScript`s | anyone → planner |
| `sar/<ns>/state` | queryable | nothing → a `StateUpdate` per source (the whole state) | anyone → planner |
| `sar/<ns>/planner/reload` | queryable | `Models` → `Models` (now served) or `Error` | anyone → planner |
| `sar/<ns>/robot/<robot>/capabilities` | queryable | nothing → `Capabilities` | anyone → bridge |
| `sar/<ns>/error/<service>` | put | `Error` | any service → anyone |
| `sar/<ns>/alive/<service>/<instance>` | liveliness token | (presence) | every service |
| `sar/<ns>/info/<service>/<instance>` | queryable | nothing → `ServiceInfo` (version, clock) | every service |
| `sar/<ns>/planner/coverage` | queryable | nothing → `Coverage` (the model view) | anyone → planner |
| `sar/<ns>/percept/<source>` | put | `Percept` (the user speaking, looking, the face) | perception → reactive |
| `sar/<ns>/robot/<robot>/reactive` | put | `ReactiveAction` | reactive → bridge |
| `sar/<ns>/robot/<robot>/reactive-event` | put | `ReactiveEvent` | bridge → anyone |

A name chunk (namespace, source, robot, service, instance) is 1-64 characters: letters, digits, ``_``, ``-``
and ``.``, starting with a letter or a digit. That keeps out every character Zenoh gives a meaning to
(``/`` separates chunks, ``*`` and ``$`` are wildcards, a leading ``@`` is the admin space, which ``**`` never
matches), as well as spaces and ``?``/``#`` that would break selectors and URLs. Subscriptions may pass
:data:`ANY` where a name goes, to match every robot, source, service or instance.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final

ROOT: Final = "sar"
ANY: Final = "*"
"""Matches any one name (a robot, a source, ...) in a key used to subscribe, query or watch."""

NAME_PATTERN: Final = r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$"
_NAME = re.compile(NAME_PATTERN)
# Characters worth naming in an error because Zenoh gives them a meaning.
_SPECIAL = {"/": "the chunk separator", "*": "a wildcard", "$": "a wildcard", "@": "the admin-space marker"}


class KeyExprError(ValueError):
    """A name that cannot be a key chunk, or a key that is not in this layout."""


def check_name(value: str, what: str = "name", *, wildcard: bool = False) -> str:
    """``value`` if it can be one key chunk, else a :class:`KeyExprError` saying what is wrong with it."""
    if wildcard and value == ANY:
        return value
    if not isinstance(value, str):
        raise KeyExprError(f"{what} must be a string, not {type(value).__name__}")
    if not value:
        raise KeyExprError(f"{what} is empty")
    for char, meaning in _SPECIAL.items():
        if char in value:
            raise KeyExprError(f"{what} {value!r} contains {char!r} ({meaning} in Zenoh key expressions)")
    if not _NAME.match(value):
        raise KeyExprError(
            f"{what} {value!r} must be 1-64 letters, digits, '_', '-' or '.', starting with a letter or digit"
        )
    return value


@dataclass(frozen=True, slots=True)
class Route:
    """What a concrete key stands for: its ``kind`` (a row of the table) and the names in it."""

    namespace: str
    kind: str
    robot: str | None = None
    source: str | None = None
    service: str | None = None
    instance: str | None = None


@dataclass(frozen=True, slots=True)
class Keys:
    """The keys of one namespace; every method checks its names and returns the key expression."""

    namespace: str

    def __post_init__(self) -> None:
        check_name(self.namespace, "namespace")

    @property
    def root(self) -> str:
        return f"{ROOT}/{self.namespace}"

    def everything(self) -> str:
        """Every data key of the namespace (what a recorder subscribes to)."""
        return f"{self.root}/**"

    def state(self, source: str) -> str:
        return f"{self.root}/state/{check_name(source, 'source', wildcard=True)}"

    def intent(self) -> str:
        return f"{self.root}/intent"

    def percept(self, source: str) -> str:
        """Where perception ``source`` says what it sees of the user moment to moment (``Percept``)."""
        return f"{self.root}/percept/{check_name(source, 'source', wildcard=True)}"

    def reactive(self, robot: str) -> str:
        """The reactive actions for ``robot`` (``ReactiveAction``): reactive service → bridge."""
        return self._robot(robot, "reactive")

    def reactive_event(self, robot: str) -> str:
        """What became of ``robot``'s reactive actions (``ReactiveEvent``): bridge → anyone."""
        return self._robot(robot, "reactive-event")

    def script(self, robot: str) -> str:
        return self._robot(robot, "script")

    def event(self, robot: str) -> str:
        return self._robot(robot, "event")

    def cancel(self, robot: str) -> str:
        return self._robot(robot, "cancel")

    def outcome(self) -> str:
        return f"{self.root}/outcome"

    def plan(self) -> str:
        """The planner's queryable: an Intent in, its Outcome and scripts out."""
        return f"{self.root}/planner/plan"

    def state_query(self) -> str:
        """The planner's queryable for the current state."""
        return f"{self.root}/state"

    def reload(self) -> str:
        """The planner's queryable to load its HDDL models again: Models in, Models or an Error out."""
        return f"{self.root}/planner/reload"

    def coverage(self) -> str:
        """The planner's queryable for what its models cover: nothing in, a Coverage out."""
        return f"{self.root}/planner/coverage"

    def capabilities(self, robot: str) -> str:
        return self._robot(robot, "capabilities")

    def error(self, service: str) -> str:
        """Where ``service`` reports what went wrong (``Error`` messages); :data:`ANY` to watch every one."""
        return f"{self.root}/error/{check_name(service, 'service', wildcard=True)}"

    def alive(self, service: str, instance: str) -> str:
        """A liveliness token key; pass :data:`ANY` to watch every service or instance."""
        service = check_name(service, "service", wildcard=True)
        return f"{self.root}/alive/{service}/{check_name(instance, 'instance', wildcard=True)}"

    def info(self, service: str, instance: str) -> str:
        """A service instance's info queryable (beside its liveliness token); :data:`ANY` to ask every one."""
        service = check_name(service, "service", wildcard=True)
        return f"{self.root}/info/{service}/{check_name(instance, 'instance', wildcard=True)}"

    def _robot(self, robot: str, what: str) -> str:
        return f"{self.root}/robot/{check_name(robot, 'robot', wildcard=True)}/{what}"

    def parse(self, key: str) -> Route:
        """What a concrete key of this namespace stands for; a :class:`KeyExprError` if it is not one."""
        prefix = self.root + "/"
        if not key.startswith(prefix):
            raise KeyExprError(f"key {key!r} is not under {prefix!r}")
        chunks = key[len(prefix) :].split("/")
        for chunk in chunks:
            check_name(chunk, f"chunk of key {key!r}")
        route = _route(self.namespace, chunks)
        if route is None:
            raise KeyExprError(f"key {key!r} is not in the layout of shared/keys.py")
        return route


# The rows of the table by shape: (chunk words, where the names sit), names as None.
_SHAPES: Final = {
    ("intent",): "intent",
    ("outcome",): "outcome",
    ("state",): "state-query",
    ("planner", "plan"): "plan",
    ("planner", "reload"): "reload",
    ("planner", "coverage"): "coverage",
    ("state", None): "state",
    ("percept", None): "percept",
    ("robot", None, "script"): "script",
    ("robot", None, "event"): "event",
    ("robot", None, "cancel"): "cancel",
    ("robot", None, "capabilities"): "capabilities",
    ("robot", None, "reactive"): "reactive",
    ("robot", None, "reactive-event"): "reactive-event",
    ("alive", None, None): "alive",
    ("info", None, None): "info",
    ("error", None): "error",
}


def _route(namespace: str, chunks: list[str]) -> Route | None:
    for shape, kind in _SHAPES.items():
        if len(shape) != len(chunks):
            continue
        if all(word is None or word == chunk for word, chunk in zip(shape, chunks, strict=True)):
            return _named(namespace, kind, chunks)
    return None


def _named(namespace: str, kind: str, chunks: list[str]) -> Route:
    if kind in ("state", "percept"):
        return Route(namespace, kind, source=chunks[1])
    if kind == "error":
        return Route(namespace, kind, service=chunks[1])
    if kind in ("alive", "info"):
        return Route(namespace, kind, service=chunks[1], instance=chunks[2])
    if chunks[0] == "robot":
        return Route(namespace, kind, robot=chunks[1])
    return Route(namespace, kind)

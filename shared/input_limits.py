"""The limits on everything that comes in, in one place: each a named constant, each checked where the
input is first read, and a violation a :class:`~shared.messages.MessageError` that names the limit and
never echoes the input back.

| limit | value | checked |
|---|---|---|
| ``MAX_PAYLOAD_BYTES`` | 256 KiB | a message's bytes, before anything decodes them (``decode``, the bus, HTTP bodies) |
| ``MAX_DEPTH`` | 32 | how deeply a message's JSON nests (before decoding: the decoder recurses) |
| ``MAX_TEXT_CHARS`` | 1,000 | a string argument of an action (a SayText's words: over a minute of speech) |
| ``MAX_ACTIONS`` | 200 | actions in one script |
| ``MAX_ROBOTS`` | 16 | robots one intent names |
| ``MAX_FACTS`` | 64 | facts (or cleared descriptors, or conditions) in one state update or intent |
| ``MAX_VALUE_CHARS`` | 256 | a state value's string |
| ``MAX_KEYS_REMEMBERED`` | 256 | keys a bus declares a publisher for (beyond them, it puts from the session) |
| ``MAX_HDDL_DEPTH`` | 64 | how deeply an HDDL file's parentheses nest (before parsing: validating and compiling recurse) |
| ``MAX_SHOWN_CHARS`` | 200 | how much of an input a reason, log line or record may quote |

Text for a robot also may not hold control characters (NUL and the rest of C0 and C1, but tab and
newline) or the Unicode bidirectional controls (U+202A-U+202E, U+2066-U+2069) that make text read
otherwise than it is spoken. The messages' fields carry the length limits (``shared/messages.py``).
"""

from __future__ import annotations

import re
from typing import Final

MAX_PAYLOAD_BYTES: Final = 256 * 1024
MAX_DEPTH: Final = 32
MAX_TEXT_CHARS: Final = 1000
MAX_ACTIONS: Final = 200
MAX_ROBOTS: Final = 16
MAX_FACTS: Final = 64
MAX_VALUE_CHARS: Final = 256
MAX_KEYS_REMEMBERED: Final = 256
# The IPC 2020 benchmarks and the project's own models nest at most 6 deep; 64 leaves room for any written
# by hand while keeping the validator's and compiler's recursion far inside Python's frame limit.
MAX_HDDL_DEPTH: Final = 64
MAX_SHOWN_CHARS: Final = 200

_UNSAFE_TEXT: Final = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")
# Possessive: a plain `(?:[^"\\]|\\.)*` keeps a backtracking point per character of a string (32 MB for
# one of 260,000 characters; the fuzz tests found it); this keeps none.
_JSON_TOKENS: Final = re.compile(rb'"(?:[^"\\]++|\\.)*+"|[\[\]{}]')
_JSON_STRINGS: Final = re.compile(rb'"(?:[^"\\]++|\\.)*+"')
_AS_PARENTHESES: Final = bytes.maketrans(b"[{]}", b"(())")
_NOT_BRACKETS: Final = bytes(sorted(set(range(256)) - set(b"[]{}")))
_TOO_DEEP: Final = f"nested deeper than {MAX_DEPTH} levels (MAX_DEPTH)"


_LENGTH_NAMES: Final = {
    MAX_TEXT_CHARS: "MAX_TEXT_CHARS",
    MAX_ACTIONS: "MAX_ACTIONS",
    MAX_ROBOTS: "MAX_ROBOTS",
    MAX_FACTS: "MAX_FACTS",
    MAX_VALUE_CHARS: "MAX_VALUE_CHARS",
}
_LENGTH: Final = re.compile(r"of length <= (\d+)$")


def named(reason: str) -> str:
    """The decoder's "Expected `array` of length <= 16" with the limit's name added."""
    found = _LENGTH.search(reason)
    name = _LENGTH_NAMES.get(int(found[1])) if found else None
    return f"{reason} ({name})" if name else reason


def size_problem(size: int) -> str | None:
    """Why a payload of ``size`` bytes is refused, or None."""
    if size > MAX_PAYLOAD_BYTES:
        return f"{size:,} bytes, over the limit of {MAX_PAYLOAD_BYTES:,} (MAX_PAYLOAD_BYTES)"
    return None


def depth_problem(data: bytes) -> str | None:
    """Why JSON ``data`` nests too deeply to decode, or None; cheap for the usual message.

    Few brackets: nothing to look at. Else the strings are cut out and the brackets kept (both in C), and
    the innermost pairs are taken away a level at a time (each level one ``bytes.replace``): what is left
    after :data:`MAX_DEPTH` levels nests deeper. A walk token by token in Python took 45% of a busy
    recorder's time (an ActionScript has more than 32 brackets); only brackets that do not pair up (no
    JSON, but the decoder must not recurse on them either) are walked so, in :func:`_walked_depth_problem`.
    """
    if data.count(b"[") + data.count(b"{") <= MAX_DEPTH:
        return None
    brackets = _outside_strings(data).translate(_AS_PARENTHESES, _NOT_BRACKETS)
    for _ in range(MAX_DEPTH):
        if not brackets:
            return None
        inner = brackets.replace(b"()", b"")
        if len(inner) == len(brackets):
            return _walked_depth_problem(data)  # brackets that do not pair up
        brackets = inner
    if b"()" in brackets:  # a pair inside MAX_DEPTH others
        return _TOO_DEEP
    return None if not brackets else _walked_depth_problem(data)


def _outside_strings(data: bytes) -> bytes:
    """``data`` with its JSON strings cut out (a quote that no later quote closes starts none)."""
    if b"\\" in data:  # an escaped quote does not end a string
        return _JSON_STRINGS.sub(b"", data)
    parts = data.split(b'"')  # without escapes, every other part is a string's inside
    outside = b"".join(parts[::2])
    return outside + parts[-1] if len(parts) % 2 == 0 else outside


def _walked_depth_problem(data: bytes) -> str | None:
    """:func:`depth_problem` token by token, as the decoder would meet them: for brackets that do not pair."""
    depth = 0
    for token in _JSON_TOKENS.finditer(data):
        mark = token[0]
        if mark in (b"[", b"{"):
            depth += 1
            if depth > MAX_DEPTH:
                return _TOO_DEEP
        elif mark in (b"]", b"}"):
            depth -= 1
    return None


def shown(value: object, limit: int = MAX_SHOWN_CHARS) -> str:
    """``value`` as text fit to quote in a reason, a log line or a record: at most ``limit`` characters,
    with how much more there was (an input is never echoed back whole)."""
    text = value if isinstance(value, str) else repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text) - limit:,} more characters)"


def text_problem(text: str) -> str | None:
    """Why ``text`` may not go to a robot, or None (its length is a field limit, checked apart)."""
    found = _UNSAFE_TEXT.search(text)
    if found is not None:
        return f"contains the control character U+{ord(found[0]):04X}, which robot text may not hold"
    return None

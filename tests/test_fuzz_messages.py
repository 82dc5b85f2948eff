"""Fuzzing every message decoder (``shared.messages.decode`` for AnyMessage, each message type and the
attachment) and the paper-script reader (``shared.paper_script``): whatever the bytes, the answer is a
message or a ``MessageError`` whose text is short (never the input echoed), with no other exception, no
hang and bounded memory (``tests/fuzzing.py``). A message that decodes encodes back to itself.

Inputs: random bytes; random JSON; real messages (``tests/test_messages.py``'s samples) with one field
replaced, dropped, added, blown up in length or nested deep; paper scripts likewise.
"""

from __future__ import annotations

import json
from typing import Any

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from shared import input_limits as limits
from shared.messages import MESSAGE_TYPES, AnyMessage, Attachment, MessageError, Origin, decode, encode
from shared.paper_script import is_message, read_paper_script, read_script
from tests.fuzzing import LONG, SHORT, bounded
from tests.test_messages import SAMPLES

KINDS: list[Any] = [AnyMessage, *MESSAGE_TYPES, Attachment]
REASON_CHARS = 2 * limits.MAX_SHOWN_CHARS + 300  # the type's name, the key, the path and the reason
FIELDS = sorted(
    {name for msg in SAMPLES for name in json.loads(encode(msg))} | {"actionList", "args", "name"}
)
ORIGIN = Origin("fuzz", "main")

scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=40)
    | st.sampled_from(
        ["", "planned", "misty", "instruct", "SayText", "\x00", "\u202e", "2024-01-01T00:00:00Z"]
    )
)
keys = st.sampled_from(FIELDS) | st.text(max_size=12)
json_values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(keys, inner, max_size=6),
    max_leaves=25,
)


DEEP = "\ufdd0deep\ufdd0"  # a placeholder the serialised text replaces with brackets nested deep


@st.composite
def long_or_deep(draw: st.DrawFn) -> Any:
    """A value past a limit: a string of up to 300,000 characters, or (DEEP) a list nested deep."""
    if draw(st.booleans()):
        return draw(st.sampled_from("xé\x00")) * draw(st.integers(0, 300_000))
    return DEEP


@st.composite
def mutated(draw: st.DrawFn, samples: list[dict[str, Any]]) -> bytes:
    """One of ``samples`` (JSON objects) with a few of its fields, at any depth, changed."""
    doc = json.loads(json.dumps(draw(st.sampled_from(samples))))
    for _ in range(draw(st.integers(1, 3))):
        holder: Any = doc
        while True:  # walk down to a container to change something in
            children = list(holder.items()) if isinstance(holder, dict) else list(enumerate(holder))
            inner = [(k, v) for k, v in children if isinstance(v, dict | list) and v]
            if not inner or draw(st.booleans()):
                break
            holder = draw(st.sampled_from(inner))[1]
        change = draw(st.sampled_from(["replace", "drop", "add", "long"]))
        names = list(holder) if isinstance(holder, dict) else list(range(len(holder)))
        if change == "add" or not names:
            if isinstance(holder, dict):
                holder[draw(keys)] = draw(json_values)
            else:
                holder.append(draw(json_values))
            continue
        name = draw(st.sampled_from(names))
        if change == "drop":
            del holder[name]
        else:
            holder[name] = draw(long_or_deep() if change == "long" else json_values)
    text = json.dumps(doc, ensure_ascii=False)
    depth = draw(st.integers(limits.MAX_DEPTH - 2, 5000))
    return text.replace(f'"{DEEP}"', "[" * depth + "]" * depth).encode()


MESSAGES = [json.loads(encode(msg)) for msg in SAMPLES]
PAPER = [
    {
        "intent": "confirm",
        "description": "well done",
        "actionList": [{"name": "SayText", "args": ["Well done."]}, {"name": "Pause", "args": [500]}],
        "priority": 5,
    },
    {"intent": "instruct", "description": "", "actionList": []},
]
inputs = (
    st.binary(max_size=2000)
    | json_values.map(lambda v: json.dumps(v).encode())
    | mutated(MESSAGES)
    | mutated(PAPER)
)


def check_decode(data: bytes, kind: Any) -> None:
    with bounded():
        try:
            msg = decode(data, kind)
        except MessageError as err:
            assert len(str(err)) < REASON_CHARS, str(err)[:1000]
            return
        assert decode(encode(msg), kind) == msg


@SHORT
@given(data=inputs, kind=st.sampled_from(KINDS))
def test_every_decoder_answers_a_message_or_a_short_error(data: bytes, kind: Any) -> None:
    check_decode(data, kind)


@SHORT
@given(data=mutated(MESSAGES))
def test_mutated_messages_decode_or_are_refused_briefly_as_any_message(data: bytes) -> None:
    check_decode(data, AnyMessage)


def check_paper(data: bytes) -> None:
    with bounded():
        try:
            paper = read_paper_script(data)
        except MessageError as err:
            assert len(str(err)) < REASON_CHARS, str(err)[:1000]
        else:
            assert all(isinstance(a.name, str) for a in paper.actionList)
        try:
            script = read_script(data, origin=ORIGIN, robot="misty")
        except MessageError as err:
            assert len(str(err)) < REASON_CHARS, str(err)[:1000]
        else:
            assert decode(encode(script), AnyMessage) == script
        assert is_message(data) in (True, False)


@SHORT
@given(data=inputs)
def test_the_paper_reader_answers_a_script_or_a_short_error(data: bytes) -> None:
    check_paper(data)


@SHORT
@given(data=mutated(PAPER))
def test_mutated_paper_scripts_are_read_or_refused_briefly(data: bytes) -> None:
    check_paper(data)


@pytest.mark.slow
@pytest.mark.fuzz
@LONG
@given(data=inputs, kind=st.sampled_from(KINDS))
def test_every_decoder_long_run(data: bytes, kind: Any) -> None:
    check_decode(data, kind)
    check_paper(data)


def test_the_fuzzed_inputs_reach_every_kind_of_answer() -> None:
    """The strategies are not all refused at the first byte: some inputs decode, some fail deep inside."""
    found: dict[str, int] = {}

    @SHORT
    @given(data=mutated(MESSAGES))
    def tally(data: bytes) -> None:
        try:
            decode(data, AnyMessage)
            found["decoded"] = found.get("decoded", 0) + 1
        except MessageError as err:
            kind = "limit" if "MAX_" in err.reason else "deep" if err.path != "$" else "top"
            found[kind] = found.get(kind, 0) + 1

    tally()
    assert {"decoded", "limit", "deep"} <= set(found), found
    assert isinstance(msgspec.json.decode(encode(SAMPLES[0])), dict)


def test_the_depth_check_costs_little_memory_on_a_long_string() -> None:
    """The long run found it: the depth check's tokenizer kept a backtracking point per character."""
    data = b'{"type": "' + b"x" * 260_000 + b'", "origin": ' + b"[" * 40 + b"]" * 40 + b"}"
    with bounded(seconds=1.0, memory=4 * len(data)):
        assert limits.depth_problem(data) is not None
        assert not is_message(data)

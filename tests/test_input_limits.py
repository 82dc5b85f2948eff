"""The limits on what comes in (``shared/input_limits.py``): each violation a MessageError (on the bus an
Error, over HTTP a 4xx) that names the limit and stays short, never the input echoed back; a real planner
answers each and goes on planning; a bridge's HTTP endpoint refuses each before the robot sees it.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmarks.overload import stand_in_robot, wait_addressed
from shared import input_limits as limits
from shared.bus import Bus, RawSample, Received, open_router
from shared.messages import (
    Action,
    ActionScript,
    Cancel,
    Intent,
    MessageError,
    Origin,
    decode,
    encode,
)
from shared.testing import ServiceProcess, wait_subscribed, wait_until

ORIGIN = Origin(service="test", instance="limits")
MARK = "zq-echo-marker"  # appears in each oversize input: it must not come back


def intent_json(**fields: object) -> bytes:
    return encode(Intent(origin=ORIGIN, intent="instruct", **fields))  # type: ignore[arg-type]


def script(*args: object, count: int = 1) -> ActionScript:
    return ActionScript(
        origin=ORIGIN,
        intent_id="i-1",
        robot="misty",
        intent="confirm",
        description="d",
        actionList=tuple(Action("SayText", ("hello",)) for _ in range(count)),
    )


def deep(levels: int) -> bytes:
    nested = b"[" * levels + b"]" * levels
    return intent_json().replace(b'"conditions":{}', b'"conditions":{"x":' + nested + b"}")


CASES: list[tuple[str, bytes, type, str]] = [
    ("payload", b'{"a":"' + MARK.encode() * 30_000 + b'"}', Intent, "MAX_PAYLOAD_BYTES"),
    ("depth", deep(100_000), Intent, "MAX_DEPTH"),
    ("robots", intent_json(robots=tuple(f"r{i}" for i in range(17))), Intent, "MAX_ROBOTS"),
    (
        "value",
        intent_json(conditions={"gaze": MARK * 100}),
        Intent,
        "MAX_VALUE_CHARS",
    ),
    ("facts", intent_json(conditions={f"d{i}": 1 for i in range(65)}), Intent, "MAX_FACTS"),
    (
        "text",
        encode(script()).replace(b'"hello"', b'"' + MARK.encode() * 100 + b'"'),
        ActionScript,
        "MAX_TEXT_CHARS",
    ),
    (
        "actions",
        encode(script(count=1)).replace(
            b'"actionList":[', b'"actionList":[' + b'{"name":"Pause","args":[1]},' * 200
        ),
        ActionScript,
        "MAX_ACTIONS",
    ),
]


@pytest.mark.parametrize(("what", "data", "kind", "limit"), CASES, ids=[c[0] for c in CASES])
def test_each_limit_is_a_short_error_naming_it(what: str, data: bytes, kind: type, limit: str) -> None:
    with pytest.raises(MessageError) as caught:
        decode(data, kind)
    text = str(caught.value)
    assert limit in text, text
    assert MARK not in text and len(text) < 200, text


def test_under_each_limit_everything_decodes() -> None:
    assert limits.depth_problem(deep(limits.MAX_DEPTH - 2)) is None  # the message's own two levels
    assert limits.depth_problem(deep(limits.MAX_DEPTH - 1)) is not None
    decode(intent_json(robots=tuple(f"r{i}" for i in range(limits.MAX_ROBOTS))), Intent)
    long = encode(script()).replace(b'"hello"', b'"' + b"a" * limits.MAX_TEXT_CHARS + b'"')
    assert len(decode(long, ActionScript).actionList[0].args[0]) == limits.MAX_TEXT_CHARS
    brackets = encode(script()).replace(b'"hello"', b'"' + b"[" * 100 + b'"')  # in a string: no nesting
    decode(brackets, ActionScript)


def _depth_as_the_decoder_meets_it(data: bytes) -> int:
    """The deepest nesting of ``data``'s brackets outside its strings, one character at a time (a quote
    that no later quote closes starts no string)."""
    depth = deepest = i = 0
    while i < len(data):
        char = data[i : i + 1]
        if char == b'"':
            end = _string_end(data, i + 1)
            if end is not None:
                i = end + 1
                continue
        elif char in b"[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in b"]}":
            depth -= 1
        i += 1
    return deepest


def _string_end(data: bytes, i: int) -> int | None:
    while i < len(data):
        if data[i : i + 1] == b"\\":
            i += 2
        elif data[i : i + 1] == b'"':
            return i
        else:
            i += 1
    return None


_ATOMS = st.sampled_from([b"1", b'"a"', b'"[{"', b'"]}"', b'"\\\\"', b'"\\"["', b'"'])
_JSONISH = st.recursive(
    _ATOMS,
    lambda inner: st.lists(inner, max_size=3).flatmap(
        lambda items: st.sampled_from([b"[%s]", b"{%s}", b"[%s", b"%s}"]).map(
            lambda shape: shape % b",".join(items)
        )
    ),
    max_leaves=24,
)


@pytest.mark.parametrize(
    ("inner", "deepest"),
    [
        (b'"[]"', 32),  # brackets in a string do not nest
        (b'"[', 33),  # a quote no other closes starts no string: its bracket nests
        (b'"\\"[]"', 32),  # an escaped quote does not end the string
        (b'"\\\\"[]', 33),  # an escaped backslash does not escape the quote
        (b"[]", 33),
        (b"[", 33),  # unpaired: the decoder would recurse all the same
    ],
)
def test_the_depth_check_at_the_limit(inner: bytes, deepest: int) -> None:
    data = b"[" * limits.MAX_DEPTH + inner + b"]" * limits.MAX_DEPTH
    assert _depth_as_the_decoder_meets_it(data) == deepest
    assert (limits.depth_problem(data) is not None) == (deepest > limits.MAX_DEPTH)


@settings(max_examples=400)
@given(_JSONISH, st.integers(0, limits.MAX_DEPTH + 2))
def test_the_depth_check_agrees_with_a_walk_through_the_brackets(inner: bytes, nesting: int) -> None:
    # Near the limit, with strings holding brackets and quotes, and now and then a bracket unpaired.
    data = b"[" * nesting + inner + b"]" * nesting
    too_deep = limits.depth_problem(data) is not None
    assert too_deep == (_depth_as_the_decoder_meets_it(data) > limits.MAX_DEPTH), data


@pytest.mark.parametrize("char", ["\x00", "\u202e", "\u2066", "\x1b", "\x85"])
def test_robot_text_holds_no_control_or_bidi_characters(char: str) -> None:
    with pytest.raises(ValueError, match=f"U\\+{ord(char):04X}, which robot text may not hold"):
        Action("SayText", (f"open{char}the door",))
    Action("SayText", ("two lines\nand a\ttab",))  # layout characters are text


def test_the_planner_answers_every_over_limit_intent_shortly_and_goes_on_planning() -> None:
    with open_router() as router:
        config = router.client_config("t-limits")
        with (
            ServiceProcess("services.planner", config=config, ready="planner") as planner,
            Bus("test", config) as bus,
        ):
            got: list[tuple[str, bytes]] = []
            lock = threading.Lock()

            def on_any(sample: RawSample, received: Received) -> None:
                with lock:
                    got.append((received.key, sample.payload))

            bus.subscribe_raw(bus.keys.outcome(), on_any)
            bus.subscribe_raw(bus.keys.error("planner"), on_any)
            stand_in_robot(bus)  # misty is alive: the good intent is planned, not undeliverable
            wait_addressed(bus)
            wait_subscribed(bus)
            bad = [data for _, data, kind, _ in CASES if kind is Intent]
            for data in bad:
                bus.publish_raw(bus.keys.intent(), RawSample(data))
            good = Intent(origin=bus.origin, intent="confirm", robots=("misty",), conditions={"level": 1})
            bus.publish(bus.keys.intent(), good)

            def answered() -> bool:
                with lock:
                    return len(got) >= len(bad) + 1

            assert wait_until(answered, 20), (got, planner.output()[-2000:])
            with lock:
                replies = [payload for _, payload in got]
            planned = [r for r in replies if good.id.encode() in r]
            assert planned and b'"planned"' in planned[0]
            for reply in replies:
                assert MARK.encode() not in reply and len(reply) < 2000, reply[:300]
            text = b"\n".join(replies).decode()
            for limit in ("MAX_PAYLOAD_BYTES", "MAX_DEPTH", "MAX_ROBOTS", "MAX_VALUE_CHARS", "MAX_FACTS"):
                assert limit in text, (limit, text)
            assert "Traceback" not in planner.output() and "RecursionError" not in planner.output()


def rss_mib() -> float:
    return int(Path(f"/proc/{os.getpid()}/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_a_bus_told_of_ever_new_keys_stays_flat_and_still_delivers_on_each() -> None:
    with open_router() as router, Bus("test", router.client_config("t-keys")) as bus:
        got: list[Cancel] = []
        late = f"r{limits.MAX_KEYS_REMEMBERED + 50}"
        bus.subscribe(bus.keys.cancel(late), Cancel, lambda c, _: got.append(c))
        wait_subscribed(bus)
        for i in range(limits.MAX_KEYS_REMEMBERED + 100):  # past the declared publishers
            bus.publish(bus.keys.cancel(f"r{i}"), Cancel(origin=bus.origin, robot=f"r{i}"))
        assert wait_until(lambda: len(got) == 1) and got[0].robot == late
        before = rss_mib()
        for i in range(3000):  # each new key would cost ~4.5 KB here (client and router) if declared
            bus.publish(bus.keys.cancel(f"n{i}"), Cancel(origin=bus.origin, robot=f"n{i}"))
        assert rss_mib() - before < 4, (before, rss_mib())

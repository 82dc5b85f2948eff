"""What a hostile or broken input costs, and what comes back of it: a message over a limit is recorded as
one short record (key, size, the limit), never echoed whole in a reason, a log line or a recording line;
the simulated user's reactions wait in a bounded queue that drops the oldest, counted.
"""

from __future__ import annotations

import io
import json
import typing
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
import zenoh

from services.perception.simulated import MAX_QUEUED, Session
from shared import logs, records
from shared.bus import Bus, RawSample
from shared.config import BusConfig
from shared.input_limits import MAX_DEPTH, MAX_PAYLOAD_BYTES, MAX_SHOWN_CHARS
from shared.messages import AnyMessage, Intent, MessageError, Origin, decode, encode
from shared.records import Record, capture
from shared.testing import RouterProcess, run_service, start_router, wait_subscribed, wait_until

NS = "t-hostile"
ORIGIN = Origin("test", "pytest")
INTENT = json.loads(encode(Intent(origin=ORIGIN, intent="instruct")))


def intent_with(**fields: object) -> bytes:
    return json.dumps({**INTENT, **fields}).encode()


def deep(levels: int) -> bytes:
    return b'{"type": "Intent", "conditions": ' + b"[" * levels + b"]" * levels + b"}"


HUGE = intent_with(conditions={"level": "v" * 50_000_000})  # a 50 MB intent
BIG_VALUE = intent_with(conditions={"level": "v" * 200_000})  # under the size limit, over the value limit


# ---- the decoders' reasons -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "payload",
    [
        HUGE,
        deep(100_000),
        BIG_VALUE,
        intent_with(type="I" * 200_000),  # the type tag is quoted by the decoder
        json.dumps({**INTENT, "f" * 200_000: 1}).encode(),  # so is an unknown field's name
        intent_with(status="s" * 200_000, type="Outcome", intent_id="x"),  # and an enum value
    ],
    ids=["50MB", "deep", "big-value", "type-tag", "unknown-field", "enum-value"],
)
def test_a_refusal_never_quotes_the_input_whole(payload: bytes) -> None:
    for kind in (Intent, AnyMessage):
        with pytest.raises(MessageError) as caught:
            decode(payload, kind)
        # what the error may say besides the input: the union of message types it tried, and a sentence
        own_words = len(" | ".join(t.__name__ for t in typing.get_args(AnyMessage))) + 200
        assert len(str(caught.value)) < 2 * MAX_SHOWN_CHARS + own_words, str(caught.value)[:500]


# ---- the recorder's records --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("payload", "limit"),
    [(HUGE, "MAX_PAYLOAD_BYTES"), (deep(100_000), "MAX_DEPTH"), (deep(MAX_DEPTH + 1), "MAX_DEPTH")],
)
def test_a_message_over_a_limit_is_recorded_as_a_short_record(payload: bytes, limit: str) -> None:
    record = capture(f"sar/{NS}/intent", RawSample(payload, b"x" * (MAX_PAYLOAD_BYTES + 1)), 7)
    assert record.refused and record.size == len(payload) and limit in record.error
    assert record.raw is None and bytes(record.message) == b"" and record.attachment_raw is None
    line = records.to_json(record)
    assert len(line) < 500, line[:500]
    assert records.from_json(line) == record


def test_a_malformed_message_within_the_limits_keeps_its_bytes() -> None:
    record = capture(f"sar/{NS}/intent", RawSample(BIG_VALUE), 7)
    assert not record.refused and record.raw == BIG_VALUE and "MAX_VALUE_CHARS" in record.error


# ---- log lines -----------------------------------------------------------------------------------------
def test_a_log_line_carries_a_bounded_part_of_any_value() -> None:
    out = io.StringIO()
    logs.configure("test", "main", stream=out)
    log = logs.get_logger("hostile")
    log.warning("malformed intent", problem="p" * 2_000_000, facts={"level": "v" * 2_000_000}, n=3)
    try:
        raise ValueError("x" * 2_000_000)
    except ValueError:
        log.exception("failed")
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and all(len(line) < 3 * logs.MAX_LOG_VALUE_CHARS + 1000 for line in lines)
    first, second = map(json.loads, lines)
    assert first["n"] == 3 and "characters cut" in first["problem"] and first["problem"].startswith("ppp")
    assert "characters cut" in first["facts"] and first["event"] == "malformed intent"
    assert second["exception"].startswith("Traceback") and "ValueError" in second["exception"]
    assert "characters cut" in second["exception"]


# ---- the recorder and the planner over the bus --------------------------------------------------------
@pytest.fixture(scope="module")
def router() -> Iterator[RouterProcess]:
    with start_router() as running:
        assert isinstance(running, RouterProcess)
        yield running


@pytest.fixture(scope="module")
def config(router: RouterProcess) -> BusConfig:
    return router.client_config(NS, instance="pytest")


def test_the_recorder_records_refused_messages_and_goes_on(config: BusConfig, tmp_path: Path) -> None:
    big = intent_with(conditions={"level": "v" * 5_000_000})  # 5 MB: over the limit, quick to send
    with (
        run_service(
            "services.recorder",
            "--out",
            str(tmp_path),
            config=replace(config, instance="rec"),
            ready="recorder",
        ) as recorder,
        Bus("test", config) as bus,
    ):
        seen: list[int] = []
        bus.subscribe_raw(bus.keys.intent(), lambda s, _: seen.append(len(s.payload)))
        wait_subscribed(bus)
        raw = zenoh.open(config.to_zenoh())  # a client that sends what no Bus would
        try:
            key = bus.keys.intent()
            block = zenoh.CongestionControl.BLOCK  # else the router may drop a 5 MB put's fragments
            raw.put(key, big, congestion_control=block)
            raw.put(key, deep(100_000), congestion_control=block)
            bus.publish(key, Intent(origin=ORIGIN, intent="confirm"))
            assert wait_until(lambda: len(seen) >= 3), seen
            lines = lambda: sum(p.read_bytes().count(b"\n") for p in tmp_path.glob("*.jsonl"))  # noqa: E731
            assert wait_until(lambda: lines() >= 3), (lines(), list(tmp_path.iterdir()), recorder.output())
        finally:
            raw.close()
        assert recorder.stop() == 0, recorder.output()
        output = recorder.output()
    for path in (*tmp_path.glob("*.jsonl"), *tmp_path.glob("*.mcap")):
        # Two sessions put them: the bus gives no order between the raw puts and the bus's publish.
        found: list[Record] = sorted(records.read(path), key=lambda r: -r.size)
        assert [(r.refused, r.type) for r in found] == [(True, ""), (True, ""), (False, "Intent")]
        assert found[0].size == len(big) and "MAX_PAYLOAD_BYTES" in found[0].error
        assert found[1].size == len(deep(100_000)) and "MAX_DEPTH" in found[1].error
    assert all(len(line) < 2000 for line in next(tmp_path.glob("*.jsonl")).read_bytes().splitlines())
    assert len(output) < 20_000  # nothing of the 5 MB in its log either


def test_the_planner_answers_a_huge_intent_briefly(config: BusConfig) -> None:
    planner_config = replace(config, instance="planner")
    with (
        run_service(
            "services.planner", "--robots", "misty", config=planner_config, ready="planner"
        ) as planner,
        Bus("test", config) as bus,
    ):
        errors: list[str] = []
        outcomes: list[str] = []
        bus.subscribe_raw(bus.keys.error("planner"), lambda s, _: errors.append(s.payload.decode()))
        bus.subscribe_raw(bus.keys.outcome(), lambda s, _: outcomes.append(s.payload.decode()))
        wait_subscribed(bus)
        raw = zenoh.open(config.to_zenoh())
        try:
            huge = intent_with(conditions={"level": "v" * 5_000_000})
            # BLOCK for each: under load the default policy (drop) may drop a large sample before the
            # planner sees it, and the test is about the planner's answer, not the transport.
            for payload in (huge, BIG_VALUE, intent_with(type="I" * 200_000)):
                raw.put(bus.keys.intent(), payload, congestion_control=zenoh.CongestionControl.BLOCK)
            assert wait_until(lambda: len(errors) + len(outcomes) >= 3), planner.output()
        finally:
            raw.close()
        assert all(len(text) < 2000 for text in errors + outcomes), [t[:300] for t in errors + outcomes]
        planner.stop()
        assert all(len(line) < 10_000 for line in planner.output().splitlines())


# ---- the simulated user's reactions ------------------------------------------------------------------
def test_the_simulated_users_reactions_are_bounded_dropping_the_oldest() -> None:
    session = Session(3)
    for _ in range(30):
        session.step()
    for _ in range(10_000):  # scripts far faster than the user reacts
        session.hear("confirm")
    assert session.dropped > 0 and len(session._queue) == MAX_QUEUED
    for _ in range(2 * MAX_QUEUED):  # the user works through what is left, and it stays bounded
        session.step()
        assert len(session._queue) <= MAX_QUEUED
    assert len(session._queue) < MAX_QUEUED
    # Each hear queued at least the look at the robot and back (4 ticks): all but MAX_QUEUED were dropped.
    assert session.dropped >= 4 * 10_000 - MAX_QUEUED

"""The message contracts: every type round-trips through the one codec, and bad input fails naming the field."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from shared.messages import (
    MESSAGE_TYPES,
    Action,
    ActionEvent,
    ActionScript,
    AnyMessage,
    Attachment,
    Cancel,
    Capabilities,
    Coverage,
    Decomposition,
    Error,
    Event,
    Face,
    Intent,
    IntentCoverage,
    MessageError,
    Models,
    Origin,
    Outcome,
    Percept,
    ReactiveAction,
    ReactiveEvent,
    ScriptEvent,
    ServiceInfo,
    StateUpdate,
    Step,
    Trace,
    decode,
    encode,
    intent_id_of,
)

ORIGIN = Origin("planner", "main")
INTENT = Intent(origin=ORIGIN, intent="instruct", robots=("misty",), priority=5, conditions={"level": 3})
SCRIPT = ActionScript(
    origin=ORIGIN,
    intent_id=INTENT.id,
    robot="misty",
    intent="instruct",
    description="instruct at level 3",
    actionList=(Action("SayText", ("Put the square on the left",)), Action("Pause", (500,))),
    trace=Trace(
        root=(2,),
        tasks=(
            Decomposition(
                id=2, task="instruct", args=(), method="m-instruct-3", children=(0, 1), facts=("(level l3)",)
            ),
        ),
        steps=(
            Step(id=0, name="say-text"),
            Step(id=1, name="pause", args=("ms500",)),
        ),
    ),
)
SAMPLES = [
    StateUpdate(
        origin=ORIGIN,
        source="tangram",
        facts={"level": 3, "next-move": ["slide square left"]},
        cleared=("gaze",),
    ),
    INTENT,
    SCRIPT,
    ActionEvent(
        origin=ORIGIN,
        intent_id=INTENT.id,
        script_id=SCRIPT.id,
        robot="misty",
        index=0,
        action="SayText",
        status="started",
    ),
    ActionEvent(
        origin=ORIGIN,
        intent_id=INTENT.id,
        script_id=SCRIPT.id,
        robot="nao",
        index=1,
        action="PointAt",
        status="failed",
        error="arm blocked",
    ),
    ActionEvent(
        origin=ORIGIN,
        intent_id=INTENT.id,
        script_id=SCRIPT.id,
        robot="nao",
        index=2,
        action="SetEyes",
        status="skipped",
        reason="unsupported",
    ),
    ActionEvent(
        origin=ORIGIN,
        intent_id=INTENT.id,
        script_id=SCRIPT.id,
        robot="misty",
        index=3,
        action="PointAt",
        status="substituted",
        reason="no arms that point",
        substitute=(Action("LookInDirection", ("left",)),),
    ),
    ScriptEvent(
        origin=ORIGIN,
        intent_id=INTENT.id,
        script_id=SCRIPT.id,
        robot="misty",
        status="preempted",
        by="other-script",
    ),
    ScriptEvent(
        origin=ORIGIN,
        intent_id=INTENT.id,
        script_id=SCRIPT.id,
        robot="misty",
        status="failed",
        error="robot offline",
    ),
    Cancel(origin=ORIGIN, robot="misty", script_id=SCRIPT.id, reason="wizard"),
    Capabilities(
        origin=ORIGIN, robot="misty", actions=("SayText", "Pause"), substitutes={"PointAt": "LookInDirection"}
    ),
    Outcome(
        origin=ORIGIN, intent_id=INTENT.id, intent="instruct", status="planned", scripts={"misty": SCRIPT.id}
    ),
    Outcome(
        origin=ORIGIN, intent_id=INTENT.id, intent="instruct", status="no-behaviour", unmet=("(level l3)",)
    ),
    Outcome(
        origin=ORIGIN,
        intent_id=INTENT.id,
        intent="instruct",
        status="rejected",
        reason="unknown robot pepper",
    ),
    Models(origin=ORIGIN, files=("hddl/social.hddl",), intents=("instruct", "greet")),
    ServiceInfo(
        origin=ORIGIN,
        service="planner",
        instance="main",
        version="0.1.0",
        zenoh="1.10.2",
        python="3.11.7",
        pid=42,
        host="lab",
        started=datetime(2024, 3, 11, 10, 15, tzinfo=UTC),
    ),
    Coverage(
        origin=ORIGIN,
        intents=(
            IntentCoverage("greet", "greet", ("greet-warmly",), 48, 120, 0),
            IntentCoverage("instruct", "instruct", ("m1", "m2"), 4, 3, 1, ({"level": 1},)),
        ),
        states=52,
        behaviours=123,
        seconds=0.5,
    ),
    Percept(
        origin=ORIGIN, source="tangram", speaking=False, looking="lowerLeft", face=Face(yaw=4.5, pitch=-2)
    ),
    ReactiveAction(
        origin=ORIGIN,
        robot="misty",
        rule="follow-gaze",
        behaviour="gaze-following",
        actionList=(Action("LookInDirection", ("lowerLeft",)),),
        when_busy="hold",
        hold_ms=1500,
        priority=30,
        trigger="p1",
    ),
    ReactiveEvent(
        origin=ORIGIN,
        robot="misty",
        action_id="a1",
        rule="follow-gaze",
        behaviour="gaze-following",
        status="dropped",
        parts=("head",),
        reason="part busy: head (s1) used by a script",
        trigger="p1",
    ),
    Error(origin=ORIGIN, error="malformed", message="bad Intent at $.priority", key="sar/lab/intent"),
]


def wire(msg: msgspec.Struct, **changes: object) -> bytes:
    """The JSON of ``msg`` with some fields changed (None removes one)."""
    data = json.loads(encode(msg))
    for name, value in changes.items():
        if value is None:
            del data[name]
        else:
            data[name] = value
    return json.dumps(data).encode()


def error_of(data: bytes, kind: object) -> MessageError:
    with pytest.raises(MessageError) as caught:
        decode(data, kind)  # type: ignore[arg-type]
    return caught.value


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: f"{type(m).__name__}")
def test_every_message_round_trips_as_itself_and_as_any_message(msg: msgspec.Struct) -> None:
    data = encode(msg)
    assert decode(data, type(msg)) == msg
    assert decode(data, AnyMessage) == msg
    assert json.loads(data)["type"] == type(msg).__name__


def test_every_message_type_has_a_sample() -> None:
    assert {type(m) for m in SAMPLES} == set(MESSAGE_TYPES)


def test_a_script_is_in_the_papers_format_with_ids_and_trace() -> None:
    data = json.loads(encode(SCRIPT))
    assert data["intent"] == "instruct"
    assert data["description"] == "instruct at level 3"
    assert data["actionList"] == [
        {"name": "SayText", "args": ["Put the square on the left"]},
        {"name": "Pause", "args": [500]},
    ]
    assert {"id", "origin", "time", "intent_id", "robot", "trace"} <= set(data)
    assert data["origin"] == {"service": "planner", "instance": "main"}
    assert data["time"].endswith("Z")


def test_the_intent_id_flows_into_scripts_and_events() -> None:
    assert intent_id_of(INTENT) == INTENT.id
    assert all(
        intent_id_of(m) == INTENT.id
        for m in SAMPLES
        if not isinstance(
            m,
            StateUpdate
            | Intent
            | Cancel
            | Capabilities
            | Error
            | Models
            | ServiceInfo
            | Coverage
            | Percept
            | ReactiveAction
            | ReactiveEvent,
        )
    )
    assert intent_id_of(SAMPLES[0]) is None


def test_events_decode_from_one_key_by_their_tag() -> None:
    events = [m for m in SAMPLES if isinstance(m, ActionEvent | ScriptEvent)]
    assert [decode(encode(e), Event) for e in events] == events


def test_fresh_messages_get_distinct_ids_and_utc_times() -> None:
    a, b = Intent(origin=ORIGIN, intent="inform"), Intent(origin=ORIGIN, intent="inform")
    assert a.id != b.id
    assert a.time.tzinfo is not None and abs((datetime.now(UTC) - a.time).total_seconds()) < 5


# Robot text without control or bidi characters (shared/input_limits.py refuses those).
robot_text = st.text(st.characters(blacklist_categories=("Cc", "Cf", "Cs")), max_size=40)
args = st.lists(st.one_of(robot_text, st.integers(min_value=-(2**63), max_value=2**63 - 1)), max_size=5)


@given(
    actions=st.lists(st.tuples(st.sampled_from(["SayText", "Pause", "PointAt"]), args), max_size=6),
    description=st.text(max_size=80),
    priority=st.integers(0, 100),
)
def test_any_script_round_trips(
    actions: list[tuple[str, list[str | int]]], description: str, priority: int
) -> None:
    script = ActionScript(
        origin=ORIGIN,
        intent_id="i-1",
        robot="nao",
        priority=priority,
        intent="confirm",
        description=description,
        actionList=tuple(Action(name, tuple(a)) for name, a in actions),
    )
    assert decode(encode(script), ActionScript) == script


def test_the_attachment_round_trips() -> None:
    meta = Attachment(
        "00-" + "a" * 32 + "-" + "b" * 16 + "-01", "m1", "planner/main", 1_700_000_000_000_000_000
    )
    assert decode(encode(meta), Attachment) == meta


# ---- strict decoding -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("data", "path", "reason"),
    [
        (wire(INTENT, priority="high"), "$.priority", "Expected `int`, got `str`"),
        (wire(INTENT, priority=101), "$.priority", "<= 100"),
        (wire(INTENT, id=None), "$.id", "missing required field"),
        (wire(INTENT, origin=None), "$.origin", "missing required field"),
        (wire(INTENT, time=None), "$.time", "missing required field"),
        (wire(INTENT, time="2024-01-01T00:00:00"), "$.time", "timezone"),
        (wire(INTENT, urgency=3), "$.urgency", "unknown field"),
        (wire(INTENT, robots=["misty/arm"]), "$.robots[0]", "regex"),
        (wire(INTENT, origin={"service": "planner"}), "$.origin.instance", "missing required field"),
        (wire(INTENT, conditions={"Level": 3}), "$.conditions (a key)", "regex"),
        (wire(INTENT, conditions={"level": 2.5}), "$.conditions[...]", "got `float`"),
        (b'{"type": "Intent", "id": ', "$", "not JSON"),
        (b"[1, 2]", "$", "Expected `object`, got `array`"),
    ],
)
def test_a_bad_intent_names_the_field_and_the_problem(data: bytes, path: str, reason: str) -> None:
    err = error_of(data, Intent)
    assert err.path == path
    assert reason in err.reason
    assert str(err).startswith(f"bad Intent at {path}: ")


def test_a_bad_script_argument_is_found_deep_in_the_action_list() -> None:
    actions = [{"name": "SayText", "args": ["hi"]}, {"name": "Pause", "args": [500, 1.5]}]
    err = error_of(wire(SCRIPT, actionList=actions), ActionScript)
    assert (err.path, err.reason) == ("$.actionList[1].args[1]", "Expected `int | str`, got `float`")
    err = error_of(wire(SCRIPT, actionList=[{"name": "Pause", "args": [True]}]), ActionScript)
    assert err.path == "$.actionList[0].args[0]" and "bool" in err.reason
    err = error_of(wire(SCRIPT, actionList=[{"name": "Pause", "args": [], "speed": 2}]), ActionScript)
    assert err.path == "$.actionList[0].speed"


def test_a_message_of_another_type_is_refused_by_its_tag() -> None:
    err = error_of(encode(SAMPLES[-1]), Intent)
    assert err.path == "$.type" and "Error" in err.reason
    err = error_of(wire(INTENT, type="Wish"), AnyMessage)
    assert err.path == "$.type"
    assert err.expected.startswith("StateUpdate | Intent | ActionScript")


@pytest.mark.parametrize(
    ("msg", "changes", "problem"),
    [
        (SAMPLES[3], {"status": "failed"}, "`error` is given exactly when status is failed"),
        (SAMPLES[3], {"error": "oops"}, "`error` is given exactly when status is failed"),
        (SAMPLES[3], {"status": "skipped"}, "needs a `reason`"),
        (SAMPLES[3], {"status": "substituted"}, "`substitute` is given exactly when status is substituted"),
        (SAMPLES[7], {"status": "failed"}, "`error` is given exactly when status is failed"),
        (SAMPLES[11], {"scripts": {}}, "`scripts` are given exactly when planned"),
        (SAMPLES[12], {"unmet": []}, "needs the `unmet` conditions"),
        (SAMPLES[13], {"reason": ""}, "needs a `reason`"),
        (SAMPLES[0], {"cleared": ["level"]}, "both name level"),
    ],
)
def test_broken_invariants_are_refused(msg: msgspec.Struct, changes: dict[str, object], problem: str) -> None:
    err = error_of(wire(msg, **changes), type(msg))
    assert problem in err.reason


def test_building_a_message_that_breaks_an_invariant_fails_at_once() -> None:
    with pytest.raises(ValueError, match="reason"):
        Outcome(origin=ORIGIN, intent_id="i", intent="instruct", status="rejected")

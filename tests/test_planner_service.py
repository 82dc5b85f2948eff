"""The planner service: its merged state and model loading as pure pieces, then the real process over a
real Zenoh router on a free loopback port (``shared.testing``), talked to from this process.

Two planner processes share one router: ``planner`` (the default models, namespace ``t-planner``) and
``reloading`` (copies of the models in a temporary folder, namespace ``t-reload``) for the reload tests.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from datetime import UTC, datetime, timedelta
from pathlib import Path

import msgspec
import pytest
import zenoh

from benchmarks.overload import wait_addressed
from services.planner import behaviour
from services.planner.service import ModelError, load_planner, within
from services.planner.state_store import StateStore
from services.simrobot.__main__ import StandIn
from shared.bus import Bus, Received
from shared.config import BusConfig
from shared.keys import Keys, Route
from shared.messages import ActionScript, Capabilities, Error, Intent, Models, Origin, Outcome, StateUpdate
from shared.ontology import load as load_ontology
from shared.robot_bridge import RobotBridge
from shared.testing import (
    WAIT_TIMEOUT,
    ServiceProcess,
    run_service,
    start_router,
    wait_subscribed,
    wait_until,
)

ORIGIN = Origin("test", "main")
LEVEL3 = {"level": 3, "task-state": "error", "next-move": "yellow-square slide up"}


def as_json(value: object) -> object:
    return json.loads(msgspec.json.encode(value))


def update(
    source: str, facts: dict | None = None, cleared: tuple[str, ...] = (), **kw: object
) -> StateUpdate:
    return StateUpdate(origin=ORIGIN, source=source, facts=facts or {}, cleared=cleared, **kw)


# ---- keys ------------------------------------------------------------------------------------------
def test_the_planner_keys() -> None:
    keys = Keys("lab")
    assert keys.reload() == "sar/lab/planner/reload"
    assert keys.error("planner") == "sar/lab/error/planner"
    assert keys.error("*") == "sar/lab/error/*"
    assert keys.parse(keys.reload()) == Route("lab", "reload")
    assert keys.parse(keys.error("planner")) == Route("lab", "error", service="planner")


# ---- the merged state ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ontology():
    return load_ontology()


def test_the_last_writer_of_each_descriptor_wins_and_is_kept(ontology) -> None:
    store = StateStore(ontology)
    t0 = datetime(2024, 3, 11, tzinfo=UTC)
    assert store.apply(update("tutor", {"level": 2, "rapport": "low"}, time=t0)) == []
    assert store.apply(update("gaze", {"gaze": "robot", "rapport": "high"}, time=t0 + timedelta(1))) == []
    assert store.values == {"level": 2, "rapport": "high", "gaze": "robot"}
    assert {d: h.source for d, h in store.held.items()} == {
        "level": "tutor",
        "rapport": "gaze",
        "gaze": "gaze",
    }
    assert list(store.by_source()) == ["gaze", "tutor"]
    assert store.held["level"].time == t0


def test_cleared_removes_whoever_set_it(ontology) -> None:
    store = StateStore(ontology)
    store.apply(update("tutor", {"level": 2, "affect": "negative"}))
    before = store.values
    store.apply(update("camera", cleared=("affect",)))
    assert store.values == {"level": 2}
    assert before == {"level": 2, "affect": "negative"}  # a snapshot stays as it was


def test_a_value_outside_the_ontology_is_refused_alone(ontology) -> None:
    store = StateStore(ontology)
    store.apply(update("tutor", {"level": 2}))
    refused = store.apply(
        update("tutor", {"level": 7, "rapport": "low", "next-move": "yellow-square spin up"})
    )
    assert [(r.descriptor, r.value) for r in refused] == [
        ("level", 7),
        ("next-move", "yellow-square spin up"),
    ]
    assert "'level' cannot be 7" in str(refused[0])
    assert "'spin' takes a rotation" in str(refused[1])
    assert store.values == {"level": 2, "rapport": "low"}  # the rest applied, the old level kept
    refused = store.apply(update("tutor", {"mood": "sunny"}, cleared=("colour",)))
    assert [r.descriptor for r in refused] == ["mood", "colour"]
    assert "unknown state descriptor 'mood'" in str(refused[0])


def test_facts_are_checked_alone_even_without_a_level(ontology) -> None:
    store = StateStore(ontology)
    assert store.checker.refused({"rapport": "low", "next-move": ["yellow-square slide up"]}) == []
    assert store.checker.refused({"level": "3"}) == []  # the ontology's spellings: 3, "3" and l3


# ---- models and traces -----------------------------------------------------------------------------
def test_a_bad_model_names_file_line_and_column(tmp_path: Path) -> None:
    bad = tmp_path / "bad.hddl"
    bad.write_text("(define (domain broken)\n  (:task t :parameters (?x - nowhere)))\n")
    with pytest.raises(ModelError) as caught:
        load_planner([bad])
    assert caught.value.problems and all(str(bad) in p for p in caught.value.problems)
    with pytest.raises(ModelError, match="cannot read file"):
        load_planner([tmp_path / "missing.hddl"])


def test_reload_requests_stay_inside_the_model_folder(tmp_path: Path) -> None:
    assert within(tmp_path, ["a.hddl"]) == ((tmp_path / "a.hddl").resolve(),)
    with pytest.raises(ModelError, match="outside the model folder"):
        within(tmp_path, ["../etc/passwd"])
    with pytest.raises(ModelError, match="outside the model folder"):
        within(tmp_path, ["/etc/passwd"])


# ---- the service over Zenoh ------------------------------------------------------------------------
class Client:
    """This process's side: a bus that gathers outcomes, scripts and the planner's errors."""

    def __init__(self, config: BusConfig) -> None:
        self.config = config
        self.bus = Bus("test", config)
        self.outcomes: list[Outcome] = []
        self.scripts: list[tuple[ActionScript, int]] = []  # with the time it arrived (ns)
        self.errors: list[Error] = []
        keys = self.bus.keys
        self.bus.subscribe(keys.outcome(), Outcome, lambda m, _: self.outcomes.append(m))
        self.bus.subscribe(keys.script("*"), ActionScript, self._script)
        self.bus.subscribe(keys.error("planner"), Error, lambda m, _: self.errors.append(m))
        wait_subscribed(self.bus)
        self._raw = zenoh.open(config.to_zenoh())  # to put bytes no Bus would send

    def _script(self, script: ActionScript, _: Received) -> None:
        self.scripts.append((script, time.time_ns()))

    def intent(self, intent: str = "instruct", **kw: object) -> Intent:
        msg = Intent(origin=ORIGIN, intent=intent, **kw)
        self.bus.publish(self.bus.keys.intent(), msg)
        return msg

    def state(self, msg: StateUpdate) -> None:
        self.bus.publish(self.bus.keys.state(msg.source), msg)

    def put_raw(self, key: str, payload: bytes) -> None:
        self._raw.put(key, payload)

    def outcome_of(self, intent_id: str, timeout: float = 3.0) -> Outcome:
        assert wait_until(lambda: any(o.intent_id == intent_id for o in self.outcomes), timeout)
        return next(o for o in self.outcomes if o.intent_id == intent_id)

    def scripts_of(self, intent_id: str) -> list[ActionScript]:
        return [s for s, _ in self.scripts if s.intent_id == intent_id]

    def query_state(self) -> list[StateUpdate | Error]:
        return self.bus.query(self.bus.keys.state_query(), None, StateUpdate, timeout=WAIT_TIMEOUT)

    def wait_state(self, check: Callable[[dict], bool]) -> None:
        """Wait until the planner's state passes ``check``: state and intents are not ordered on the bus."""
        merged = lambda: {k: v for u in self.query_state() for k, v in u.facts.items()}  # noqa: E731
        assert wait_until(lambda: check(merged())), merged()

    def plan(self, intent: Intent) -> list[Outcome | ActionScript | Error]:
        return self.bus.query(self.bus.keys.plan(), intent, Outcome | ActionScript, timeout=WAIT_TIMEOUT)

    def reload(self, *files: str) -> Models | Error:
        # A reload compiles the models: seconds on a busy machine. The query ends when the planner has
        # answered, so a long timeout costs nothing when all is well.
        request = Models(origin=ORIGIN, files=files)
        [reply] = self.bus.query(self.bus.keys.reload(), request, Models | Error, timeout=WAIT_TIMEOUT)
        return reply

    def close(self) -> None:
        self._raw.close()
        self.bus.close()


@pytest.fixture(scope="module")
def router() -> Iterator:
    with start_router() as r:
        yield r


def _serve(
    router, namespace: str, *args: str, stop: signal.Signals = signal.SIGTERM
) -> Iterator[tuple[ServiceProcess, Client]]:
    config = router.client_config(namespace, instance=f"{namespace}-planner")
    client = Client(router.client_config(namespace, instance=f"{namespace}-test"))
    try:
        with run_service("services.planner", *args, config=config, ready="planner") as planner:
            yield planner, client
            seen = {True: threading.Event(), False: threading.Event()}
            client.bus.watch(lambda p: seen[p.alive].set(), "planner")
            assert seen[True].wait(2)
            planner.process.send_signal(stop)
            assert planner.process.wait(5) == 0, planner.output()  # a clean stop on SIGTERM and SIGINT
            assert seen[False].wait(2)  # its liveliness token went at once, not after Zenoh's lease
            assert f'"signal": "{stop.name}"' in planner.output()
    finally:
        client.close()


class CountingBridge(RobotBridge):
    """The shared bridge, counting the capabilities queries it answers."""

    asked = 0

    def capabilities(self) -> Capabilities:
        self.asked += 1
        return super().capabilities()


class StandInRobot:
    """A robot on the bus as a bridge is (capabilities queryable, then liveliness): the stand-in's."""

    def __init__(self, config: BusConfig, name: str) -> None:
        self.bus = Bus("simrobot", replace(config, instance=name))
        self.bridge = CountingBridge(self.bus, "simrobot", name, StandIn())
        self.bridge.start()
        self.bus.announce()

    def close(self) -> None:
        self.bridge.close()
        self.bus.close()  # its liveliness token goes at once


def addressed(client: Client) -> set[str]:
    """The robots the planner sends an intent that names none to, now."""
    return {
        m.robot for m in client.plan(Intent(origin=ORIGIN, intent="confirm")) if isinstance(m, ActionScript)
    }


@pytest.fixture(scope="module")
def served(router) -> Iterator[tuple[ServiceProcess, Client, list[StandInRobot]]]:
    robots = [StandInRobot(router.client_config("t-planner"), name) for name in ("misty", "nao")]
    try:
        served = _serve(router, "t-planner")
        planner, client = next(served)
        client.state(update("tangram", LEVEL3))
        assert wait_until(lambda: addressed(client) == {"misty", "nao"}, timeout=5)
        yield planner, client, robots
        next(served, None)
    finally:
        for robot in robots:
            robot.close()


@pytest.fixture
def client(served) -> Client:
    return served[1]


def test_a_state_update_then_an_intent_gives_the_script_the_planner_answers_directly(client: Client) -> None:
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("next-move") == LEVEL3["next-move"])
    sent = client.intent("instruct", priority=7)
    outcome = client.outcome_of(sent.id)
    assert outcome.status == "planned" and set(outcome.scripts) == {"misty", "nao"}  # the robots alive
    assert wait_until(lambda: len(client.scripts_of(sent.id)) == 2)
    scripts = {s.robot: s for s in client.scripts_of(sent.id)}
    assert {r: s.id for r, s in scripts.items()} == outcome.scripts
    assert all(s.intent == "instruct" and s.priority == 7 for s in scripts.values())

    answer = client.plan(Intent(origin=ORIGIN, intent="instruct", robots=("misty",)))
    direct_outcome, direct = answer
    assert isinstance(direct_outcome, Outcome) and direct_outcome.status == "planned"
    assert isinstance(direct, ActionScript) and direct.robot == "misty"
    assert scripts["misty"].actionList == scripts["nao"].actionList == direct.actionList
    planned = behaviour.default_planner().plan("instruct", LEVEL3)
    # the trace on the bus is the planner's own (the one `sar behave --json` prints), decoded strictly
    assert scripts["misty"].trace == direct.trace == planned.trace and direct.trace.tasks
    assert as_json(direct.actionList) == planned.paper()["actionList"]
    assert not client.scripts_of(direct_outcome.intent_id)  # a direct plan reaches no robot


def test_an_intent_naming_no_robot_goes_to_the_robots_alive_as_they_come_and_go(
    router, client: Client
) -> None:
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    pepper = StandInRobot(router.client_config("t-planner"), "pepper")
    try:
        assert wait_until(lambda: addressed(client) == {"misty", "nao", "pepper"}, timeout=5)
        sent = client.intent("confirm")
        assert set(client.outcome_of(sent.id).scripts) == {"misty", "nao", "pepper"}
    finally:
        pepper.close()
    assert wait_until(lambda: addressed(client) == {"misty", "nao"}, timeout=5)
    sent = client.intent("confirm")
    assert set(client.outcome_of(sent.id).scripts) == {"misty", "nao"}


def test_intents_ask_no_robot_anything(served, client: Client) -> None:
    """The robots alive are kept from liveliness events, not asked per intent."""
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    robots = served[2]
    asked = [r.bridge.asked for r in robots]
    assert all(asked)  # each was asked once it came
    sent = [client.intent("confirm") for _ in range(5)]
    assert all(set(client.outcome_of(i.id).scripts) == {"misty", "nao"} for i in sent)
    assert [r.bridge.asked for r in robots] == asked


def test_an_intent_goes_to_the_robots_it_names_with_its_conditions_over_the_state(client: Client) -> None:
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    sent = client.intent("confirm", robots=("nao",), conditions={"level": 1})
    assert client.outcome_of(sent.id).status == "planned"
    assert wait_until(lambda: client.scripts_of(sent.id))
    [script] = client.scripts_of(sent.id)
    expected = behaviour.default_planner().plan("confirm", {**LEVEL3, "level": 1}).paper()["actionList"]
    assert script.robot == "nao" and as_json(script.actionList) == expected


def test_every_intent_gets_exactly_one_outcome(client: Client) -> None:
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    sent = {
        "planned": client.intent("greet"),
        "needs": client.intent("follow-script"),  # no script step in the state
        "unknown": client.intent("instrut"),
        "bad-condition": client.intent("instruct", conditions={"level": 9}),
        "unknown-condition": client.intent("instruct", conditions={"mood": "sunny"}),
    }
    outcomes = {name: client.outcome_of(msg.id) for name, msg in sent.items()}
    assert outcomes["planned"].status == "planned"
    assert outcomes["needs"].status == "no-behaviour"
    assert outcomes["needs"].unmet == ("'follow-script' needs 'script-step' (1, 2, 3, 4, 5, 6)",)
    assert outcomes["unknown"].status == "rejected" and "did you mean instruct" in outcomes["unknown"].reason
    assert outcomes["bad-condition"].status == "rejected"
    assert (
        "level = 9" in outcomes["bad-condition"].reason
        and "allowed: 1, 2, 3, 4" in outcomes["bad-condition"].reason
    )
    assert "unknown state descriptor 'mood'" in outcomes["unknown-condition"].reason
    last = client.outcome_of(client.intent("greet").id)  # one worker plans intents in turn: a second
    assert last.status == "planned"  # outcome for those before would have come before this one
    ids = [o.intent_id for o in client.outcomes]
    assert all(ids.count(msg.id) == 1 for msg in sent.values())
    assert not any(client.scripts_of(sent[name].id) for name in sent if name != "planned")


class _WrongIntent(msgspec.Struct, tag="Intent", tag_field="type"):
    """An intent with a priority out of range: encodes, but no planner decodes it."""

    id: str
    origin: Origin
    time: datetime
    intent: str
    priority: int


def test_malformed_intents_are_rejected_or_reported_and_serving_goes_on(client: Client) -> None:
    keys = client.bus.keys
    wrong = _WrongIntent("wrong-1", ORIGIN, datetime.now(UTC), "instruct", 500)
    client.bus.publish(keys.intent(), wrong)
    outcome = client.outcome_of("wrong-1")
    assert outcome.status == "rejected" and outcome.intent == "instruct"
    assert "bad Intent on sar/t-planner/intent at $.priority" in outcome.reason
    before = len(client.errors)
    client.put_raw(keys.intent(), b"{not json")
    assert wait_until(lambda: len(client.errors) > before)
    error = client.errors[-1]
    assert error.error == "malformed" and error.key == keys.intent() and "not JSON" in error.message
    assert "bad Intent" in error.message
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    assert client.outcome_of(client.intent("greet").id).status == "planned"  # still serving


def test_malformed_or_refused_state_is_reported_naming_source_descriptor_and_value(client: Client) -> None:
    keys = client.bus.keys
    before = len(client.errors)
    client.put_raw(keys.state("camera"), b'{"type": "StateUpdate", "id": "s-1", "source": "camera"}')
    assert wait_until(lambda: len(client.errors) > before)
    error = client.errors[-1]
    assert (error.error, error.about) == ("malformed", "s-1")
    assert "state from camera" in error.message and "$.origin" in error.message
    client.state(update("tutor", {"level": 2}))
    client.wait_state(lambda s: s.get("level") == 2)
    bad = update("tutor", {"level": 7, "affect": "negative"})
    client.state(bad)
    assert wait_until(lambda: any(e.about == bad.id for e in client.errors))
    error = next(e for e in client.errors if e.about == bad.id)
    assert error.error == "bad-state" and "state from tutor" in error.message
    assert "level = 7" in error.message and "'level' cannot be 7" in error.message
    client.wait_state(lambda s: s.get("affect") == "negative")  # the rest of the update applied
    assert {k: v for u in client.query_state() for k, v in u.facts.items()}[
        "level"
    ] == 2  # the old level kept
    assert client.outcome_of(client.intent("greet").id).status == "planned"  # still serving


def test_the_state_query_returns_the_merged_state_with_sources(client: Client) -> None:
    client.state(update("tutor", {"level": 4, "rapport": "low"}))
    client.state(update("gaze-tracker", {"gaze": "away", "rapport": "high"}))
    client.wait_state(lambda s: s.get("gaze") == "away" and s.get("rapport") == "high")
    client.state(update("gaze-tracker", cleared=("gaze",)))
    client.wait_state(lambda s: "gaze" not in s)
    by_source = {u.source: u.facts for u in client.query_state() if isinstance(u, StateUpdate)}
    assert by_source["gaze-tracker"] == {"rapport": "high"}
    assert by_source["tutor"]["level"] == 4 and "rapport" not in by_source["tutor"]


def test_logs_are_json_bound_to_the_intent(served) -> None:
    planner, client, _ = served
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    sent = client.intent("persist")
    client.outcome_of(sent.id)

    def line() -> dict | None:
        for text in planner.output().splitlines():
            if text.startswith("{") and sent.id in text:
                return json.loads(text)
        return None

    assert wait_until(line)
    entry = line()
    assert entry["event"] == "intent planned" and entry["intent_id"] == entry["message_id"] == sent.id
    assert entry["service"] == "planner" and entry["traceparent"] and "plan_us" in entry


def test_a_burst_of_intents_is_planned_fast_with_none_lost(served) -> None:
    planner, client, _ = served
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    sent: dict[str, int] = {}
    for _ in range(400):  # 200 intents/s for 2 s
        msg = Intent(origin=ORIGIN, intent="instruct", robots=("misty",))
        sent[msg.id] = time.time_ns()
        client.bus.publish(client.bus.keys.intent(), msg)
        time.sleep(0.005)
    assert wait_until(lambda: len({o.intent_id for o in client.outcomes} & set(sent)) == len(sent), 5)
    assert wait_until(lambda: len({s.intent_id for s, _ in client.scripts} & set(sent)) == len(sent))
    arrived = {s.intent_id: at for s, at in client.scripts if s.intent_id in sent}
    assert len(arrived) == len(sent)
    latency = sorted((arrived[i] - sent[i]) / 1e6 for i in sent)
    p50, p99 = statistics.median(latency), latency[int(len(latency) * 0.99)]
    inside = [json.loads(t)["plan_us"] for t in planner.output().splitlines() if '"intent planned"' in t]
    print(
        f"intent → script: p50 {p50:.2f} ms, p99 {p99:.2f} ms; in the planner p50 {statistics.median(inside)} µs"
    )
    # Keeping up, as a ratio rather than milliseconds a busy machine may miss (benchmarks/e2e.py holds the
    # latency bounds): the last script comes within half the burst's length after the last intent.
    burst = max(sent.values()) - min(sent.values())
    assert max(arrived.values()) - max(sent.values()) < burst / 2


# ---- reload ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def models(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("models")
    for path in behaviour.MODELS:
        shutil.copy(path, folder / path.name)
    return folder


@pytest.fixture(scope="module")
def reloading(router, models: Path) -> Iterator[tuple[ServiceProcess, Client]]:
    files = [str(models / p.name) for p in behaviour.MODELS]
    misty = StandInRobot(router.client_config("t-reload"), "misty")  # scripts go to live robots only
    try:
        served = _serve(router, "t-reload", "--models", *files, "--robots", "misty", stop=signal.SIGINT)
        planner, client = next(served)
        wait_addressed(client.bus)
        yield planner, client
        next(served, None)
    finally:
        misty.close()


def test_a_bad_model_is_refused_and_the_old_one_stays(reloading, models: Path) -> None:
    _, client = reloading
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    (models / "broken.hddl").write_text("(define (domain broken)\n  (:types a - ))\n")
    reply = client.reload("social.hddl", "broken.hddl")
    assert isinstance(reply, Error) and reply.error == "bad-model"
    assert reply.message.startswith("broken.hddl:2:")  # relative to the model folder: no host path
    assert wait_until(lambda: any(e.error == "bad-model" for e in client.errors))  # published too
    outside = client.reload("../../etc/passwd")
    assert isinstance(outside, Error) and "outside the model folder" in outside.message
    assert client.outcome_of(client.intent("instruct").id).status == "planned"  # the old model serves


def test_a_good_model_is_switched_to(reloading, models: Path) -> None:
    _, client = reloading
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    reply = client.reload("social.hddl")  # the social library alone: no Do Turn for instruct
    assert isinstance(reply, Models) and reply.files == ("social.hddl",)
    assert "instruct" in reply.intents
    outcome = client.outcome_of(client.intent("instruct").id)
    assert outcome.status == "no-behaviour" and outcome.unmet == ("do-instruct: no method in the model",)
    tangram = models / "tangram.hddl"
    tangram.write_text(tangram.read_text().replace("instruct-l3-nearly-in-spot", "instruct-l3-edited"))
    reply = client.reload("social.hddl", "tangram.hddl")
    assert isinstance(reply, Models), reply
    answer = client.plan(Intent(origin=ORIGIN, intent="instruct"))
    assert isinstance(answer[1], ActionScript) and answer[1].description == "instruct by instruct-l3-edited"
    assert [s.robot for s in answer[1:]] == ["misty"]  # its default robots, from the command line


def test_intents_are_planned_while_a_reload_compiles(reloading) -> None:
    _, client = reloading
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    done = threading.Event()
    threading.Thread(target=lambda: (client.reload(), done.set()), daemon=True).start()
    sent = [client.intent("greet") for _ in range(20)]
    assert all(client.outcome_of(m.id).status == "planned" for m in sent)
    assert done.wait(5)


def test_a_reload_forgets_the_behaviours_the_old_models_made(reloading, models: Path) -> None:
    """The planner remembers the behaviours it made (``MEMO_SIZE``): a reload of the same files, edited,
    must plan anew, not hand back what the old models gave."""
    _, client = reloading
    client.state(update("tangram", LEVEL3))
    client.wait_state(lambda s: s.get("level") == 3)
    assert isinstance(client.reload("social.hddl", "tangram.hddl"), Models)

    def described() -> str:
        sent = client.intent("instruct")
        assert client.outcome_of(sent.id).status == "planned"
        # the script comes on its own key: it may reach this subscriber after the outcome does
        assert wait_until(lambda: client.scripts_of(sent.id)), client.outcomes
        [script] = client.scripts_of(sent.id)
        return script.description

    before = described()
    assert described() == before  # the same state again: the remembered behaviour
    method = before.removeprefix("instruct by ")
    tangram = models / "tangram.hddl"
    edited = re.sub(rf"(?<![\w-]){re.escape(method)}(?![\w-])", f"{method}-reloaded", tangram.read_text())
    assert edited != tangram.read_text()
    tangram.write_text(edited)
    assert isinstance(client.reload("social.hddl", "tangram.hddl"), Models)
    assert described() == f"instruct by {method}-reloaded"

"""The key layout, the bus config and the bus itself, over a real Zenoh router on a free loopback port.

Cross-process tests share one router subprocess and one echo service subprocess (``shared.testing``):
this process publishes and queries, the echo answers.
"""

from __future__ import annotations

import ctypes
import io
import json
import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
import structlog
import zenoh

from shared import logs
from shared.bus import Bus, BusError, Presence, Received, open_router
from shared.config import BusConfig, ConfigError
from shared.keys import ANY, KeyExprError, Keys, Route
from shared.messages import ActionScript, Error, Intent, MessageError, Outcome
from shared.testing import RouterProcess, run_service, start_router, wait_subscribed, wait_until

NS = "t-bus"
KEYS = Keys("lab")


# ---- keys ------------------------------------------------------------------------------------------
def test_the_key_layout() -> None:
    assert [
        KEYS.state("tangram"),
        KEYS.intent(),
        KEYS.script("misty"),
        KEYS.event("misty"),
        KEYS.cancel("misty"),
        KEYS.outcome(),
        KEYS.plan(),
        KEYS.state_query(),
        KEYS.capabilities("nao"),
        KEYS.alive("planner", "main"),
        KEYS.everything(),
    ] == [
        "sar/lab/state/tangram",
        "sar/lab/intent",
        "sar/lab/robot/misty/script",
        "sar/lab/robot/misty/event",
        "sar/lab/robot/misty/cancel",
        "sar/lab/outcome",
        "sar/lab/planner/plan",
        "sar/lab/state",
        "sar/lab/robot/nao/capabilities",
        "sar/lab/alive/planner/main",
        "sar/lab/**",
    ]
    assert KEYS.event(ANY) == "sar/lab/robot/*/event"
    assert KEYS.alive(ANY, ANY) == "sar/lab/alive/*/*"


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("", "is empty"),
        ("@admin", "admin-space"),
        ("mis*ty", "wildcard"),
        ("$*", "wildcard"),
        ("a/b", "chunk separator"),
        ("my robot", "letters, digits"),
        ("-misty", "starting with a letter"),
        ("x" * 65, "1-64"),
        ("misty?", "letters, digits"),
    ],
)
def test_bad_names_are_refused_with_the_reason(name: str, problem: str) -> None:
    with pytest.raises(KeyExprError, match="robot") as caught:
        KEYS.script(name)
    assert problem in str(caught.value)


def test_a_bad_namespace_is_refused() -> None:
    with pytest.raises(KeyExprError, match="namespace 'a/b' contains '/'"):
        Keys("a/b")


def test_concrete_keys_parse_back_to_their_row() -> None:
    assert KEYS.parse(KEYS.event("nao")) == Route("lab", "event", robot="nao")
    assert KEYS.parse(KEYS.state("gaze-tracker")) == Route("lab", "state", source="gaze-tracker")
    assert KEYS.parse(KEYS.alive("planner", "a.1")) == Route(
        "lab", "alive", service="planner", instance="a.1"
    )
    assert KEYS.parse(KEYS.state_query()).kind == "state-query"
    assert KEYS.parse(KEYS.plan()).kind == "plan"
    for key in ("sar/other/intent", "sar/lab/robot/nao/dance", "sar/lab/robot/*/event"):
        with pytest.raises(KeyExprError):
            KEYS.parse(key)


# ---- config ----------------------------------------------------------------------------------------
def test_config_defaults_make_a_client_of_a_local_router_without_multicast() -> None:
    conf = BusConfig.from_env({}).to_zenoh()
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert BusConfig.from_env({}).namespace == "default"


def test_config_from_env() -> None:
    env = {
        "SAR_ZENOH_MODE": "peer",
        "SAR_ZENOH_CONNECT": "tcp/10.0.0.2:7447, tcp/10.0.0.3:7447",
        "SAR_ZENOH_LISTEN": "tcp/127.0.0.1:7448",
        "SAR_ZENOH_MULTICAST": "true",
        "SAR_NAMESPACE": "room-2",
        "SAR_INSTANCE": "left",
        "SAR_LOG_LEVEL": "DEBUG",
    }
    config = BusConfig.from_env(env)
    assert (config.mode, config.namespace, config.instance, config.log_level) == (
        "peer",
        "room-2",
        "left",
        "debug",
    )
    assert config.connect == ("tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447")
    conf = config.to_zenoh()
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7448"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is True
    assert (
        BusConfig.from_env({**config.env(), "SAR_INSTANCE": "left"}) == config
    )  # a child gets its own instance


def test_a_zenoh_file_is_the_base_and_variables_override_it(tmp_path: Path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text('{ mode: "peer", connect: { endpoints: ["tcp/10.0.0.9:7447"] }, /* a comment */ }')
    conf = BusConfig.from_env({"SAR_ZENOH_CONFIG": str(path)}).to_zenoh()
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/10.0.0.9:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False  # the file leaves it: our default
    conf = BusConfig.from_env({"SAR_ZENOH_CONFIG": str(path), "SAR_ZENOH_MODE": "client"}).to_zenoh()
    assert json.loads(conf.get_json("mode")) == "client"


@pytest.mark.parametrize(
    ("env", "problem"),
    [
        ({"SAR_ZENOH_MODE": "server"}, "SAR_ZENOH_MODE"),
        ({"SAR_ZENOH_CONNECT": "localhost:7447"}, "SAR_ZENOH_CONNECT"),
        ({"SAR_ZENOH_MULTICAST": "sometimes"}, "SAR_ZENOH_MULTICAST"),
        ({"SAR_NAMESPACE": "lab/1"}, "SAR_NAMESPACE"),
        ({"SAR_LOG_LEVEL": "loud"}, "SAR_LOG_LEVEL"),
        ({"SAR_ZENOH_CONFIG": "/nonexistent/zenoh.json5"}, "no such file"),
    ],
)
def test_a_bad_setting_names_its_variable(env: dict[str, str], problem: str) -> None:
    with pytest.raises(ConfigError, match=problem):
        BusConfig.from_env(env)


# ---- across processes ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def router() -> Iterator[RouterProcess]:
    with start_router() as running:
        assert isinstance(running, RouterProcess)
        yield running


@pytest.fixture(scope="module")
def config(router: RouterProcess) -> BusConfig:
    return router.client_config(NS, instance="pytest")


@pytest.fixture(scope="module")
def echo(config: BusConfig) -> Iterator[None]:
    with run_service(
        "shared.testing", "echo", config=replace(config, instance="echo-1"), ready="echo"
    ) as service:
        yield
        assert service.stop() == 0, service.output()


@pytest.fixture
def bus(config: BusConfig) -> Iterator[Bus]:
    with Bus("test", config) as opened:
        yield opened


def test_scripts_come_back_from_another_process_with_ids_and_trace(bus: Bus, echo: None) -> None:
    got: list[tuple[ActionScript, Received]] = []
    bus.subscribe(bus.keys.script(ANY), ActionScript, lambda msg, received: got.append((msg, received)))
    sent: list[Received] = []
    bus.subscribe(bus.keys.intent(), Intent, lambda _, received: sent.append(received))
    wait_subscribed(bus)
    intent = Intent(origin=bus.origin, intent="instruct", robots=("misty", "nao"))
    before = time.time_ns()
    bus.publish(bus.keys.intent(), intent)
    assert wait_until(lambda: len(got) == 2 and len(sent) == 1)
    assert {s.robot for s, _ in got} == {"misty", "nao"}
    trace_id = sent[0].traceparent.split("-")[1]
    assert sent[0].message_id == intent.id and sent[0].source == "test/pytest"
    for script, received in got:
        assert script.intent_id == intent.id
        assert received.key == bus.keys.script(script.robot)
        assert received.message_id == script.id
        assert received.source == "echo/echo-1"
        assert received.traceparent.split("-")[1] == trace_id  # the echo continued the intent's trace
        assert received.traceparent != sent[0].traceparent
        assert before <= received.sent_ns <= received.received_ns


def test_query_and_queryable_across_processes(bus: Bus, echo: None) -> None:
    intent = Intent(origin=bus.origin, intent="confirm", robots=("misty", "nao"))
    replies = bus.query(bus.keys.plan(), intent, Outcome | ActionScript)
    outcomes = [r for r in replies if isinstance(r, Outcome)]
    scripts = [r for r in replies if isinstance(r, ActionScript)]
    assert len(outcomes) == 1 and outcomes[0].status == "planned"
    assert outcomes[0].scripts == {s.robot: s.id for s in scripts} and len(scripts) == 2

    (failed,) = bus.query(bus.keys.plan(), Intent(origin=bus.origin, intent="fail"), Outcome)
    assert isinstance(failed, Error) and failed.error == "internal" and "asked to fail" in failed.message
    (malformed,) = bus.query(bus.keys.plan(), None, Outcome)
    assert isinstance(malformed, Error) and malformed.error == "malformed"
    assert bus.query(bus.keys.capabilities("nobody"), None, Outcome, timeout=0.3) == []


def test_a_malformed_payload_is_reported_and_the_subscriber_keeps_receiving(
    bus: Bus, config: BusConfig
) -> None:
    good: list[Intent] = []
    bad: list[MessageError] = []
    bus.subscribe(
        bus.keys.intent(), Intent, lambda msg, _: good.append(msg), on_error=lambda err, _: bad.append(err)
    )
    wait_subscribed(bus)
    with zenoh.open(config.to_zenoh()) as raw:
        raw.put(bus.keys.intent(), b'{"type": "Intent", "intent": 42}')
        raw.put(bus.keys.intent(), b"not json at all")
    bus.publish(bus.keys.intent(), Intent(origin=bus.origin, intent="inform"))
    assert wait_until(lambda: len(bad) == 2 and len(good) == 1)
    assert all(err.key == bus.keys.intent() for err in bad)
    assert bad[1].path == "$" and "not JSON" in bad[1].reason
    assert good[0].intent == "inform"


def test_a_failing_callback_does_not_end_its_subscription(bus: Bus) -> None:
    seen: list[str] = []

    def fragile(msg: Intent, _: Received) -> None:
        seen.append(msg.intent)
        if msg.intent == "persist":
            raise RuntimeError("boom")

    bus.subscribe(bus.keys.intent(), Intent, fragile)
    wait_subscribed(bus)
    for name in ("persist", "inform"):
        bus.publish(bus.keys.intent(), Intent(origin=bus.origin, intent=name))
    assert wait_until(lambda: seen == ["persist", "inform"])


def test_a_slow_callback_does_not_hold_up_other_subscribers(bus: Bus) -> None:
    release = threading.Event()
    fast: list[Intent] = []
    bus.subscribe(bus.keys.intent(), Intent, lambda *_: release.wait(5))
    bus.subscribe(bus.keys.intent(), Intent, lambda msg, _: fast.append(msg))
    wait_subscribed(bus)
    for _ in range(20):
        bus.publish(bus.keys.intent(), Intent(origin=bus.origin, intent="inform"))
    assert wait_until(lambda: len(fast) == 20, timeout=2.0)
    release.set()


def test_a_full_queue_drops_and_counts(config: BusConfig) -> None:
    release = threading.Event()
    handled: list[Intent] = []
    with Bus("test", config, queue_size=2) as bus:
        sub = bus.subscribe(bus.keys.intent(), Intent, lambda msg, _: (release.wait(5), handled.append(msg)))
        wait_subscribed(bus)
        for _ in range(10):
            bus.publish(bus.keys.intent(), Intent(origin=bus.origin, intent="inform"))
        assert wait_until(lambda: sub.drops + 1 + 2 >= 10)  # one in the callback, two queued
        release.set()
        assert wait_until(lambda: len(handled) + sub.drops == 10)
        assert sub.drops in (7, 8)  # 8 if every sample came before the worker took the first


def test_presence_appears_and_disappears(bus: Bus, config: BusConfig, echo: None) -> None:
    changes: list[Presence] = []
    bus.watch(changes.append, service="echo")
    assert wait_until(lambda: Presence("echo", "echo-1", True) in changes)  # already there: history
    second = replace(config, instance="echo-2")
    with run_service("shared.testing", "echo", config=second, ready="echo") as service:
        assert wait_until(lambda: Presence("echo", "echo-2", True) in changes)
        assert service.stop() == 0
    assert wait_until(lambda: Presence("echo", "echo-2", False) in changes)
    assert Presence("echo", "echo-1", False) not in changes


# ---- logging ---------------------------------------------------------------------------------------
@pytest.fixture
def log_lines() -> Iterator[io.StringIO]:
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    out = io.StringIO()
    logs.configure("test", "pytest", "info", stream=out)
    yield out
    structlog.reset_defaults()
    root.handlers = handlers
    root.setLevel(level)


def test_logs_in_a_callback_carry_the_message_ids(bus: Bus, log_lines: io.StringIO) -> None:
    done = threading.Event()

    def on_intent(msg: Intent, _: Received) -> None:
        logs.get_logger("handler").info("handling")
        done.set()

    bus.subscribe(bus.keys.intent(), Intent, on_intent)
    wait_subscribed(bus)
    intent = Intent(origin=bus.origin, intent="inform")
    bus.publish(bus.keys.intent(), intent)
    assert done.wait(3)
    line = next(json.loads(x) for x in log_lines.getvalue().splitlines() if '"handling"' in x)
    assert line["intent_id"] == line["message_id"] == intent.id
    assert line["traceparent"].startswith("00-") and line["key"] == bus.keys.intent()
    assert (line["service"], line["instance"], line["level"], line["component"]) == (
        "test",
        "pytest",
        "info",
        "handler",
    )


# ---- router and errors -----------------------------------------------------------------------------
def test_an_in_process_router_tells_its_port_and_serves_clients() -> None:
    with open_router() as router:
        (endpoint,) = router.endpoints
        assert endpoint.startswith("tcp/127.0.0.1:") and not endpoint.endswith(":0")
        got: list[Intent] = []
        with Bus("a", router.client_config("inproc")) as a, Bus("b", router.client_config("inproc")) as b:
            b.subscribe(b.keys.intent(), Intent, lambda msg, _: got.append(msg))
            wait_subscribed(b)
            a.publish(a.keys.intent(), Intent(origin=a.origin, intent="greet"))
            assert wait_until(lambda: len(got) == 1)


def test_after_the_barrier_a_single_put_from_another_process_arrives(config: BusConfig) -> None:
    # Without wait_subscribed most of these first puts are lost (25 of 30 when measured): the barrier
    # must prove the subscription is live, not just wait a while.
    with Bus("sender", replace(config, instance="sender")) as sender:
        for i in range(10):
            with Bus("test", replace(config, instance=f"fresh-{i}")) as fresh:
                got = threading.Event()
                fresh.subscribe(fresh.keys.intent(), Intent, lambda *_, got=got: got.set())
                wait_subscribed(fresh)
                sender.publish(sender.keys.intent(), Intent(origin=sender.origin, intent="inform"))
                assert got.wait(5), f"the put after the barrier was lost (bus {i})"


def test_no_router_is_a_clear_error() -> None:
    with open_router() as router:
        config = router.client_config("gone")
    with pytest.raises(BusError, match="cannot open the bus"):
        Bus("lonely", config)


def test_a_queryable_needs_a_concrete_key(bus: Bus) -> None:
    with pytest.raises(KeyExprError, match="concrete key"):
        bus.queryable(bus.keys.capabilities(ANY), None, lambda *_: None)


def _heap_in_use() -> int:
    """Bytes the C heap has handed out (glibc's ``mallinfo2``): Zenoh's Rust buffers as well as Python's."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        info = libc.mallinfo2
    except (OSError, AttributeError):
        pytest.skip("needs glibc's mallinfo2 to count the heap")

    class Info(ctypes.Structure):
        _fields_ = [(name, ctypes.c_size_t) for name in MALLINFO2_FIELDS]

    info.restype = Info
    return int(info().uordblks)


MALLINFO2_FIELDS = ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks")


def test_a_queued_message_holds_its_own_bytes_not_zenohs_receive_buffer(config: BusConfig) -> None:
    # A zenoh.Sample kept in a queue keeps the whole receive batch it came in alive (about 64 KiB, for a
    # message of a few hundred bytes): a subscriber that fell behind by its 1,024-message queue held
    # 50-60 MiB (the soak's bridges and recorder, benchmarks/results/soak.md). Queued, a message is
    # its bytes only.
    release = threading.Event()
    count = 1000
    with Bus("test", config) as bus, Bus("test", replace(config, instance="sender")) as sender:
        key = bus.keys.error("memory")  # not a replayed key: no publisher cache in this process
        sub = bus.subscribe(key, Error, lambda *_: release.wait(30))
        wait_subscribed(bus)
        error = Error(origin=sender.origin, error="malformed", message="x" * 300)
        sender.publish(key, error)
        assert wait_until(lambda: sub.queued == 0)  # the first is in the callback, waiting
        before = _heap_in_use()
        for _ in range(count):
            sender.publish(key, error)
        assert wait_until(lambda: sub.queued == count)
        grown = _heap_in_use() - before
        release.set()
    assert grown < count * 8 * 1024, f"{count} queued messages of 400 bytes hold {grown / 2**20:.1f} MiB"

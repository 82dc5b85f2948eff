"""`sar nodes`, `sar echo`, `sar pub` and `sar doctor` against a live stack: a real router on a free
loopback port, the real planner and two stand-in robots, each verb run as the user runs it (a
subprocess of ``python -m sar.cli``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import replace
from importlib import metadata
from pathlib import Path

import pytest

from shared.bus import Bus, RawSample
from shared.config import BusConfig
from shared.testing import ServiceProcess, run_service, start_router, wait_until

ROOT = Path(__file__).resolve().parents[1]
LEVEL3 = {"level": 3, "task-state": "error", "next-move": "yellow-square slide up"}


class Stack:
    def __init__(self, config: BusConfig, services: dict[str, ServiceProcess]) -> None:
        self.config = config
        self.services = services
        self.env = {
            **{k: v for k, v in os.environ.items() if not k.startswith("SAR_")},
            **config.env(),
            "PYTHONPATH": str(ROOT),
        }

    def sar(self, *argv: str, timeout: float = 30.0, stdin: str | None = None) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "sar.cli", *argv],
            env=self.env,
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=timeout,
            input=stdin,
        )

    def start(self, *argv: str) -> subprocess.Popen:
        """A verb running in the background; returns once it printed its first line on stderr (listening)."""
        process = subprocess.Popen(
            [sys.executable, "-m", "sar.cli", *argv],
            env=self.env,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert process.stderr is not None
        process.stderr.readline()
        return process


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    with start_router() as router:
        config = router.client_config("t-intro")
        with (
            run_service("services.planner", config=replace(config, instance="planner"), ready="planner") as p,
            run_service(
                "services.simrobot",
                "--robot",
                "misty",
                config=replace(config, instance="misty"),
                ready="simrobot",
            ) as m,
            run_service(
                "services.simrobot",
                "--robot",
                "nao",
                config=replace(config, instance="nao"),
                ready="simrobot",
            ) as n,
        ):
            yield Stack(config, {"planner": p, "misty": m, "nao": n})


def test_nodes_lists_every_service_alive_with_its_versions_and_pid(stack: Stack) -> None:
    done = stack.sar("nodes", "--json")
    assert done.returncode == 0, done.stderr
    nodes = {(n["service"], n["instance"]): n for n in json.loads(done.stdout)["nodes"]}
    assert set(nodes) == {("planner", "planner"), ("simrobot", "misty"), ("simrobot", "nao")}
    for (_, instance), node in nodes.items():
        assert node["alive"]
        assert node["version"] == metadata.version("sar")
        assert node["zenoh"] == metadata.version("eclipse-zenoh")
        assert node["pid"] == stack.services[instance].process.pid
        assert abs(node["clock_offset"]) < 0.5
    text = stack.sar("nodes")
    assert text.returncode == 0
    lines = text.stdout.splitlines()
    assert lines[0].split() == ["SERVICE", "INSTANCE", "VERSION", "ZENOH", "PID", "HOST", "UP"]
    assert any(line.split()[:3] == ["planner", "planner", metadata.version("sar")] for line in lines[1:])


def test_nodes_in_an_empty_namespace_says_so(stack: Stack) -> None:
    done = stack.sar("nodes", "--ns", "t-nobody")
    assert done.returncode == 1
    assert done.stdout.strip() == "no node alive in namespace t-nobody"


def test_pub_sends_a_validated_intent_and_echo_shows_its_outcome_typed(stack: Stack) -> None:
    echo = stack.start("echo", "outcome", "--count", "1", "--timeout", "20", "--json")
    intent = json.dumps({"intent": "instruct", "robots": ["misty", "nao"], "conditions": LEVEL3})
    sent = stack.sar("pub", "intent", intent, "--json")
    assert sent.returncode == 0, sent.stderr
    message = json.loads(sent.stdout)["message"]
    assert message["type"] == "Intent" and message["origin"]["service"] == "pub"
    out, err = echo.communicate(timeout=30)
    assert echo.returncode == 0, err
    (line,) = out.splitlines()
    seen = json.loads(line)
    assert seen["key"] == "sar/t-intro/outcome" and seen["type"] == "Outcome"
    assert seen["message"]["intent_id"] == message["id"]
    assert seen["message"]["status"] == "planned"
    assert set(seen["message"]["scripts"]) == {"misty", "nao"}


def test_echo_of_a_wildcard_key_decodes_both_event_types_as_text(stack: Stack) -> None:
    echo = stack.start("echo", "robot/*/event", "--timeout", "6")
    intent = json.dumps({"intent": "instruct", "robots": ["nao"], "conditions": LEVEL3})
    assert stack.sar("pub", "intent", intent).returncode == 0
    out, err = echo.communicate(timeout=30)
    assert echo.returncode == 0, err
    lines = out.splitlines()
    assert lines
    keys = {line.split()[0] for line in lines}  # the last test's script may still run on misty
    assert "sar/t-intro/robot/nao/event" in keys
    assert keys <= {"sar/t-intro/robot/nao/event", "sar/t-intro/robot/misty/event"}
    assert {line.split()[1] for line in lines} <= {"ScriptEvent", "ActionEvent"}
    nao = [line.split()[1] for line in lines if line.startswith("sar/t-intro/robot/nao/event")]
    assert {"ScriptEvent", "ActionEvent"} <= set(nao)


def test_echo_names_the_field_of_a_malformed_message(stack: Stack) -> None:
    echo = stack.start("echo", "intent", "--count", "1", "--timeout", "20")
    bad = b'{"type":"Intent","id":"x1","origin":{"service":"t","instance":"t"},"time":"2024-01-01T00:00:00Z","intent":"instruct","priority":"high"}'
    with Bus("t", replace(stack.config, instance="t-bad")) as bus:
        # "echoing" is printed once echo declared its subscription, which may not have reached the router
        # yet: put again until echo took one (it ends after --count 1)
        while echo.poll() is None:
            bus.publish_raw(bus.keys.intent(), RawSample(bad))
            wait_until(lambda: echo.poll() is not None, timeout=0.2)
    out, _ = echo.communicate(timeout=30)
    assert echo.returncode == 0
    assert out.startswith("sar/t-intro/intent  malformed: bad Intent on sar/t-intro/intent at $.priority")


@pytest.mark.parametrize(
    ("key", "problem"),
    [
        ("robot/$x/event", "key 'robot/$x/event': chunk '$x' contains '$'"),
        ("robot/a b/event", "key 'robot/a b/event': chunk 'a b' must be 1-64 letters"),
        ("sar/elsewhere/intent", "is not under 'sar/t-intro' (use --ns for another namespace)"),
        ("", "the key is empty"),
    ],
)
def test_echo_names_what_is_wrong_with_a_key_before_it_opens_the_bus(
    stack: Stack, key: str, problem: str
) -> None:
    done = stack.sar("echo", key, "--timeout", "1")
    assert done.returncode == 2
    assert problem in done.stderr and "Traceback" not in done.stderr


def test_echo_that_sees_too_few_messages_times_out_with_exit_3(stack: Stack) -> None:
    done = stack.sar("echo", "robot/ghost/event", "--count", "1", "--timeout", "0.5")
    assert done.returncode == 3
    assert "timeout: 0 of 1 messages" in done.stderr


@pytest.mark.parametrize(
    ("key", "body", "problem"),
    [
        (
            "intent",
            '{"intent": "instruct", "priority": 300}',
            "bad Intent at $.priority: Expected `int` <= 100",
        ),
        (
            "intent",
            '{"intent": "instruct", "mood": "good"}',
            "bad Intent at $.mood: Object contains unknown field",
        ),
        ("robot/misty/cancel", '{"script_id": "s1"}', "bad Cancel at $.robot: Object missing required field"),
        ("intent", "{not json", "the message is not JSON"),
        ("robot/*/cancel", '{"robot": "misty"}', "a message goes on one key, not a wildcard"),
        ("planner/plan", '{"intent": "instruct"}', "is a plan key, not one to put on"),
    ],
)
def test_pub_refuses_a_bad_message_naming_the_field_and_sends_nothing(
    stack: Stack, key: str, body: str, problem: str
) -> None:
    seen: list[bytes] = []
    with Bus("t", replace(stack.config, instance="t-watch")) as bus:
        bus.subscribe_raw(bus.keys.everything(), lambda sample, _: seen.append(sample.payload))
        done = stack.sar("pub", key, body)
    assert done.returncode == 2
    assert problem in done.stderr
    assert "Traceback" not in done.stderr
    assert not [p for p in seen if b"t-watch" not in p and b'"pub"' in p]


def test_pub_reads_the_message_from_stdin(stack: Stack) -> None:
    echo = stack.start("echo", "robot/misty/cancel", "--count", "1", "--timeout", "20", "--json")
    done = stack.sar("pub", "robot/misty/cancel", "-", stdin='{"robot": "misty", "reason": "test"}')
    assert done.returncode == 0, done.stderr
    out, _ = echo.communicate(timeout=30)
    assert json.loads(out)["message"]["reason"] == "test"


def test_doctor_passes_on_a_healthy_stack(stack: Stack) -> None:
    done = stack.sar("doctor", "--expect", "planner,misty,nao", "--json")
    assert done.returncode == 0, done.stdout
    report = json.loads(done.stdout)
    checks = {c["name"]: c for c in report["checks"]}
    assert list(checks) == ["router", "tls", "services", "versions", "clocks"]
    assert all(c["ok"] for c in checks.values())
    assert checks["tls"]["detail"].startswith("off (tcp/127.0.0.1:")
    assert checks["services"]["detail"] == "all 3 alive: planner, misty, nao"
    assert "over 3 nodes" in checks["clocks"]["detail"]


def test_doctor_names_a_missing_service(stack: Stack) -> None:
    done = stack.sar("doctor", "--expect", "planner,ghost")
    assert done.returncode == 1
    assert "FAIL  services  missing ghost" in done.stdout
    assert "ok    versions" in done.stdout


def test_doctor_without_a_router_says_it_cannot_reach_it(stack: Stack, tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**stack.env, "SAR_ZENOH_CONNECT": f"tcp/127.0.0.1:{port}"}
    done = subprocess.run(
        [sys.executable, "-m", "sar.cli", "doctor", "--json"],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 1
    checks = {c["name"]: c for c in json.loads(done.stdout)["checks"]}
    assert not checks["router"]["ok"]
    assert f"tcp/127.0.0.1:{port}" in checks["router"]["detail"]


def test_doctor_says_tls_is_on_for_tls_endpoints() -> None:
    from sar.commands.doctor import tls_check

    assert tls_check(("tls/router:7447",))["detail"] == "on (tls/router:7447)"
    assert tls_check(("tls/a:1", "tcp/b:2"))["detail"].startswith("mixed")
    assert tls_check(("quic/a:1",))["detail"].startswith("on")

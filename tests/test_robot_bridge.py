"""The shared robot bridge, as both robots' bridges serve it: scripts in the paper's JSON over HTTP, cancels,
400s naming the fault, and ``error/<service>`` for a malformed bus message.

Each test runs once per robot, with the real bridge in this process on a real Zenoh router, its HTTP
endpoint on a free port, and the robot's simulator speaking the robot's own protocol (Misty: HTTP +
WebSocket, NAO: NAOqi over qi); what the robot received is read back from the simulator.
"""

from __future__ import annotations

import importlib
import itertools
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any

import httpx
import pytest

from sar import robots as registry
from services.misty_bridge import service as misty
from services.misty_bridge.mapping import EYES as MISTY_EYES
from services.misty_bridge.mapping import Timing
from services.nao_bridge import mapping as nao_mapping
from services.nao_bridge import service as nao
from services.nao_bridge.simulator.server import SimulatedNao
from shared.backoff import Backoff
from shared.bus import Bus, RawSample, Router, open_router
from shared.messages import Action, ActionEvent, ActionScript, Capabilities, Error, Event, ScriptEvent
from shared.robot_bridge import BridgeOptions, RobotBridge, http_address
from shared.robots import RobotEntry
from shared.testing import run_service, wait_subscribed, wait_until

TERMINAL = ("finished", "failed", "cancelled", "preempted")
LONG = "This sentence goes on for long enough that a cancel arrives while the robot is still saying it."
PAPER = {
    "intent": "confirm",
    "description": "sent as the original system's clients did",
    "actionList": [{"name": "SetEyes", "args": ["happy"]}, {"name": "SayText", "args": ["Well done."]}],
}
_namespaces = itertools.count()


@dataclass
class Robot:
    """What a robot's simulator was asked to do, as (what, detail) pairs, and how its stop shows."""

    received: Callable[[], list[tuple[str, Any]]]
    stop: tuple[str, Any]  # the call that stops its speech


@dataclass
class Bridged:
    """A bridge serving robot ``name`` as ``service``; ``bus`` watches its events and errors."""

    name: str
    service: str
    bridge: RobotBridge
    robot: Robot
    bus: Bus
    events: list[Event] = field(default_factory=list)
    errors: list[Error] = field(default_factory=list)

    def post(self, path: str, body: object = None, *, content: bytes | None = None) -> httpx.Response:
        assert self.bridge.http_url is not None
        if content is not None:
            return httpx.post(f"{self.bridge.http_url}{path}", content=content, timeout=5)
        return httpx.post(f"{self.bridge.http_url}{path}", json=body, timeout=5)

    def status(self, script_id: str) -> str | None:
        found = [e.status for e in self.events if isinstance(e, ScriptEvent) and e.script_id == script_id]
        return next((s for s in found if s in TERMINAL), None)

    def wait(self, check: Callable[[], object], what: str, timeout: float = 10.0) -> None:
        assert wait_until(check, timeout), f"no {what}; events: {self.events}; errors: {self.errors}"


@pytest.fixture(scope="module")
def router() -> Iterator[Router]:
    with open_router() as opened:
        yield opened


def misty_bridge(stack: ExitStack, bus: Bus) -> tuple[RobotBridge, Robot]:
    """The Misty bridge with a simulated Misty in its process (``--simulate``), fast."""
    options = misty.Options(
        BridgeOptions("misty", url=None, http=("127.0.0.1", 0), sim_scale=0.1), timing=Timing(0.1, 0.1, 0.1)
    )
    bridge = misty.MistyBridge(bus, options)
    bridge.start()
    stack.callback(bridge.close)
    client = bridge.misty.client
    assert client is not None
    # speech needs the event stream (an asyncio.Event on the bridge's loop: polled from here)
    assert wait_until(client.subscribed.is_set), "the Misty client did not subscribe to its events"

    def received() -> list[tuple[str, Any]]:
        calls = httpx.get(f"{bridge.misty.address}/sim/calls", timeout=5).json()
        what = {"tts/speak": "say", "images/display": "eyes", "tts/stop": "stop speech"}
        return [(what[c["path"]], _misty_detail(c)) for c in calls if c["path"] in what]

    return bridge, Robot(received, ("stop speech", None))


def _misty_detail(call: dict[str, Any]) -> Any:
    body = call["body"]
    return body.get("Text") or body.get("FileName")


def nao_bridge(stack: ExitStack, bus: Bus) -> tuple[RobotBridge, Robot]:
    """The NAO bridge against a simulated NAO over qi, at five times a robot's speed."""
    sim = stack.enter_context(SimulatedNao(scale=0.2))
    options = nao.Options(
        BridgeOptions("nao", url=sim.url, http=("127.0.0.1", 0)), reconnect=Backoff(first=0.05, cap=0.2)
    )
    bridge = nao.NaoBridge(bus, options)
    bridge.start()
    stack.callback(bridge.close)
    client = bridge.nao.client
    assert client is not None and client.wait_connected(5)

    def received() -> list[tuple[str, Any]]:
        what = {"say": "say", "fadeRGB": "eyes", "stopAll": "stop speech"}
        return [(what[c["method"]], _nao_detail(c)) for c in sim.calls() if c["method"] in what]

    return bridge, Robot(received, ("stop speech", None))


def _nao_detail(call: dict[str, Any]) -> Any:
    if call["method"] == "say":
        return call["args"][0]
    if call["method"] == "fadeRGB":
        return call["args"][0]  # the LED group: the eyes are FaceLeds
    return None


BRIDGES = {"misty": (misty.SERVICE, misty_bridge), "nao": (nao.SERVICE, nao_bridge)}


@pytest.fixture(params=sorted(BRIDGES))
def bridged(request: pytest.FixtureRequest, router: Router) -> Iterator[Bridged]:
    name = request.param
    service, build = BRIDGES[name]
    namespace = f"bridge-{name}-{next(_namespaces)}"
    with ExitStack() as stack:
        bridge_bus = stack.enter_context(Bus(service, router.client_config(namespace, name)))
        bus = stack.enter_context(Bus("test", router.client_config(namespace, "tester")))
        bridge, robot = build(stack, bridge_bus)
        b = Bridged(name, service, bridge, robot, bus)
        bus.subscribe(bus.keys.event(name), Event, lambda e, _: b.events.append(e))  # type: ignore[arg-type]
        bus.subscribe(bus.keys.error(service), Error, lambda e, _: b.errors.append(e))
        # A query answered through the router: it has our subscriptions by then (they went first).
        b.wait(lambda: bus.query(bus.keys.capabilities(name), None, Capabilities), "capabilities")
        yield b


# ---- HTTP ---------------------------------------------------------------------------------------------
def test_a_paper_script_over_http_runs_on_the_robot(bridged: Bridged) -> None:
    reply = bridged.post("/script", PAPER)
    assert reply.status_code == 202, reply.text
    script_id, intent_id = reply.json()["script_id"], reply.json()["intent_id"]
    bridged.wait(lambda: bridged.status(script_id), "end of the script")
    assert bridged.status(script_id) == "finished", bridged.events
    mine = [e for e in bridged.events if e.script_id == script_id]
    assert {e.intent_id for e in mine} == {intent_id}  # the fresh ids follow it into every event
    done = [e.index for e in mine if isinstance(e, ActionEvent) and e.status == "completed"]
    assert sorted(done) == [0, 1]
    eyes = MISTY_EYES["happy"] if bridged.name == "misty" else nao_mapping.FACE
    # sorted: calls sent back to back may reach a robot in either order (qi serves them concurrently)
    assert sorted(bridged.robot.received()) == [("eyes", eyes), ("say", "Well done.")]


def test_the_capabilities_over_http_are_the_bus_queryables(bridged: Bridged) -> None:
    reply = httpx.get(f"{bridged.bridge.http_url}/capabilities", timeout=5)
    assert reply.status_code == 200 and reply.headers["content-type"].startswith("application/json")
    (on_bus,) = bridged.bus.query(bridged.bus.keys.capabilities(bridged.name), None, Capabilities)
    assert isinstance(on_bus, Capabilities)
    over_http = reply.json()
    assert over_http["robot"] == bridged.name
    assert (over_http["actions"], over_http["substitutes"]) == (list(on_bus.actions), on_bus.substitutes)
    if bridged.name == "nao":
        assert "TiltHead" in over_http["substitutes"]


def test_a_cancel_over_http_stops_the_script_and_the_robots_speech(bridged: Bridged) -> None:
    script = {
        "intent": "instruct",
        "description": "long",
        # ten times over: still being said when the cancel comes, however busy the machine (the cancel
        # ends it, so a passing run does not wait for it)
        "actionList": [{"name": "SayText", "args": [" ".join([LONG] * 10)]}],
    }
    script_id = bridged.post("/script", script).json()["script_id"]
    bridged.wait(
        lambda: any(isinstance(e, ActionEvent) and e.script_id == script_id for e in bridged.events),
        "the speech starting",
    )
    reply = bridged.post("/cancel", {"script_id": script_id, "reason": "the child left"})
    assert reply.status_code == 202, reply.text
    bridged.wait(lambda: bridged.status(script_id), "the cancel")
    assert bridged.status(script_id) == "cancelled"
    (cancelled,) = [e for e in bridged.events if isinstance(e, ScriptEvent) and e.status == "cancelled"]
    assert cancelled.by == reply.json()["cancel_id"]
    assert bridged.robot.stop in bridged.robot.received()
    assert bridged.post("/cancel", content=b"").status_code == 202  # no body: everything


@pytest.mark.parametrize(
    ("path", "body", "named"),
    [
        ("/script", {**PAPER, "intent": 1}, "at $.intent: Expected `str`, got `int`"),
        ("/script", {"intent": "confirm", "description": "no actions"}, "at $.actionList: Object missing"),
        ("/script", {**PAPER, "colour": "red"}, "at $.colour: Object contains unknown field"),
        ("/script", {**PAPER, "priority": 500}, "at $.priority: Expected `int` <= 100"),
        ("/script", {**PAPER, "actionList": [{"name": "Set eyes!"}]}, "at $.actionList[0].name: Expected"),
        ("/script", {**PAPER, "origin": {"service": "x"}}, "bad ActionScript at $"),
        ("/script", b"{intent: confirm", "at $: not JSON"),
        ("/cancel", {"script_id": 7}, "at $.script_id: Expected `str | null`, got `int`"),
        ("/cancel", {"everything": True}, "at $.everything: Object contains unknown field"),
    ],
)
def test_a_malformed_http_body_is_a_400_naming_what_is_wrong(
    bridged: Bridged, path: str, body: object, named: str
) -> None:
    reply = bridged.post(path, content=body) if isinstance(body, bytes) else bridged.post(path, body)
    assert reply.status_code == 400, reply.text
    assert named in reply.json()["error"]
    # Nothing of it went on: the next good script is the only one the bus and the robot see.
    script_id = bridged.post("/script", PAPER).json()["script_id"]
    bridged.wait(lambda: bridged.status(script_id), "the good script")
    assert {e.script_id for e in bridged.events} == {script_id}
    assert sorted(what for what, _ in bridged.robot.received()) == ["eyes", "say"]


# ---- the bus ------------------------------------------------------------------------------------------
def test_a_malformed_bus_message_is_an_error_on_the_services_error_key(bridged: Bridged) -> None:
    keys = bridged.bus.keys
    bridged.bus.publish_raw(keys.script(bridged.name), RawSample(b'{"not": "a script"}'))
    bridged.bus.publish_raw(keys.cancel(bridged.name), RawSample(b"stop!"))
    bridged.wait(lambda: len(bridged.errors) == 2, "two errors")
    by_key = {e.key: e for e in bridged.errors}
    assert set(by_key) == {keys.script(bridged.name), keys.cancel(bridged.name)}
    assert all(e.error == "malformed" and e.origin.service == bridged.service for e in bridged.errors)
    assert "bad ActionScript" in by_key[keys.script(bridged.name)].message
    assert "not JSON" in by_key[keys.cancel(bridged.name)].message
    # …and it serves on: a good script from the bus runs.
    script_id = bridged.post("/script", PAPER).json()["script_id"]
    bridged.wait(lambda: bridged.status(script_id), "the next script")
    assert bridged.status(script_id) == "finished"


# ---- the command line -----------------------------------------------------------------------------------
def test_http_addresses_are_host_port_or_off(monkeypatch: pytest.MonkeyPatch) -> None:
    assert http_address("off") is None
    monkeypatch.setenv("SAR_HTTP_TOKEN", "t" * 32)  # beyond the loopback only with a token
    assert http_address("0.0.0.0:8766") == ("0.0.0.0", 8766)  # noqa: S104 - only parsed
    for bad in ("8766", "localhost", "host:port", ":80", "host:70000"):
        with pytest.raises(ValueError, match="expected HOST:PORT or off"):
            http_address(bad)


@pytest.mark.parametrize("entry", registry.robots(), ids=registry.names())
def test_every_bridge_takes_the_shared_options_and_names_a_bad_one(entry: RobotEntry, capsys: Any) -> None:
    main = importlib.import_module(f"{entry.bridge}.__main__").main
    for bad, said in [
        (["--http", "everywhere"], "--http 'everywhere': expected HOST:PORT or off"),
        (["--queue-size", "0"], "--queue-size 0: must be at least 1"),
        (["--sim-scale", "0"], "--sim-scale 0.0: must be positive"),
        (["--robot", "a/b"], "robot"),
    ]:
        assert main(bad) == 2, bad
        assert said in capsys.readouterr().err


@pytest.mark.parametrize("entry", registry.robots(), ids=registry.names())
def test_every_bridge_simulates_its_robot_in_its_own_process_with_simulate(
    entry: RobotEntry, router: Router
) -> None:
    """``python -m <bridge> --simulate --sim-scale 0.2``: the bridge starts a simulated robot itself and
    runs a script on it, as it would on the robot."""
    namespace = f"simulate-{entry.name}-{next(_namespaces)}"
    config = router.client_config(namespace, entry.name)
    with (
        run_service(
            entry.bridge, "--simulate", "--sim-scale", "0.2", "--http", "off", config=config
        ) as bridge,
        Bus("test", router.client_config(namespace, "tester")) as bus,
    ):
        events: list[Event] = []
        bus.subscribe(bus.keys.event(entry.name), Event, lambda e, _: events.append(e))  # type: ignore[arg-type]
        wait_subscribed(bus)

        def answers() -> bool:
            assert bridge.process.poll() is None, bridge.output()
            replies = bus.query(bus.keys.capabilities(entry.name), None, Capabilities)
            return any(isinstance(c, Capabilities) for c in replies)

        assert wait_until(answers, timeout=30), bridge.output()
        actions = (Action("SayText", ("Hello.",)), Action("LookInDirection", ("left",)))
        script = ActionScript(
            origin=bus.origin,
            intent_id="i1",
            robot=entry.name,
            intent="inform",
            description="t",
            actionList=actions,
        )
        bus.publish(bus.keys.script(entry.name), script)
        assert wait_until(
            lambda: any(isinstance(e, ScriptEvent) and e.status in ("finished", "failed") for e in events),
            timeout=30,
        ), (events, bridge.output())
        assert [e.status for e in events if isinstance(e, ScriptEvent)][-1] == "finished", events

"""A deployment's security, shown with real sessions on a TLS router with the role policy on loopback.

- ``sar secure init`` makes the CA, the router's certificate, per-role users and passwords and the policy,
  secrets 0600; ``load`` refuses a folder that is not whole or whose secrets others can read.
- Through the router: no credentials, a wrong password, plain TCP are refused; a role's put or queryable
  outside its grants never reaches anyone (perception's script never reaches the bridge, a rogue
  ``planner/plan`` never answers), a console cannot reload; a state update whose source is not its key's
  is refused by the planner and the decider; the admin space answers nobody. The normal stack runs end
  to end through the same router: a console's intent in, the planner's script at a real bridge
  process, the bridge's events out. The refusals are counted and the count asserted.
- The reactive path through the same router: a perception source's percept reaches the reactive service
  (a process), whose reaction a real bridge runs, its events out; only perception publishes percepts (its
  own source's key), only the reactive role publishes reactions, and the reactive role can put no script,
  no percept and no bridge's event.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import msgspec
import pytest
import zenoh

from benchmarks.overload import wait_addressed
from sar import cli
from sar import robots as registry
from shared import security
from shared.bus import Bus, BusError, Presence, Received, Router, open_router
from shared.config import BusConfig
from shared.messages import (
    Action,
    ActionScript,
    Intent,
    Models,
    Outcome,
    Percept,
    ReactiveAction,
    ReactiveEvent,
    ScriptEvent,
    StateUpdate,
)
from shared.testing import ServiceProcess, wait_until

ROBOTS = tuple(registry.names())

ROOT = Path(__file__).resolve().parents[1]
NS = f"t-sec-{os.getpid()}"


@dataclass
class Done:
    returncode: int
    stdout: str
    stderr: str


def sar(capsys: pytest.CaptureFixture[str], *args: str) -> Done:
    """``sar *args`` in this process (as the command line runs it), with what it printed."""
    capsys.readouterr()
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return Done(code, out, err)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


# ---- sar secure init ---------------------------------------------------------------------------------
def test_init_makes_the_deployment_with_its_secrets_readable_by_this_user_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cryptography import x509

    folder = tmp_path / "secure"
    done = sar(capsys, "secure", "init", str(folder), "--host", "router")
    assert done.returncode == 0, done.stderr
    made = security.load(folder)
    assert mode(folder) == 0o700 and mode(folder / "roles") == 0o700
    for secret in ("router.key", "users.txt", "http-token"):
        assert mode(folder / secret) == 0o600, secret
    for user in made.users:
        assert mode(made.role_config(user)) == 0o600, user
        assert f"SAR_ZENOH_CONFIG={made.role_config(user)}" in done.stdout
    assert mode(folder / "ca.pem") == 0o644 and mode(folder / "acl.json5") == 0o644
    users = dict(line.split(":", 1) for line in (folder / "users.txt").read_text().splitlines())
    assert sorted(users) == sorted(made.users)
    assert len(set(users.values())) == len(users) and all(len(p) >= 32 for p in users.values())
    role = json.loads(made.role_config("planner").read_text())["transport"]["auth"]["usrpwd"]
    assert role == {"user": "planner", "password": users["planner"]}
    # The router's certificate is the CA's, for the names asked, and the CA's key is not kept.
    ca = x509.load_pem_x509_certificate((folder / "ca.pem").read_bytes())
    cert = x509.load_pem_x509_certificate((folder / "router.pem").read_bytes())
    cert.verify_directly_issued_by(ca)
    names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(names.get_values_for_type(x509.DNSName)) == {"localhost", "router"}
    assert [str(ip) for ip in names.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
    assert sorted(p.name for p in folder.iterdir()) == sorted([*security.FILES.values(), "roles"])
    shown = sar(capsys, "secure", "show", str(folder))
    assert shown.returncode == 0 and all(
        f"SAR_ZENOH_CONFIG={made.role_config(u)}" in shown.stdout for u in made.users
    )
    missing = sar(capsys, "secure", "show", str(tmp_path / "none"))
    assert missing.returncode == 2 and "no deployment here (make one with `sar secure init" in missing.stderr


def test_the_router_config_it_makes_loads_in_zenoh_on_loopback_with_the_policy(tmp_path: Path) -> None:
    made = security.create(tmp_path / "s", robots=ROBOTS)
    conf = zenoh.Config.from_file(made.path("router"))
    assert json.loads(conf.get_json("listen/endpoints")) == ["tls/127.0.0.1:7447"]
    assert json.loads(conf.get_json("transport/auth/usrpwd/dictionary_file")) == str(made.path("users"))
    assert json.loads(conf.get_json("access_control/default_permission")) == "deny"
    assert json.loads(conf.get_json("adminspace/enabled")) is False
    lab = security.create(tmp_path / "lab", robots=ROBOTS, hosts=[*security.DEFAULT_HOSTS, "sar-router.lab"])
    lab_conf = zenoh.Config.from_file(lab.path("router"))
    assert json.loads(lab_conf.get_json("listen/endpoints")) == ["tls/0.0.0.0:7447"]


def test_init_does_not_replace_a_deployment_unless_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "secure"
    assert sar(capsys, "secure", "init", str(folder)).returncode == 0
    before = (folder / "users.txt").read_text()
    again = sar(capsys, "secure", "init", str(folder))
    assert again.returncode == 2
    assert "a deployment is already there (--force makes a new one)" in again.stderr
    assert (folder / "users.txt").read_text() == before
    assert sar(capsys, "secure", "init", str(folder), "--force").returncode == 0
    assert (folder / "users.txt").read_text() != before


def test_init_names_a_bad_robot_and_a_bad_host(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    done = sar(capsys, "secure", "init", str(tmp_path / "a"), "--robot", "r2/d2")
    assert done.returncode == 2 and "robot 'r2/d2' contains '/'" in done.stderr, done.stderr
    done = sar(capsys, "secure", "init", str(tmp_path / "b"), "--host", "no such host")
    assert done.returncode == 2 and "host 'no such host' is not a host name" in done.stderr
    assert "Traceback" not in done.stderr


def test_load_refuses_a_folder_that_is_not_whole_or_lets_others_read_a_secret(tmp_path: Path) -> None:
    with pytest.raises(security.SecurityError, match="no deployment here"):
        security.load(tmp_path / "none")
    made = security.create(tmp_path / "s", robots=ROBOTS)
    made.role_config("decider").chmod(0o644)
    with pytest.raises(security.SecurityError, match=r"decider\.json5: readable by others \(mode 644\)"):
        security.load(made.folder)
    made.role_config("decider").unlink()
    with pytest.raises(security.SecurityError, match=r"decider\.json5: missing"):
        security.load(made.folder)


def test_the_policy_denies_by_default_and_names_every_role() -> None:
    acl = security.policy(ROBOTS)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == set(security.users(ROBOTS))
    assert all(r["permission"] == "allow" for r in acl["rules"])
    # Nobody is granted the admin space, and only the planner may put scripts anywhere.
    assert not any(k.startswith("@") for r in acl["rules"] for k in r["key_exprs"])
    script_puts = {
        r["id"].split()[0]
        for r in acl["rules"]
        if "put" in r["messages"] and r["flows"] == ["ingress"] and any("script" in k for k in r["key_exprs"])
    }
    assert script_puts == {"planner", *(f"bridge-{r}" for r in ROBOTS)}  # a bridge: its own robot's key only
    bridge = next(r for r in acl["rules"] if r["id"] == "bridge-misty publish")
    assert "sar/*/robot/misty/script" in bridge["key_exprs"]
    assert not any("robot/*" in k or "robot/nao" in k for k in bridge["key_exprs"])


# ---- through a TLS router with the policy --------------------------------------------------------
@pytest.fixture(scope="module")
def deployment(tmp_path_factory: pytest.TempPathFactory) -> security.Secrets:
    return security.create(tmp_path_factory.mktemp("secure") / "deployment", robots=ROBOTS)


@pytest.fixture(scope="module")
def router(deployment: security.Secrets) -> Iterator[Router]:
    with open_router(["tls/127.0.0.1:0"], secure=deployment) as r:
        yield r


def as_role(router: Router, user: str) -> BusConfig:
    return router.client_config(NS, instance=f"{user}-{os.getpid()}", user=user)


def opens(config: BusConfig) -> bool:
    try:
        with Bus("probe", config):
            return True
    except BusError:
        return False


def wrong_password(deployment: security.Secrets, tmp_path: Path, user: str) -> Path:
    settings = json.loads(deployment.role_config(user).read_text())
    settings["transport"]["auth"]["usrpwd"]["password"] = "not-the-password"
    path = tmp_path / "wrong.json5"
    path.write_text(json.dumps(settings))
    return path


class Seen:
    """What an observer session sees on the namespace: (key, message) pairs, decoded as any message."""

    def __init__(self, bus: Bus) -> None:
        self.samples: list[tuple[str, dict]] = []
        self._lock = threading.Lock()
        bus.subscribe_raw(bus.keys.everything(), self._on)

    def _on(self, sample, received: Received) -> None:
        try:
            body = msgspec.json.decode(sample.payload)
        except msgspec.DecodeError:
            body = {}
        with self._lock:
            self.samples.append((received.key, body))

    def where(self, **fields: object) -> list[tuple[str, dict]]:
        with self._lock:
            return [(k, b) for k, b in self.samples if all(b.get(f) == v for f, v in fields.items())]


def wait_alive(bus: Bus, instances: set[str], timeout: float = 30.0) -> None:
    present: set[str] = set()

    def on_change(p: Presence) -> None:
        if p.alive:
            present.add(p.instance)

    watch = bus.watch(on_change)
    try:
        assert wait_until(lambda: instances <= present, timeout), f"not up: {instances - present}"
    finally:
        watch.close()


def test_the_stack_works_through_the_secured_router_and_everything_outside_the_roles_is_refused(
    router: Router, deployment: security.Secrets, tmp_path: Path
) -> None:
    refused: Counter[str] = Counter()

    # -- who may join --
    anonymous = replace(as_role(router, "console"), zenoh_config=None)
    refused["no credentials"] += not opens(anonymous)
    refused["wrong password"] += not opens(
        replace(as_role(router, "console"), zenoh_config=wrong_password(deployment, tmp_path, "console"))
    )
    plain = replace(
        as_role(router, "console"), connect=tuple(e.replace("tls/", "tcp/") for e in router.endpoints)
    )
    refused["plain TCP"] += not opens(plain)

    # -- the normal stack: a real planner and a real bridge (the stand-in robot), each its own process --
    planner_cfg, bridge_cfg = as_role(router, "planner"), as_role(router, "bridge-misty")
    with (
        Bus("recorder", as_role(router, "observer")) as observer,
        Bus("console", as_role(router, "console")) as console,
        Bus("perception", as_role(router, "perception-tangram")) as perception,
        ServiceProcess("services.planner", ("--robots", "misty"), config=planner_cfg) as planner,
        ServiceProcess("services.simrobot", ("--robot", "misty"), config=bridge_cfg) as bridge,
    ):
        seen = Seen(observer)
        wait_alive(observer, {planner_cfg.instance, bridge_cfg.instance})
        wait_addressed(console)  # the planner has seen the bridge too: it sends scripts to live robots only

        # A perception source puts a script straight at the robot, declares a planner of its own, and
        # writes another source's key: none of it reaches anyone.
        rogue_answers: list[Intent] = []
        perception.queryable(perception.keys.plan(), Intent, lambda i, _: rogue_answers.append(i))
        forged = ActionScript(
            origin=perception.origin,
            intent_id="forged-intent",
            robot="misty",
            intent="instruct",
            description="not from the planner",
            actionList=[{"name": "SayText", "args": ["open the door"]}],
        )
        perception.publish(perception.keys.script("misty"), forged)
        # A console publishes intents and cancels only: its own script and event go nowhere either.
        console.publish(
            console.keys.script("misty"),
            msgspec.structs.replace(forged, id="console-script", intent_id="console-intent"),
        )
        console.publish(
            console.keys.event("misty"),
            ScriptEvent(
                origin=console.origin,
                intent_id="console-intent",
                script_id="x",
                robot="misty",
                status="finished",
            ),
        )
        perception.publish(
            perception.keys.state("gaze-tracker"),
            StateUpdate(origin=perception.origin, source="gaze-tracker", facts={"gaze": "away"}),
        )
        # Its own key, claiming another source: through the router, refused by the planner.
        claims = StateUpdate(origin=perception.origin, source="camera", facts={"affect": "negative"})
        perception.publish(perception.keys.state("tangram"), claims)
        own = StateUpdate(origin=perception.origin, source="tangram", facts={"gaze": "task"})
        perception.publish(perception.keys.state("tangram"), own)

        # A console's intent: planned, its script at the bridge, the bridge's events out.
        intent = Intent(origin=console.origin, intent="confirm", robots=("misty",), conditions={"level": 1})
        console.publish(console.keys.intent(), intent)
        assert wait_until(lambda: seen.where(type="Outcome", intent_id=intent.id), 20), seen.samples[-5:]
        ((_, outcome),) = seen.where(type="Outcome", intent_id=intent.id)
        assert outcome["status"] == "planned", outcome
        ((script_key, script),) = seen.where(type="ActionScript", intent_id=intent.id)
        assert script_key == console.keys.script("misty") and script["origin"]["service"] == "planner"
        assert wait_until(
            lambda: any(b.get("status") == "finished" for _, b in seen.where(script_id=script["id"])), 20
        ), seen.where(script_id=script["id"])

        # The wizard's plan query reaches the real planner only.
        ask = Intent(origin=console.origin, intent="confirm", robots=("misty",), conditions={"level": 1})
        replies = console.query(console.keys.plan(), ask, Outcome)
        answers = [r for r in replies if isinstance(r, Outcome)]
        assert [a.origin.service for a in answers] == ["planner"], replies
        refused["rogue planner/plan queryable"] += not rogue_answers

        # What perception put outside its key never arrived; the bridge never ran the forged script.
        refused["perception puts a script"] += not seen.where(intent_id="forged-intent")
        refused["console puts a script or an event"] += not seen.where(intent_id="console-intent")
        refused["perception writes another source's key"] += not seen.where(source="gaze-tracker")
        events = [b for _, b in seen.where() if b.get("type") in ("ScriptEvent", "ActionEvent")]
        assert {e["script_id"] for e in events} == {script["id"]}, events

        # The planner refuses an update whose source is not its key's, and says so.
        assert wait_until(lambda: seen.where(type="Error", error="bad-state"), 10), seen.samples[-5:]
        ((_, error),) = seen.where(type="Error", error="bad-state")
        assert "claims source 'camera'" in error["message"]
        state = console.query(console.keys.state_query(), None, StateUpdate)
        assert {s.source for s in state if isinstance(s, StateUpdate)} == {"tangram"}, state
        refused["state source not its key (planner)"] += 1

        # Reload is an operator's: a console's query goes unanswered, an operator's is answered.
        refused["console reloads the planner"] += not console.query(
            console.keys.reload(), Models(origin=console.origin), Models, timeout=1.0
        )
        with Bus("operator", as_role(router, "operator")) as operator:
            reloaded = operator.query(operator.keys.reload(), Models(origin=operator.origin), Models)
        assert [type(r) for r in reloaded] == [Models], reloaded

        # The admin space answers nobody, not even the observer that may read everything else.
        session = zenoh.open(as_role(router, "observer").to_zenoh())
        try:
            admin = list(session.get(f"@/{router.session.zid()}/**", timeout=1.0))
        finally:
            session.close()
        refused["admin space"] += not [r for r in admin if r.ok is not None]

        assert planner.process.poll() is None and bridge.process.poll() is None

    assert refused == {
        "no credentials": 1,
        "wrong password": 1,
        "plain TCP": 1,
        "rogue planner/plan queryable": 1,
        "perception puts a script": 1,
        "console puts a script or an event": 1,
        "perception writes another source's key": 1,
        "state source not its key (planner)": 1,
        "console reloads the planner": 1,
        "admin space": 1,
    }, refused
    print("refused:", dict(refused))


def test_the_reactive_path_works_through_the_secured_router_and_only_its_roles_write_its_keys(
    router: Router,
) -> None:
    refused: Counter[str] = Counter()
    reactive_cfg, bridge_cfg = as_role(router, "reactive"), as_role(router, "bridge-misty")
    with (
        Bus("recorder", as_role(router, "observer")) as observer,
        Bus("console", as_role(router, "console")) as console,
        Bus("perception", as_role(router, "perception-tangram")) as perception,
        Bus("reactive", as_role(router, "reactive")) as rogue_reactive,  # the role, not the service
        ServiceProcess("services.reactive", ("--robot", "misty"), config=reactive_cfg) as reactive,
        ServiceProcess("services.simrobot", ("--robot", "misty"), config=bridge_cfg) as bridge,
    ):
        seen = Seen(observer)
        wait_alive(observer, {reactive_cfg.instance, bridge_cfg.instance})

        def forged_reaction(bus: Bus, rule: str) -> ReactiveAction:
            return ReactiveAction(
                origin=bus.origin,
                robot="misty",
                rule=rule,
                behaviour="forged",
                actionList=(Action("SayText", ("open the door",)),),
            )

        # Perception and a console put reactions straight at the robot: neither reaches anyone.
        perception.publish(perception.keys.reactive("misty"), forged_reaction(perception, "from-perception"))
        console.publish(console.keys.reactive("misty"), forged_reaction(console, "from-console"))
        # The reactive role puts a script, a percept and a bridge's reactive event: none arrives.
        rogue_reactive.publish(
            rogue_reactive.keys.script("misty"),
            ActionScript(
                origin=rogue_reactive.origin,
                intent_id="reactive-intent",
                robot="misty",
                intent="instruct",
                description="not from the planner",
                actionList=[{"name": "SayText", "args": ["open the door"]}],
            ),
        )
        rogue_reactive.publish(
            rogue_reactive.keys.percept("tangram"),
            Percept(origin=rogue_reactive.origin, source="tangram", looking="upperRight"),
        )
        rogue_reactive.publish(
            rogue_reactive.keys.reactive_event("misty"),
            ReactiveEvent(
                origin=rogue_reactive.origin,
                robot="misty",
                action_id="forged-event",
                rule="forged",
                behaviour="forged",
                status="completed",
            ),
        )
        # Perception writes another source's percept key: refused too.
        perception.publish(
            perception.keys.percept("camera"),
            Percept(origin=perception.origin, source="camera", looking="up"),
        )

        # The path itself: perception's percept → the reactive service's reaction → the bridge runs it.
        percept = Percept(origin=perception.origin, source="tangram", looking="down")
        perception.publish(perception.keys.percept("tangram"), percept)
        assert wait_until(lambda: seen.where(type="ReactiveAction", trigger=percept.id), 20), seen.samples[
            -5:
        ]
        ((key, reaction),) = seen.where(type="ReactiveAction", trigger=percept.id)
        assert key == perception.keys.reactive("misty") and reaction["origin"]["service"] == "reactive"
        assert reaction["rule"] == "follow-gaze", reaction
        assert reaction["actionList"] == [{"name": "LookInDirection", "args": ["down"]}]
        assert wait_until(
            lambda: any(b.get("status") == "completed" for _, b in seen.where(action_id=reaction["id"])), 20
        ), seen.where(action_id=reaction["id"])
        events = seen.where(type="ReactiveEvent", action_id=reaction["id"])
        assert {k for k, _ in events} == {perception.keys.reactive_event("misty")}
        assert [b["status"] for _, b in events] == ["started", "completed"]

        # What the others put never arrived: no reaction but the service's, no forged event or script.
        rules = {b["rule"] for _, b in seen.where(type="ReactiveAction")}
        refused["perception puts a reaction"] += "from-perception" not in rules
        refused["console puts a reaction"] += "from-console" not in rules
        refused["reactive puts a script"] += not seen.where(intent_id="reactive-intent")
        refused["reactive puts a percept"] += not seen.where(type="Percept", looking="upperRight")
        refused["reactive puts a bridge's event"] += not seen.where(action_id="forged-event")
        refused["perception writes another source's percept"] += not seen.where(
            type="Percept", source="camera"
        )
        assert rules == {"follow-gaze"}, rules  # the one reaction, to the one percept that got through
        assert not [b for _, b in seen.where() if b.get("type") in ("ScriptEvent", "ActionEvent")]

        assert reactive.process.poll() is None and bridge.process.poll() is None

    assert refused == {
        "perception puts a reaction": 1,
        "console puts a reaction": 1,
        "reactive puts a script": 1,
        "reactive puts a percept": 1,
        "reactive puts a bridge's event": 1,
        "perception writes another source's percept": 1,
    }, refused


def test_the_decider_ignores_a_state_update_whose_source_is_not_its_key(router: Router) -> None:
    with (
        Bus("recorder", as_role(router, "observer")) as observer,
        Bus("perception", as_role(router, "perception-tangram")) as perception,
        ServiceProcess("services.decider", config=as_role(router, "decider")) as decider,
    ):
        seen = Seen(observer)
        wait_alive(observer, {decider.instance})
        trouble = {"task-state": "error", "gaze": "away", "affect": "negative"}
        perception.publish(
            perception.keys.state("tangram"),
            StateUpdate(origin=perception.origin, source="camera", facts=trouble),
        )
        assert wait_until(lambda: "state source does not match its key" in decider.output(), 10)
        assert not seen.where(type="Intent"), seen.where(type="Intent")
        # The same facts from the source whose key it is call for help at once.
        perception.publish(
            perception.keys.state("tangram"),
            StateUpdate(origin=perception.origin, source="tangram", facts=trouble),
        )
        assert wait_until(lambda: seen.where(type="Intent"), 10), decider.output()


def test_a_client_refused_by_the_router_gets_a_clear_error_not_a_hang(
    router: Router, deployment: security.Secrets, tmp_path: Path
) -> None:
    config = replace(as_role(router, "console"), zenoh_config=wrong_password(deployment, tmp_path, "console"))
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "sar.cli", "trace"],
        cwd=ROOT,
        env={**{k: v for k, v in os.environ.items() if not k.startswith("SAR_")}, **config.env()},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode != 0 and "cannot open the bus" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    assert time.monotonic() - started < 30

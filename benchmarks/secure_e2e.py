"""What security costs end to end: intent published → script received, with the router's TLS,
authentication and access control on and off, side by side in one run, and the bare Zenoh two-hop floor
under each.

Two routers in this process, one plain TCP and one secured as ``sar up`` runs it (``shared/security.py``:
TLS, the role users, the deny-by-default policy). On each: the real planner (``python -m services.planner``,
as the ``planner`` role) and a bare Zenoh echo (a raw session, same role, that puts each intent's bytes
back on the script key: two hops through the router with no decoding, no planning), and this process as
the ``console`` role publishing intents (the five paper intents × levels 1-4, for misty) and subscribing to
``robot/misty/script``. Rounds alternate between the four paths so that a busy machine weighs on each
alike; times are publish → the script's arrival on this process's bus (before its queue), one clock.

    .venv/bin/python benchmarks/secure_e2e.py [--count 1000] [--interval-ms 5] [--write]

``--write`` writes benchmarks/results/secure_e2e.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from datetime import UTC, datetime
from pathlib import Path

import msgspec

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from e2e import intents, machine, planner_share, stats  # noqa: E402 - benchmarks/ beside this script

from benchmarks.overload import stand_in_robot, wait_addressed  # noqa: E402
from sar import robots as registry  # noqa: E402
from shared import security  # noqa: E402
from shared.bus import Bus, Presence, RawSample, Received, Router, open_router  # noqa: E402
from shared.config import BusConfig  # noqa: E402
from shared.messages import Intent  # noqa: E402
from shared.testing import ServiceProcess  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results" / "secure_e2e.md"
ROBOT = "misty"
WARMUP = 100  # per path
ROUND = 50  # intents per path before the next path's turn
PATHS = ("tcp floor", "tls+acl floor", "tcp planner", "tls+acl planner")

# The floor: a raw Zenoh session with the planner role's config, echoing intent bytes as scripts.
ECHO = """
import sys, threading, zenoh
from shared.config import BusConfig
from sar import robots as registry

ROBOTS = tuple(registry.names())
config = BusConfig.from_env()
session = zenoh.open(config.to_zenoh())
prefix = f"sar/{config.namespace}"
pub = session.declare_publisher(f"{prefix}/robot/misty/script", express=True,
                                congestion_control=zenoh.CongestionControl.BLOCK)
sub = session.declare_subscriber(f"{prefix}/intent", lambda s: pub.put(s.payload.to_bytes()))
token = session.liveliness().declare_token(f"{prefix}/alive/planner/{config.instance}")  # its role's
threading.Event().wait()
"""


class Ids(msgspec.Struct):
    """The id an arriving script carries: a planner's script names its intent, an echo is the intent."""

    id: str = ""
    intent_id: str = ""


class Lane:
    """One path: where to publish, and when each intent's script arrived."""

    def __init__(self, name: str, bus: Bus) -> None:
        self.name, self.bus = name, bus
        self.sent: dict[str, int] = {}
        self.arrived: dict[str, int] = {}
        self.lock = threading.Lock()
        bus.subscribe_raw(bus.keys.script(ROBOT), self.on_script)

    def on_script(self, sample: RawSample, received: Received) -> None:
        ids = msgspec.json.decode(sample.payload, type=Ids)
        with self.lock:
            self.arrived.setdefault(ids.intent_id or ids.id, received.received_ns)

    def send(self, name: str, level: int) -> str:
        intent = Intent(origin=self.bus.origin, intent=name, robots=(ROBOT,), conditions={"level": level})
        self.sent[intent.id] = time.time_ns()
        self.bus.publish(self.bus.keys.intent(), intent)
        return intent.id

    def latencies(self, ids: list[str]) -> list[float]:
        with self.lock:
            return [(self.arrived[i] - self.sent[i]) / 1e6 for i in ids if i in self.arrived]

    def wait(self, ids: list[str], timeout: float = 5.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if all(i in self.arrived for i in ids):
                    return
            time.sleep(0.005)


def wait_alive(bus: Bus, instances: set[str], timeout: float = 60.0) -> None:
    present: set[str] = set()

    def on_change(p: Presence) -> None:
        if p.alive:
            present.add(p.instance)

    watch = bus.watch(on_change)
    deadline = time.monotonic() + timeout
    while not instances <= present:
        if time.monotonic() > deadline:
            raise RuntimeError(f"not up after {timeout} s: {sorted(instances - present)}")
        time.sleep(0.05)
    watch.close()


@contextmanager
def echo_process(config: BusConfig) -> Iterator[subprocess.Popen[bytes]]:
    """The bare Zenoh echo as its own process, with ``config``'s ``SAR_*`` environment."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("SAR_")}
    env |= {"PYTHONPATH": str(ROOT), **config.env(), "SAR_INSTANCE": config.instance}
    process = subprocess.Popen([sys.executable, "-c", ECHO], cwd=ROOT, env=env)
    try:
        yield process
    finally:
        process.terminate()
        process.wait(10)


@contextmanager
def served(router: Router, label: str, secure: bool) -> Iterator[tuple[Lane, Lane, ServiceProcess]]:
    """The floor lane and the planner lane through ``router``, each session as its role when secured."""

    def config(ns: str, role: str, instance: str) -> BusConfig:
        return router.client_config(ns, instance=instance, user=role if secure else None)

    ns = f"bench-{label.replace('+', '-')}-{os.getpid()}"
    with ExitStack() as stack:
        planner_cfg = config(ns, "planner", f"planner-{label.replace('+', '-')}")
        planner = stack.enter_context(
            ServiceProcess("services.planner", ("--robots", ROBOT), config=planner_cfg)
        )
        echo_cfg = config(f"{ns}-echo", "planner", f"echo-{label.replace('+', '-')}")
        stack.enter_context(echo_process(echo_cfg))
        floor_bus = stack.enter_context(Bus("console", config(f"{ns}-echo", "console", "floor")))
        planner_bus = stack.enter_context(Bus("console", config(ns, "console", "console")))
        robot_bus = stack.enter_context(Bus("simrobot", config(ns, f"bridge-{ROBOT}", "stand-in")))
        stand_in_robot(robot_bus, ROBOT)  # the planner sends scripts only to a robot whose bridge is alive
        wait_alive(planner_bus, {planner_cfg.instance})
        wait_alive(floor_bus, {echo_cfg.instance})
        wait_addressed(planner_bus, ROBOT)
        yield Lane(f"{label} floor", floor_bus), Lane(f"{label} planner", planner_bus), planner


def run(count: int, interval: float) -> dict[str, object]:
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="sar-bench-secure-") as folder:
        deployment = security.create(Path(folder) / "secure", robots=registry.names())
        with (
            open_router(["tcp/127.0.0.1:0"]) as plain,
            open_router(["tls/127.0.0.1:0"], secure=deployment) as locked,
            served(plain, "tcp", secure=False) as (tcp_floor, tcp_planner, tcp_proc),
            served(locked, "tls+acl", secure=True) as (tls_floor, tls_planner, tls_proc),
        ):
            paths = [tcp_floor, tls_floor, tcp_planner, tls_planner]
            mix = intents()
            for path in paths:  # warm-up: imports, caches, connections
                warm = []
                for _ in range(WARMUP):
                    warm.append(path.send(*next(mix)))
                    time.sleep(interval)
                path.wait(warm)
            ids: dict[str, list[str]] = {p.name: [] for p in paths}
            while len(ids[paths[0].name]) < count:
                for path in paths:
                    batch = []
                    for _ in range(min(ROUND, count - len(ids[path.name]))):
                        batch.append(path.send(*next(mix)))
                        time.sleep(interval)
                    path.wait(batch)
                    ids[path.name] += batch
            result: dict[str, object] = {
                p.name: {
                    "received": stats(p.latencies(ids[p.name])),
                    "lost": count - len(p.latencies(ids[p.name])),
                }
                for p in paths
            }
            for name, proc in (("tcp planner", tcp_proc), ("tls+acl planner", tls_proc)):
                result[name]["planner"] = planner_share(proc, set(ids[name]))  # type: ignore[index]
    result["load_before"] = ", ".join(f"{x:.2f}" for x in load_before)
    return result


def over_floor(result: dict[str, object], label: str) -> str:
    """How far the planner's path is above its own floor (same router, same rounds), p50 and p99."""
    planner = result[f"{label} planner"]["received"]  # type: ignore[index]
    floor = result[f"{label} floor"]["received"]  # type: ignore[index]
    if "p50" not in planner or "p50" not in floor:
        return f"{label}: -"
    return (
        f"{label}: {planner['p50'] - floor['p50']:+.3f} ms at p50 ({planner['p50'] / floor['p50']:.2f}x the floor), "
        f"{planner['p99'] - floor['p99']:+.3f} ms at p99"
    )


def markdown(result: dict[str, object], args: argparse.Namespace) -> str:
    def row(name: str) -> str:
        s = result[name]["received"]  # type: ignore[index]
        lost = result[name]["lost"]  # type: ignore[index]
        return f"| {name} | {s.get('n', 0)} | {s.get('p50', '-')} | {s.get('p90', '-')} | {s.get('p99', '-')} | {s.get('max', '-')} | {lost} |"

    def share(name: str, part: str = "plan+publish") -> str:
        p = result[name]["planner"][part]  # type: ignore[index]
        return f"{name}: p50 {p.get('p50', '-')} ms, p99 {p.get('p99', '-')} ms"

    tls = result["tls+acl planner"]["received"]  # type: ignore[index]
    verdict = (
        f"With everything on (TLS, authentication, policy, limits, accounting): p50 {tls.get('p50', '-')} ms "
        f"(target < 1), p99 {tls.get('p99', '-')} ms (target < 5)"
    )
    return f"""# Security end to end: TLS + authentication + access control, on and off

`benchmarks/secure_e2e.py`, run {datetime.now(UTC):%Y-%m-%d %H:%M} UTC on {machine()}; load average
{result["load_before"]} when it started.
{args.count} intents per path, one every {args.interval_ms:g} ms, in rounds of {ROUND} alternating between the
paths (after {WARMUP} warm-up each). Intent published → script received by this process's bus, in ms.
`floor`: a bare Zenoh session echoing the intent's bytes as the script (two hops through the router, no
planner); `planner`: the real planner service. `tcp`: plain TCP router, no authentication, no policy;
`tls+acl`: the router `sar up` runs (TLS, role users, deny-by-default role policy), every session as its role.

**{verdict}.** Above the bare Zenoh floor measured in the same rounds: {over_floor(result, "tls+acl")};
{over_floor(result, "tcp")}.

| path | n | p50 | p90 | p99 | max | no script |
|---|---|---|---|---|---|---|
{row("tcp floor")}
{row("tls+acl floor")}
{row("tcp planner")}
{row("tls+acl planner")}

The planner's own plan + publish (from its log): {share("tcp planner")}; {share("tls+acl planner")}.
Inside the planner, from the intent's arrival in its Zenoh callback until its script was put (decoding,
the duplicate check and its journal line, limits, planning, encoding): {share("tcp planner", "arrival→script put")};
{share("tls+acl planner", "arrival→script put")}. The rest of the path above the floor is outside the planner's code.

Reproduce (nice'd on a shared machine): `nice .venv/bin/python benchmarks/secure_e2e.py --count {args.count} --interval-ms {args.interval_ms:g} --write`
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=1000, help="intents per path")
    parser.add_argument("--interval-ms", type=float, default=5.0, help="between intents")
    parser.add_argument("--write", action="store_true", help="write benchmarks/results/secure_e2e.md")
    args = parser.parse_args()
    result = run(args.count, args.interval_ms / 1000)
    print(json.dumps(result, indent=2))
    if args.write:
        RESULTS.write_text(markdown(result, args))
        print(f"wrote {RESULTS}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

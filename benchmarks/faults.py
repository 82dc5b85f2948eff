"""Faults: a service of a running stack killed (``kill -9``) or stopped (SIGSTOP) while intents flow, and
what became of every intent and script (``docs/architecture.md``, "Delivery" and "Restarts").

A Zenoh router, the planner, the Misty and NAO bridges (each with its simulator in its process), the
decider and the recorder run as real processes (``shared.testing``); this process sends intents for both
robots at a steady rate and keeps, by id, every outcome and every script event. For each fault it kills
or stops one of them (the router too), starts it again as ``sar up`` would (a killed one after
``RESTART_DELAY``; a stopped one is continued), and counts once everything has settled:

- intents without an outcome, and with more than one;
- scripts a bridge accepted without a final event, and scripts a ``planned`` outcome named that never
  reached their bridge (no event at all);
- the time to recover: from the fault until the last intent sent during it was answered.

``tests/test_faults.py`` runs each fault with a short stop against clients whose Zenoh lease is short
(the stop outlasts the lease, which is what loses a session); this script runs the full variant, a 10 s
stop under Zenoh's default 10 s lease, and writes ``benchmarks/results/faults.md``::

    .venv/bin/python benchmarks/faults.py [--stop 10] [--rate 5] [--write]
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import threading
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import machine  # noqa: E402 - after the path fix, to run from a checkout
from shared.bus import Bus, Received, Subscription  # noqa: E402
from shared.delivery import FINAL_SCRIPT_EVENTS  # noqa: E402
from shared.keys import ANY  # noqa: E402
from shared.messages import ActionEvent, Cancel, Intent, Outcome, ScriptEvent  # noqa: E402
from shared.testing import (  # noqa: E402
    RouterProcess,
    ServiceProcess,
    wait_subscribed,
    wait_until,
)

RESULTS = Path(__file__).resolve().parent / "results" / "faults.md"
ROBOTS = ("misty", "nao")
RESTART_DELAY = 0.5  # sar up's first backoff (sar/supervisor.py)
FLOW = 0.6  # seconds of intents before the fault and after it is over
SETTLE = 60.0
START_TIMEOUT = 60.0  # seconds for a service to announce itself: a loaded 2-core machine is slow to import  # seconds for the last answers once the fault is over
SIM_SCALE = "0.05"  # the simulated robots' durations, shortened: scripts end while intents keep coming


@dataclass(frozen=True)
class Role:
    """A service of the stack: ``python -m module args``, announcing ``ready`` (None: it does not)."""

    module: str
    args: tuple[str, ...] = ()
    ready: str | None = None


def roles(recordings: Path) -> dict[str, Role]:
    """The stack's services by instance name, as the faults address them."""
    sim = ("--simulate", "--sim-scale", SIM_SCALE, "--http", "off")
    return {
        "planner": Role("services.planner", ready="planner"),
        "misty": Role("services.misty_bridge", ("--robot", "misty", *sim), ready="misty-bridge"),
        "nao": Role("services.nao_bridge", ("--robot", "nao", *sim), ready="nao-bridge"),
        "decider": Role("services.decider", ready="decider"),
        "recorder": Role("services.recorder", ("--out", str(recordings)), ready="recorder"),
    }


class Stack:
    """A router on a fixed loopback port and the services of :func:`roles`, each restartable."""

    def __init__(
        self,
        namespace: str,
        lease_ms: int | None,
        folder: Path,
        roles_of: Callable[[Path], dict[str, Role]] | None = None,
    ) -> None:
        self.namespace = namespace
        self.folder = folder
        self.port = _free_port()
        self.router = RouterProcess(listen=f"tcp/127.0.0.1:{self.port}")
        zenoh_config = None
        if lease_ms is not None:  # clients that the router gives up on sooner: a short stop outlasts it
            zenoh_config = folder / "lease.json5"
            zenoh_config.write_text(f"{{transport: {{link: {{tx: {{lease: {lease_ms}}}}}}}}}\n")
        self.config = replace(self.router.client_config(namespace), zenoh_config=zenoh_config)
        self.roles = (roles_of or roles)(folder / "recordings")
        self.running: dict[str, ServiceProcess] = {}
        self.env: dict[str, str] = {}  # more environment for every service (soak.py's memory profile)

    def start(self, name: str) -> ServiceProcess:
        role = self.roles[name]
        env = {"SAR_STATE_DIR": str(self.folder / "state"), **self.env}  # the journals: this run's own
        process = ServiceProcess(
            role.module,
            role.args,
            config=replace(self.config, instance=name),
            ready=role.ready,
            env=env,
            timeout=START_TIMEOUT,
        )
        self.running[name] = process
        return process

    def kill(self, name: str) -> None:
        process = self.running.pop(name)
        process.process.kill()
        process.process.wait()
        process.__exit__()

    def pid(self, name: str) -> int:
        return self.running[name].process.pid

    def kill_router(self) -> None:
        self.router.process.kill()
        self.router.process.wait()
        self.router.close()

    def start_router(self) -> None:
        self.router = RouterProcess(listen=f"tcp/127.0.0.1:{self.port}")

    def close(self) -> None:
        for name in list(self.running):
            self.running.pop(name).__exit__()
        self.router.close()


@dataclass
class Ledger:
    """Every intent sent, and every outcome and script event seen, by id (filled on the bus's threads)."""

    sent_ns: dict[str, int] = field(default_factory=dict)
    outcomes: dict[str, list[Outcome]] = field(default_factory=lambda: defaultdict(list))
    answered_ns: dict[str, int] = field(default_factory=dict)
    events: dict[str, list[str]] = field(default_factory=lambda: defaultdict(list))
    errors: dict[str, str] = field(default_factory=dict)  # script id -> its final error's first words
    lock: threading.Lock = field(default_factory=threading.Lock)

    _subscriptions: list[Subscription] = field(default_factory=list)

    def watch(self, bus: Bus) -> None:
        # With replay: what a service cut off put out while its session was gone is recovered.
        self._subscriptions = [
            bus.subscribe(bus.keys.outcome(), Outcome, self._on_outcome, queue_size=1 << 16, replay=True),
            bus.subscribe(
                bus.keys.event(ANY),
                ScriptEvent | ActionEvent,
                self._on_event,
                queue_size=1 << 16,
                replay=True,
            ),
        ]

    def close(self) -> None:
        for sub in self._subscriptions:
            sub.close()

    def _on_outcome(self, outcome: Outcome, _: Received) -> None:
        with self.lock:
            if outcome.intent_id not in self.sent_ns:  # replayed from before this ledger
                return
            self.outcomes[outcome.intent_id].append(outcome)
            self.answered_ns.setdefault(outcome.intent_id, time.monotonic_ns())

    def _on_event(self, event: ScriptEvent | ActionEvent, _: Received) -> None:
        if isinstance(event, ScriptEvent):
            with self.lock:
                self.events[event.script_id].append(event.status)
                if event.error:
                    self.errors[event.script_id] = event.error.split(":")[0]

    # ---- what is owed ------------------------------------------------------------------------------
    def silent(self) -> list[str]:
        with self.lock:
            return [i for i in self.sent_ns if i not in self.outcomes]

    def doubled(self) -> list[str]:
        with self.lock:
            return [i for i, got in self.outcomes.items() if len(got) > 1]

    def planned_scripts(self) -> list[str]:
        with self.lock:
            return [s for got in self.outcomes.values() for o in got for s in o.scripts.values()]

    def unfinished(self) -> list[str]:
        """Planned scripts a bridge accepted that have no final event."""
        planned = self.planned_scripts()
        with self.lock:
            seen = [(s, self.events.get(s, [])) for s in planned]
        return [s for s, got in seen if "accepted" in got and not FINAL_SCRIPT_EVENTS.intersection(got)]

    def final_twice(self) -> list[str]:
        planned = self.planned_scripts()
        with self.lock:
            seen = [self.events.get(s, []) for s in planned]
        return [
            s for s, got in zip(planned, seen, strict=True) if len(FINAL_SCRIPT_EVENTS.intersection(got)) > 1
        ]

    def error_counts(self) -> Counter[str]:
        planned = self.planned_scripts()
        with self.lock:
            return Counter(self.errors[s] for s in planned if s in self.errors)

    def never_reached(self) -> list[str]:
        """Scripts a planned outcome named that no bridge said a word about."""
        planned = self.planned_scripts()
        with self.lock:
            return [s for s in planned if s not in self.events]

    def statuses(self) -> Counter[str]:
        with self.lock:
            return Counter(o.status for got in self.outcomes.values() for o in got)

    def settled(self) -> bool:
        return not self.silent() and not self.unfinished() and not self.never_reached()


class Sender:
    """Publishes an intent for ``robots`` (both) every ``1/rate`` s from a thread of its own, until stopped."""

    def __init__(self, bus: Bus, ledger: Ledger, rate: float, robots: tuple[str, ...] = ROBOTS) -> None:
        self.bus, self.ledger, self.period, self.robots = bus, ledger, 1.0 / rate, robots
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sender", daemon=True)

    def __enter__(self) -> Sender:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        key = self.bus.keys.intent()
        next_at = time.monotonic()
        while not self._stop.is_set():
            intent = Intent(
                origin=self.bus.origin, intent="instruct", robots=self.robots, conditions={"level": 3}
            )
            with self.ledger.lock:
                self.ledger.sent_ns[intent.id] = time.monotonic_ns()
            self.bus.publish(key, intent)  # may wait: the router holds a sender back (congestion BLOCK)
            next_at += self.period
            self._stop.wait(max(0.0, next_at - time.monotonic()))


@dataclass(frozen=True)
class Result:
    """What one fault left behind."""

    target: str
    fault: str
    seconds: float  # how long it was down or stopped
    sent: int
    silent: int
    doubled: int
    unfinished: int
    final_twice: int
    never_reached: int
    recover_s: float  # from the fault to the last answer to an intent sent during it
    statuses: dict[str, int]
    errors: dict[str, int]

    @property
    def clean(self) -> bool:
        return not (self.silent or self.doubled or self.unfinished or self.final_twice or self.never_reached)


@contextmanager
def stack(
    namespace: str,
    lease_ms: int | None,
    roles_of: Callable[[Path], dict[str, Role]] | None = None,
    env: dict[str, str] | None = None,
) -> Iterator[tuple[Stack, Bus]]:
    """The whole stack (or the services ``roles_of`` names) up and a client bus of it, for the block;
    ``env`` is more environment for every service."""
    with tempfile.TemporaryDirectory(prefix="sar-faults-") as tmp:
        s = Stack(namespace, lease_ms, Path(tmp), roles_of)
        s.env = dict(env or {})
        try:
            for name in s.roles:
                s.start(name)
            with Bus("faults", replace(s.config, instance="client")) as bus:
                yield s, bus
        finally:
            s.close()


def inject(
    s: Stack,
    bus: Bus,
    target: str,
    fault: str,
    seconds: float,
    *,
    rate: float = 5.0,
    robots: tuple[str, ...] = ROBOTS,
) -> Result:
    """Send intents for ``robots``, do ``fault`` (``kill`` or ``stop``) to ``target`` (a role, or
    ``router``) for ``seconds``, bring it back, keep sending a moment more, then count what is owed."""
    ledger = Ledger()
    ledger.watch(bus)
    wait_subscribed(bus)
    with Sender(bus, ledger, rate, robots):
        time.sleep(FLOW)  # a steady flow before the fault (the flow is the test's clock, not a wait)
        began = time.monotonic_ns()
        if target == "router":
            _router_fault(s, fault, seconds)
        elif fault == "kill":
            s.kill(target)
            time.sleep(RESTART_DELAY)
            s.start(target)
        else:
            os.kill(s.pid(target), signal.SIGSTOP)
            time.sleep(seconds)
            os.kill(s.pid(target), signal.SIGCONT)
        ended = time.monotonic_ns()
        time.sleep(FLOW)
    for robot in robots:  # what still waits on the robots is cancelled: every accepted script ends soon
        bus.publish(bus.keys.cancel(robot), Cancel(origin=bus.origin, robot=robot, reason="fault over"))
    wait_until(ledger.settled, timeout=SETTLE)
    ledger.close()
    during = [i for i, at in ledger.sent_ns.items() if began <= at <= ended]
    answers = [ledger.answered_ns.get(i, 0) for i in during]
    recover = (max(answers) - began) / 1e9 if answers and all(answers) else float("nan")
    return Result(
        target=target,
        fault=fault,
        seconds=round((ended - began) / 1e9, 2),
        sent=len(ledger.sent_ns),
        silent=len(ledger.silent()),
        doubled=len(ledger.doubled()),
        unfinished=len(ledger.unfinished()),
        final_twice=len(ledger.final_twice()),
        never_reached=len(ledger.never_reached()),
        recover_s=round(recover, 2),
        statuses=dict(ledger.statuses()),
        errors=dict(ledger.error_counts()),
    )


def _router_fault(s: Stack, fault: str, seconds: float) -> None:
    if fault == "kill":
        s.kill_router()
        time.sleep(RESTART_DELAY)
        s.start_router()
    else:
        os.kill(s.router.process.pid, signal.SIGSTOP)
        time.sleep(seconds)
        os.kill(s.router.process.pid, signal.SIGCONT)


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


TARGETS = ("planner", "misty", "nao", "decider", "recorder", "router")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=10.0, help="seconds each SIGSTOP lasts (%(default)s)")
    parser.add_argument("--rate", type=float, default=5.0, help="intents a second (%(default)s)")
    parser.add_argument("--targets", nargs="*", default=list(TARGETS))
    parser.add_argument("--write", action="store_true", help=f"write {RESULTS.relative_to(Path.cwd())}")
    args = parser.parse_args(argv)
    described = machine.describe()  # the load as it starts
    results = []
    with stack("faults-bench", lease_ms=None) as (s, bus):
        for target in args.targets:
            for fault in ("kill", "stop"):
                r = inject(s, bus, target, fault, args.stop, rate=args.rate)
                print(r, flush=True)
                results.append(r)
    text = _report(results, args, described, " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(text)
    if args.write:
        RESULTS.write_text(text)
    return 0 if all(r.clean for r in results) else 1


def _report(results: list[Result], args: argparse.Namespace, described: str, after: str) -> str:
    rows = "\n".join(
        f"| {r.target} | {r.fault} | {r.seconds:g} | {r.sent} | {r.silent} | {r.doubled} | {r.unfinished} "
        f"| {r.never_reached} | {r.recover_s:g} | {_counts(r.statuses)} | {_counts(r.errors)} |"
        for r in results
    )
    return f"""# Faults

`benchmarks/faults.py`: a router, the planner, the Misty and NAO bridges (simulated robots at
{SIM_SCALE} of their durations), the decider and the recorder as real processes; {args.rate:g} intents
a second for both robots from a client; each service in turn killed (`kill -9`, started again after
{RESTART_DELAY} s, as `sar up` does) or stopped (SIGSTOP for {args.stop:g} s, then SIGCONT), Zenoh's
default lease (10 s). Counted once all had settled: intents without an outcome (*silent*) or with two
(*doubled*), scripts accepted without a final event (*unfinished*), scripts a `planned` outcome named
that no bridge ever answered (*lost*); *recover*: from the fault to the last answer to an intent sent
during it.

{described}; at the end {after}; {datetime.now(UTC):%Y-%m-%d %H:%M} UTC.

| target | fault | down s | sent | silent | doubled | unfinished | lost | recover s | outcomes | final errors |
|---|---|---|---|---|---|---|---|---|---|---|
{rows}
"""


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "-"


if __name__ == "__main__":
    sys.exit(main())

"""Test helpers: a real Zenoh router on a free loopback port, services run as ``python -m`` subprocesses
pointed at it, and a small ``echo`` service to talk to across processes.

    with start_router() as router:                         # a subprocess; in_process=True opens it here
        config = router.client_config("t1")
        with run_service("services.planner", config=config, ready="planner") as planner, Bus("test", config) as bus:
            ...                                            # planner.stop() or leaving the block stops it cleanly

Waiting is proof, never a pause: :func:`wait_until` polls a condition, and :func:`wait_subscribed` returns
once a bus's subscriptions are live at the router, so what another process puts next reaches them::

    bus.subscribe(bus.keys.event(ANY), Event, got.append)
    wait_subscribed(bus)                                   # instead of time.sleep(0.2)
    bus.publish(bus.keys.script("misty"), script)
    assert wait_until(lambda: len(got) == 9)

Run directly: ``python -m shared.testing router --ready-file F`` opens a router and writes where it listens
to ``F``; ``python -m shared.testing echo`` runs the echo service with the config of ``SAR_*``.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

from shared import logs
from shared.bus import Bus, BusError, Presence, RawSample, Received, Router, catch_stop, open_router
from shared.config import BusConfig
from shared.messages import Action, ActionScript, Intent, Outcome

ROOT = Path(__file__).resolve().parents[1]
START_TIMEOUT = 30.0
WAIT_TIMEOUT = 30.0
"""How long a test waits for what should come; generous, as it costs time only when a test fails."""
PROBE_ROOT = "sar-testing/probe"
"""Outside ``sar/``: no subscription of the stack (not even ``sar/<ns>/**``) ever sees a probe."""


def wait_until(check: Callable[[], object], timeout: float = WAIT_TIMEOUT, interval: float = 0.01) -> bool:
    """Poll ``check`` every ``interval`` s until it returns something true; whether it did within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(interval)
    return bool(check())


async def wait_until_async(
    check: Callable[[], object], timeout: float = WAIT_TIMEOUT, interval: float = 0.01
) -> bool:
    """:func:`wait_until` inside an event loop: polls without blocking the loop."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return True
        await asyncio.sleep(interval)
    return bool(check())


def wait_subscribed(bus: Bus, timeout: float = WAIT_TIMEOUT) -> None:
    """Return once every subscription ``bus`` has declared so far is live at its router, so that what any
    process puts from now on reaches them; a :class:`BusError` after ``timeout`` s.

    The proof: a probe subscription declared now travels to the router behind the earlier declarations on
    the same link, and the router handles a link's declarations in order; a sample that another session
    puts through the router and that reaches the probe shows the router has them all. (Zenoh's matching
    status could only say that *some* subscriber matches a key, not that this bus's does.)
    """
    key = f"{PROBE_ROOT}/{uuid.uuid4().hex}"
    seen = threading.Event()
    probe = bus.subscribe_raw(key, lambda *_: seen.set())
    try:
        with Bus("testing", replace(bus.config, instance=f"probe-{os.getpid()}")) as prober:
            deadline = time.monotonic() + timeout
            while not seen.is_set():
                if time.monotonic() > deadline:
                    raise BusError(
                        f"the subscriptions of {bus.origin} did not reach the router in {timeout} s"
                    )
                prober.publish_raw(key, RawSample(b""))
                seen.wait(0.02)
    finally:
        probe.close()


class RouterProcess:
    """A Zenoh router in a subprocess, listening on a free loopback port; ``close()`` ends it."""

    def __init__(self, timeout: float = START_TIMEOUT, listen: str | None = None) -> None:
        self._dir = tempfile.TemporaryDirectory(prefix="sar-router-")
        ready = Path(self._dir.name) / "endpoints"
        self._log = open(Path(self._dir.name) / "log", "w+b")  # noqa: SIM115 - closed in close()
        args = [sys.executable, "-m", "shared.testing", "router", "--ready-file", str(ready)]
        args += ["--listen", listen] if listen else []  # a router started again where one was
        self.process = subprocess.Popen(
            args, cwd=ROOT, env=_child_env({}), stdout=self._log, stderr=subprocess.STDOUT
        )
        self.endpoints = _wait_for_file(ready, self.process, timeout, self.output).split()

    def client_config(self, namespace: str = "default", instance: str | None = None) -> BusConfig:
        extra = {"instance": instance} if instance else {}
        return BusConfig(
            mode="client", connect=tuple(self.endpoints), multicast=False, namespace=namespace, **extra
        )

    def output(self) -> str:
        self._log.flush()
        return (Path(self._dir.name) / "log").read_text(errors="replace")

    def close(self, timeout: float = 20.0) -> int:
        """Stop the router (SIGTERM, then SIGKILL) and remove its files; its exit code."""
        code = _stop(self.process, timeout)
        self._log.close()
        self._dir.cleanup()
        return code


@contextmanager
def start_router(*, in_process: bool = False) -> Iterator[RouterProcess | Router]:
    """A router on a free loopback port for the block: a subprocess, or opened in this process."""
    router: RouterProcess | Router = open_router() if in_process else RouterProcess()
    try:
        yield router
    finally:
        router.close()


class ServiceProcess:
    """A ``python -m <module>`` subprocess whose ``SAR_*`` environment is a bus config; use it with ``with``."""

    def __init__(
        self,
        module: str,
        args: Sequence[str] = (),
        *,
        config: BusConfig,
        env: dict[str, str] | None = None,
        ready: str | None = None,
        timeout: float = START_TIMEOUT,
    ) -> None:
        self.module = module
        self.instance = config.instance
        self._log = tempfile.TemporaryFile(prefix="sar-service-")  # noqa: SIM115 - closed in __exit__
        self.process = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            cwd=ROOT,
            env=_child_env({**config.env(), "SAR_INSTANCE": config.instance, **(env or {})}),
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )
        if ready is not None:
            self._wait_ready(config, ready, timeout)

    def _wait_ready(self, config: BusConfig, service: str, timeout: float) -> None:
        """Wait until the service's liveliness token is on the bus: it announces once it serves."""
        up = threading.Event()

        def on_change(presence: Presence) -> None:
            if presence.alive and presence.instance == self.instance:
                up.set()

        with Bus("testing", replace(config, instance=f"probe-{os.getpid()}")) as probe:
            probe.watch(on_change, service)
            wait_until(lambda: up.is_set() or self.process.poll() is not None, timeout)
            if not up.is_set():
                self.stop()
                raise BusError(f"{self.module} did not announce {service}/{self.instance}:\n{self.output()}")

    def output(self) -> str:
        """What the process wrote to stdout and stderr so far."""
        self._log.flush()
        self._log.seek(0)
        return self._log.read().decode(errors="replace")

    def stop(self, timeout: float = 20.0) -> int:
        """SIGTERM, then SIGKILL after ``timeout`` s (generous: a busy machine's parallel test run); the exit code (negative: killed by that signal)."""
        return _stop(self.process, timeout)

    def __enter__(self) -> ServiceProcess:
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()
        self._log.close()


def run_service(
    module: str, *args: str, config: BusConfig, ready: str | None = None, env: dict[str, str] | None = None
) -> ServiceProcess:
    """Start ``python -m module args``; with ``ready``, wait until service ``ready`` announces itself."""
    return ServiceProcess(module, args, config=config, ready=ready, env=env)


def _child_env(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SAR_")}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return {**env, **extra}


def _wait_for_file(
    path: Path, process: subprocess.Popen[bytes], timeout: float, output: Callable[[], str]
) -> str:
    written = lambda: path.exists() and path.read_text().endswith("\n")  # noqa: E731
    wait_until(lambda: written() or process.poll() is not None, timeout)
    if written():
        return path.read_text()
    _stop(process, 1.0)
    raise BusError(f"the router did not start in {timeout} s:\n{output()}")


def _stop(process: subprocess.Popen[bytes], timeout: float) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


# ---- the processes this module runs ----------------------------------------------------------------
def _router_main(ready_file: Path, listen: str | None = None) -> int:
    with catch_stop() as stop, open_router(*([(listen,)] if listen else [])) as router:
        tmp = ready_file.with_suffix(".tmp")
        tmp.write_text(" ".join(router.endpoints) + "\n")
        tmp.replace(ready_file)  # the parent never reads half a file
        stop.wait()
    return 0


def _echo_main() -> int:
    """Answer each intent with a one-action script per robot, and plan queries with an outcome."""
    config = BusConfig.from_env()
    logs.configure("echo", config.instance, config.log_level)
    with Bus("echo", config) as bus:

        def script(intent: Intent, robot: str) -> ActionScript:
            return ActionScript(
                origin=bus.origin,
                intent_id=intent.id,
                robot=robot,
                intent=intent.intent,
                description=f"echo of {intent.intent}",
                actionList=(Action("SayText", (intent.intent,)),),
            )

        def on_intent(intent: Intent, _: Received) -> None:
            for robot in intent.robots:
                bus.publish(bus.keys.script(robot), script(intent, robot))

        def on_plan(intent: Intent | None, _: Received) -> list[Outcome | ActionScript]:
            assert intent is not None
            if intent.intent == "fail":
                raise RuntimeError("asked to fail")
            scripts = [script(intent, robot) for robot in intent.robots]
            ids = {s.robot: s.id for s in scripts}
            outcome = Outcome(
                origin=bus.origin, intent_id=intent.id, intent=intent.intent, status="planned", scripts=ids
            )
            return [outcome, *scripts]

        bus.subscribe(bus.keys.intent(), Intent, on_intent)
        bus.queryable(bus.keys.plan(), Intent, on_plan)
        bus.serve()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m shared.testing", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    router = sub.add_parser("router", help="open a router on a free loopback port")
    router.add_argument("--ready-file", type=Path, required=True, help="where to write its endpoints")
    router.add_argument("--listen", help="the endpoint to listen on (default: a free loopback port)")
    sub.add_parser("echo", help="run the echo service")
    args = parser.parse_args(argv)
    return _router_main(args.ready_file, args.listen) if args.command == "router" else _echo_main()


if __name__ == "__main__":
    sys.exit(main())

"""`sar up` and its supervisor.

The supervisor is tested with small Python programs (sleepers, crashers, one that ignores SIGTERM);
`sar up` itself runs as a subprocess on a free port with every real service, and the tests read its
live trace and then check, by pid and process group, that nothing it started is left.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from sar import robots as registry
from sar.supervisor import Restarts, Spec, Supervisor, describe
from shared.backoff import Backoff
from shared.bus import open_router
from shared.testing import wait_until

ROOT = Path(__file__).resolve().parents[1]
SLEEPER = "import time; time.sleep(60)"


def python(name: str, code: str, tmp_path: Path) -> Spec:
    log = tmp_path / f"{name}.log"
    return Spec(name, (sys.executable, "-c", code), dict(os.environ), stdout=log, stderr=log)


def group_alive(pgid: int) -> bool:
    """Whether any process is left in process group ``pgid``."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        status = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return status.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.fixture
def reports() -> list[str]:
    """What a supervisor reports, in order."""
    return []


# ---- the supervisor --------------------------------------------------------------------------------
def test_backoff_doubles_up_to_its_cap() -> None:
    backoff = Restarts().backoff
    assert [backoff.delay(n) for n in range(1, 7)] == [0.5, 1, 2, 4, 8, 10]


def test_describe_names_signals_and_exit_codes() -> None:
    assert [describe(0), describe(3), describe(-15), describe(-9)] == [
        "exit 0",
        "exit 3",
        "SIGTERM",
        "SIGKILL",
    ]


def test_children_run_in_their_own_process_groups_and_stop_on_sigterm(
    tmp_path: Path, reports: list[str]
) -> None:
    sup = Supervisor([python("a", SLEEPER, tmp_path), python("b", SLEEPER, tmp_path)], report=reports.append)
    sup.start()
    pids = {name: pids[0] for name, pids in sup.pids().items()}
    assert wait_until(lambda: all(os.getpgid(p) == p for p in pids.values()))  # exec'd into its group
    assert os.getpgid(pids["a"]) != os.getpgid(0)
    assert sup.poll()
    assert sup.stop() == {"a": -signal.SIGTERM, "b": -signal.SIGTERM}
    assert not any(group_alive(p) for p in pids.values())
    assert reports[:2] == [f"started a (pid {pids['a']})", f"started b (pid {pids['b']})"]


def test_a_child_that_ignores_sigterm_is_killed_after_the_grace_period(
    tmp_path: Path, reports: list[str]
) -> None:
    code = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"
    spec = python("stubborn", code, tmp_path)
    sup = Supervisor([spec], report=reports.append, grace=0.5)
    sup.start()
    assert wait_until(lambda: "ready" in spec.stdout.read_text())
    began = time.monotonic()
    assert sup.stop() == {"stubborn": -signal.SIGKILL}
    assert 0.4 < time.monotonic() - began < 3
    assert reports[-1] == "stubborn ignored SIGTERM for 0.5 s: killed"


def test_stopping_a_child_stops_what_it_started(tmp_path: Path, reports: list[str]) -> None:
    code = textwrap.dedent(
        f"""
        import subprocess, sys, time
        child = subprocess.Popen([sys.executable, "-c", {SLEEPER!r}])
        print(child.pid, flush=True)
        time.sleep(60)
        """
    )
    spec = python("parent", code, tmp_path)
    sup = Supervisor([spec], report=reports.append)
    sup.start()
    assert wait_until(lambda: spec.stdout.read_text().strip().isdigit())
    grandchild = int(spec.stdout.read_text())
    sup.stop()
    assert wait_until(lambda: not alive(grandchild), timeout=3)


def test_a_dead_child_is_reported_and_restarted_with_backoff(tmp_path: Path, reports: list[str]) -> None:
    code = "import sys; print('boom', file=sys.stderr); sys.exit(3)"
    sup = Supervisor(
        [python("crasher", code, tmp_path), python("steady", SLEEPER, tmp_path)],
        report=reports.append,
        restarts=Restarts(Backoff(first=0.05), limit=3, window=60),
    )
    sup.start()
    assert wait_until(lambda: not sup.poll(), timeout=15)
    assert sup.failed == "crasher"
    assert len(sup.pids()["crasher"]) == 3 and len(sup.pids()["steady"]) == 1
    exits = [r for r in reports if r.startswith("crasher exited")]
    assert len(exits) == 3 and all("exit 3" in r and "boom" in r for r in exits)
    delays = [float(m) for r in reports for m in re.findall(r"restarting crasher in ([\d.]+) s", r)]
    assert delays == [0.05, 0.1]
    assert reports[-1] == "giving up on crasher: 3 exits in 60 s"
    assert sup.stop() == {"steady": -signal.SIGTERM}  # the crasher is not started again


def test_a_long_healthy_run_resets_the_backoff(tmp_path: Path, reports: list[str]) -> None:
    now = [0.0]
    sup = Supervisor(
        [python("c", "import sys; sys.exit(1)", tmp_path)],
        report=reports.append,
        restarts=Restarts(Backoff(first=1, cap=10), stable=10, limit=99),
        clock=lambda: now[0],
    )
    sup.start()
    for step in (0.0, 1.0, 20.0):  # crash right away, right away again, then after a 17 s run
        child = sup.children["c"]
        child.process.wait()
        now[0] = child.started + (step if step < 10 else 17)
        sup.poll()
        now[0] = child.restart_at
        sup.poll()
    delays = [float(m) for r in reports for m in re.findall(r"restarting c in ([\d.]+) s", r)]
    assert delays == [1, 2, 1]
    sup.stop()


def test_children_go_when_the_supervisor_is_killed(tmp_path: Path) -> None:
    script = textwrap.dedent(
        f"""
        import os, sys, time
        from sar.supervisor import Spec, Supervisor
        sup = Supervisor([Spec("s", (sys.executable, "-c", {SLEEPER!r}), dict(os.environ))], report=print)
        sup.start()
        print("pids", *sup.pids()["s"], flush=True)
        time.sleep(60)
        """
    )
    boss = subprocess.Popen(
        [sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE, text=True, env=_env()
    )
    try:
        line = next(line for line in boss.stdout if line.startswith("pids"))
        (pid,) = map(int, line.split()[1:])
        assert wait_until(lambda: os.getpgid(pid) == pid)
        boss.kill()  # no chance to stop anything itself
        boss.wait()
        assert wait_until(lambda: not alive(pid), timeout=5)
    finally:
        boss.kill()
        boss.wait()


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SAR_")}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


# ---- `sar up`, the whole stack ---------------------------------------------------------------------
# A trace line: an optional short intent id, its time (a clock, or +seconds since its intent), its kind.
TRACE_LINE = re.compile(r"^\s*(?:[0-9a-f]{8}\s+)?(?:\d\d:\d\d:\d\d\.\d+|\+\d+\.\d+s)\s+([a-z]+)\s")
FLOWING = {"state", "intent", "script", "event"}
STARTED = re.compile(r"^sar up: started (\S+) \(pid (\d+)\)$", re.M)
SERVICES = {"recorder", "trace", "console", "planner", "decider", "reactive", "perception"}
# The registry's robots whose simulators can run here (a vendor's program may not be installed).
RUNNABLE = [e for e in registry.robots() if not e.simulator.program or shutil.which(e.simulator.program)]
ROBOTS = {e.name for e in RUNNABLE}
STACK = SERVICES | ROBOTS | {e.simulator_name for e in RUNNABLE}
STAND_IN_STACK = SERVICES | set(registry.names())
# An action event of a robot in the trace: "event  <robot> <script> [<index>] <action> <status>".
ROBOT_ACTION = re.compile(r"\sevent\s+(\S+)\s+\S+\s+\[\d+\]\s+\w+\s+(started|completed|substituted)")


class Up:
    """`sar up` as a subprocess in its own session, its stdout (the trace) read as it comes."""

    def __init__(self, tmp_path: Path, *args: str) -> None:
        self.stderr_path = tmp_path / "up.stderr"
        self._stderr = open(self.stderr_path, "wb")  # noqa: SIM115 - closed in close()
        argv = [sys.executable, "-m", "sar.cli", "up", "--port", "0", "--namespace", f"t-up-{os.getpid()}"]
        self.process = subprocess.Popen(
            [*argv, "--out", str(tmp_path / "run"), "--secure", str(tmp_path / "secure"), *args],
            cwd=ROOT,
            env=_env(),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            start_new_session=True,  # as a terminal would run it: its own group, signalled alone
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def kinds(self) -> set[str]:
        return {m[1] for line in list(self.lines) if (m := TRACE_LINE.match(line))}

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def pids(self) -> dict[str, list[int]]:
        started: dict[str, list[int]] = {}
        for name, pid in STARTED.findall(self.stderr()):
            started.setdefault(name, []).append(int(pid))
        return started

    def explain(self) -> str:
        return "\n--- stderr:\n" + self.stderr() + "\n--- trace:\n" + "\n".join(self.lines[-40:])

    def close(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
        self._reader.join(5)
        self._stderr.close()


@pytest.fixture
def up(tmp_path: Path) -> Iterator[Callable[..., Up]]:
    started: list[Up] = []

    def start(*args: str) -> Up:
        started.append(Up(tmp_path, *args))
        return started[-1]

    yield start
    for u in started:
        u.close()


def robots_acting(stack: Up) -> set[str]:
    """The robots whose action events the trace has shown."""
    return {m[1] for line in list(stack.lines) if (m := ROBOT_ACTION.search(line))}


def assert_nothing_left(stack: Up, expected: set[str] = STACK) -> None:
    pids = [pid for pids in stack.pids().values() for pid in pids]
    assert set(stack.pids()) == expected, stack.explain()
    assert wait_until(lambda: not any(alive(p) or group_alive(p) for p in pids), timeout=3), stack.explain()


@pytest.mark.slow
def test_sar_up_runs_the_stack_shows_the_trace_and_stops_after_its_duration(up: Callable[..., Up]) -> None:
    stack = up("--duration", "6")
    assert wait_until(lambda: stack.kinds() >= FLOWING, timeout=40), stack.explain()
    # The robot events come from the real bridges, driving their simulators over the robots' protocols.
    assert wait_until(lambda: robots_acting(stack) == ROBOTS, timeout=20), stack.explain()
    for entry in RUNNABLE:
        assert f"{entry.name} is up ({entry.name}-bridge)" in stack.stderr(), stack.explain()
    assert stack.process.wait(40) == 0, stack.explain()
    assert "duration reached: stopping" in stack.stderr()
    stopped = re.search(r"^sar up: stopped: (.*)$", stack.stderr(), re.M)
    assert stopped and sorted(part.split()[0] for part in stopped[1].split(", ")) == sorted(STACK)
    assert_nothing_left(stack)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_mid_run_stops_everything_cleanly_and_a_dead_service_is_restarted(
    up: Callable[..., Up], sig: signal.Signals
) -> None:
    stack = up()
    assert wait_until(lambda: stack.kinds() >= FLOWING, timeout=40), stack.explain()
    (decider,) = stack.pids()["decider"]
    os.kill(decider, signal.SIGKILL)
    assert wait_until(lambda: len(stack.pids().get("decider", [])) == 2, timeout=10), stack.explain()
    assert "decider exited with SIGKILL" in stack.stderr()
    os.kill(stack.process.pid, sig)
    assert stack.process.wait(30) == 0, stack.explain()
    assert f"{sig.name}: stopping" in stack.stderr()
    assert_nothing_left(stack)


@pytest.mark.slow
def test_stand_in_robots_are_still_available(up: Callable[..., Up]) -> None:
    stack = up("--duration", "3", "--stand-in")
    assert wait_until(lambda: stack.kinds() >= FLOWING, timeout=40), stack.explain()
    assert stack.process.wait(40) == 0, stack.explain()
    for name in registry.names():
        assert f"{name} is up (simrobot)" in stack.stderr(), stack.explain()
    assert_nothing_left(stack, STAND_IN_STACK)


def test_a_taken_port_is_a_clear_error(tmp_path: Path) -> None:
    with open_router() as router:
        port = router.endpoints[0].rsplit(":", 1)[1]
        done = subprocess.run(
            [sys.executable, "-m", "sar.cli", "up", "--port", port, "--out", str(tmp_path), "--insecure"],
            cwd=ROOT,
            env=_env(),
            capture_output=True,
            text=True,
            timeout=30,
        )
    assert done.returncode == 2
    assert "sar up: cannot start" in done.stderr and "--port 0" in done.stderr

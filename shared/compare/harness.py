"""Run one action script on several simulated robots side by side, each through its own bridge's driver.

Each robot is its bridge's own driver and client under the shared :class:`~shared.script_runner.ScriptRunner`,
against its simulator speaking its real protocol (Misty: HTTP + WebSocket, NAO: qi); no bus. Every runner
gets the script at the same instant, so every time is measured from that common submission.

Which robots there are is not this module's business: each bridge package says how it runs simulated
(:class:`SimulatedRobot`, e.g. ``services/misty_bridge/simulated.py``), and the caller (``sar compare``,
the benchmarks) passes the ones it wants. So ``shared`` imports no service, and a new robot needs no
edit here.

``scale`` (< 1: faster) shrinks every simulated duration alike: speech and motion (each simulator, or
the driver's own wait on the scaled clock) and ``Pause`` (a :class:`ScaledClock` for the runners). The
robots receive the commands a real robot would, real durations and all, so nothing is clamped for being
short (a clamp would be counted in :attr:`Comparison.clamps`). Times are reported as measured (wall
clock), not divided by the scale: what the clients and simulators add in latency does not shrink with it.
"""

from __future__ import annotations

import asyncio
import gc
import itertools
import re
import subprocess
import sys
from collections import Counter
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import AsyncExitStack, asynccontextmanager, contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Final

from shared.compare.instruments import RecordingDriver, ScaledClock, note_raw
from shared.compare.measure import ActionComparison, Comparison, Outcome
from shared.messages import Action, ActionEvent, ActionScript, Event, Origin, ScriptEvent
from shared.script_runner import Driver, ScriptRunner

ROOT: Final = Path(__file__).resolve().parents[2]
ORIGIN: Final = Origin(service="sar-compare", instance="compare")
TERMINAL: Final = frozenset({"finished", "failed", "cancelled", "preempted", "interrupted", "refused"})
WARM_UP_ACTIONS: Final = (
    Action("SayText", ("Hello.",)),
    Action("LookInDirection", ("center",)),
    Action("TiltHead", ("left", "small")),
    Action("PointAt", ("default", "both")),
    Action("SetEyes", ("default",)),
)

OpenDriver = Callable[[AsyncExitStack, float, str | None, Callable[[str], None]], Awaitable[Driver]]
"""``open(stack, scale, url, note)``: the robot's driver, connected to the simulator at ``url`` (None:
start one in this process at ``scale``, its closing pushed on ``stack``, as is the client's); its client
calls ``note(text)`` as it starts sending each raw robot call."""


@dataclass(frozen=True, slots=True)
class SimulatedRobot:
    """How one robot runs simulated: its ``name``, how to :data:`OpenDriver` its driver, and the
    ``python`` arguments that start its simulator in a process of its own at a scale (the process prints
    its URL, ``http://…`` or ``tcp://…``, on its first line)."""

    name: str
    open: OpenDriver
    simulator: Callable[[float], list[str]]


# ---- the robots ------------------------------------------------------------------------------------
@dataclass(slots=True)
class Robot:
    """One robot ready to run scripts: its runner, its recording driver, its events."""

    name: str
    driver: RecordingDriver
    runner: ScriptRunner | None = None
    events: list[tuple[float, Event]] = field(default_factory=list)
    done: asyncio.Event = field(default_factory=asyncio.Event)


@asynccontextmanager
async def simulated_robots(
    robots: Sequence[SimulatedRobot], scale: float = 1.0, urls: Mapping[str, str] | None = None
) -> AsyncIterator[list[Robot]]:
    """Start each robot's simulator on a free loopback port (or connect to the one ``urls`` names, e.g.
    a simulator in a process of its own, started at the same ``scale``), its client, driver and runner.

    Simulators in this process share its loop (Misty's), its GIL (NAO's qi threads) and its garbage
    collector with every robot's client, so their work shows as the robots' latency: over the first 2000
    behaviours of the census, the largest start difference per behaviour p99 8.7 ms here, 6.4 ms with
    :func:`simulator_processes` (``benchmarks/compare_census.py``)."""
    if scale <= 0:
        raise ValueError("scale must be positive")
    async with AsyncExitStack() as stack:
        made: list[Robot] = []
        for robot in robots:
            driver = await robot.open(stack, scale, (urls or {}).get(robot.name), note_raw)
            made.append(Robot(robot.name, RecordingDriver(driver)))
        tasks = []
        for robot in made:
            robot.runner = ScriptRunner(
                robot.driver,
                robot=robot.name,
                origin=ORIGIN,
                emit=partial(_collect, robot),
                clock=ScaledClock(scale),
                action_timeout=max(5.0, 60.0 * scale) / scale,  # sleeps are scaled: ≥ 5 s of wall time
                time_limit_grace=max(5.0, 5.0 / scale),  # the robots' answers take wall time: ≥ 5 s of it
                ready_timeout=max(5.0, 5.0 / scale),  # so does a robot's readiness
            )
            tasks.append(asyncio.get_running_loop().create_task(robot.runner.run()))
        try:
            # first connections and code paths are slow: not measured
            await compare(made, as_script("inform", "warm-up", WARM_UP_ACTIONS), scale)
            # The models and scripts loaded by now stay to the end: out of the collector's full passes,
            # which would stop the loop (and every robot's next command) for tens of milliseconds.
            gc.collect()
            gc.freeze()
            yield made
        finally:
            for robot in made:
                assert robot.runner is not None
                await robot.runner.close()
            await asyncio.gather(*tasks, return_exceptions=True)


def _collect(robot: Robot, event: Event) -> None:
    robot.events.append((asyncio.get_running_loop().time(), event))
    if isinstance(event, ScriptEvent) and event.status in TERMINAL:
        robot.done.set()


@contextmanager
def simulator_processes(robots: Sequence[SimulatedRobot], scale: float = 1.0) -> Iterator[dict[str, str]]:
    """Each robot's simulator in a process of its own on a free loopback port, as a robot is a machine of
    its own: the ``urls`` for :func:`simulated_robots`. Stopped (SIGTERM) when the block ends."""
    procs: list[subprocess.Popen[str]] = []
    try:
        urls: dict[str, str] = {}
        for robot in robots:
            proc = subprocess.Popen(
                [sys.executable, *robot.simulator(scale)],
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
            procs.append(proc)
            line = proc.stdout.readline() if proc.stdout else ""
            found = re.search(r"(tcp|http)://[\w.]+:\d+", line)
            if found is None:
                raise RuntimeError(f"the {robot.name} simulator did not start: {line!r}")
            urls[robot.name] = found.group(0)
        yield urls
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


# ---- one comparison --------------------------------------------------------------------------------
_ids = itertools.count()


async def compare(robots: Sequence[Robot], script: ActionScript, scale: float = 1.0) -> Comparison:
    """Run ``script`` on every robot at once and compare what each did."""
    loop = asyncio.get_running_loop()
    clamped: dict[str, Counter[str]] = {}
    for robot in robots:
        robot.events.clear()
        robot.done.clear()
        robot.driver.pending.clear()
        clamped[robot.name] = Counter(robot.driver.limits.clamped)
    t0 = loop.time()
    for robot in robots:
        assert robot.runner is not None
        robot.runner.submit(script)
    await asyncio.gather(*(r.done.wait() for r in robots))
    await asyncio.sleep(0)
    actions = [ActionComparison(i, a, {}) for i, a in enumerate(script.actionList)]
    status: dict[str, str] = {}
    for robot in robots:
        outcomes = [Outcome() for _ in script.actionList]
        for t, event in robot.events:
            if isinstance(event, ScriptEvent):
                status[robot.name] = event.status + (f": {event.error}" if event.error else "")
            elif isinstance(event, ActionEvent):
                _apply(outcomes[event.index], robot.driver, event, t - t0, script.actionList[event.index])
        for a, o in zip(actions, outcomes, strict=True):
            a.robots[robot.name] = o
    clamps = {r.name: dict(r.driver.limits.clamped - clamped[r.name]) for r in robots}
    return Comparison(script, actions, status, scale, {r: c for r, c in clamps.items() if c})


def _apply(o: Outcome, driver: RecordingDriver, event: ActionEvent, t: float, action: Action) -> None:
    o.statuses.append(event.status)
    if event.status == "substituted":
        o.substitute = event.substitute
    elif event.status == "started":
        o.started = t
        if action.name != "Pause":
            o.calls += driver.take(s.name for s in (o.substitute or (action,)))
    elif event.status == "completed":
        o.completed = t
    elif event.status == "skipped":
        o.skipped = event.reason
    elif event.status == "interrupted":
        o.interrupted = event.reason
    elif event.status == "failed":
        o.error = event.error
        if action.name != "Pause":
            o.calls += driver.take(s.name for s in (o.substitute or (action,)))


def as_script(intent: str, description: str, actions: Iterable[Action]) -> ActionScript:
    """An ActionScript for ``actions`` (fresh ids), as the bridges would get it from the planner."""
    return ActionScript(
        origin=ORIGIN,
        intent_id=f"compare-{next(_ids)}",
        robot="any",
        intent=intent,
        description=description,
        actionList=tuple(actions),
    )

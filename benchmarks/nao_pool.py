"""NAO under a small thread pool: when actions reach the robot against when the bridge reports them
``started``, and how long a cancel takes to stop the robot, against a simulated NAO whose qi pool has
two worker threads and whose timed methods hold their worker as NAOqi's do (``--blocking --threads 2``).

    .venv/bin/python benchmarks/nao_pool.py [--rounds 5] [--threads 2] [--out benchmarks/results/nao_pool.md]
        [--baseline FILE --baseline-label TEXT]   # also show an earlier run's results (say, another commit's)

Each round runs, through the bridge's own runner, driver and client (``services/nao_bridge``), one
script whose actions are all due at once (a look, a two-arm point, an eye colour, a phrase, then after
0.2 s a second look) and one that is cancelled 0.3 s after its speech started (a long phrase, a point,
a look, an eye colour). "Reached the robot" is when the simulator began to run the call (a call that
waited for a worker thread began when one freed: ``SARSimulator.calls()``'s ``at``); "started" is the
time of the bridge's ``started`` event; a positive lag is a ``started`` reported before the robot had the
action. The cancel's latency runs from ``ScriptRunner.cancel`` to the moment the robot ran ``stopAll``
(speech) and ``killTasksUsingResources`` (motion). Both processes are on one host: one wall clock.
"""

from __future__ import annotations

import argparse
import asyncio
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import qi  # noqa: E402

from benchmarks import machine  # noqa: E402
from services.nao_bridge.client import NaoClient  # noqa: E402
from services.nao_bridge.driver import NaoDriver, prepare  # noqa: E402
from shared.backoff import Backoff  # noqa: E402
from shared.messages import Action, ActionEvent, ActionScript, Cancel, Event, Origin, ScriptEvent  # noqa: E402
from shared.script_runner import ScriptRunner  # noqa: E402

ORIGIN = Origin(service="bench", instance="nao-pool")
TIMING = (
    Action("LookInDirection", ("left",)),
    Action("PointAt", ("up", "both")),
    Action("SetEyes", ("happy",)),
    Action("SayText", ("Hello there.",)),
    Action("Pause", (200,)),
    Action("LookInDirection", ("right",)),
)
NAOQI = {  # the NAOqi method each action's call runs on the robot
    "LookInDirection": "angleInterpolation",
    "PointAt": "angleInterpolation",
    "SetEyes": "fadeRGB",
    "SayText": "say",
}
LONG = "Could you spin the small blue triangle to the right, and then put it next to the square?"
CANCELLED = (
    Action("SayText", (LONG,)),
    Action("PointAt", ("up", "both")),
    Action("LookInDirection", ("left",)),
    Action("SetEyes", ("love",)),
)
FINAL = ("finished", "failed", "cancelled", "preempted", "interrupted")


@contextmanager
def busy_nao(threads: int) -> Iterator[str]:
    """The simulated NAO in a process of its own, timed methods holding their worker, ``threads`` workers."""
    command = [sys.executable, "-m", "services.nao_bridge.simulator", "--port", "0", "--blocking"]
    proc = subprocess.Popen(
        [*command, "--threads", str(threads)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        found = re.search(r"tcp://\S+", proc.stdout.readline())
        if not found:
            raise SystemExit("error: the simulated NAO did not start")
        yield found.group(0)
    finally:
        proc.terminate()
        proc.wait(10)


def script(actions: tuple[Action, ...], sid: str) -> ActionScript:
    return ActionScript(
        id=sid,
        origin=ORIGIN,
        intent_id=f"i-{sid}",
        robot="nao",
        intent="instruct",
        description="bench",
        actionList=actions,
    )


async def until(check: Any, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise SystemExit("error: timed out waiting for the robot")
        await asyncio.sleep(0.005)


async def measure(url: str, rounds: int) -> dict[str, list[float]]:
    watcher = qi.Session()
    watcher.connect(url)
    simulator = watcher.service("SARSimulator")
    client = NaoClient(url, on_connect=prepare, backoff=Backoff(first=0.05, cap=0.2))
    client.start()
    events: list[Event] = []
    runner = ScriptRunner(
        NaoDriver(client), robot="nao", origin=ORIGIN, emit=events.append, action_timeout=20
    )
    worker = asyncio.create_task(runner.run())
    found: dict[str, list[float]] = {}
    try:
        if not await asyncio.to_thread(client.wait_connected, 10.0):
            raise SystemExit("error: no session to the simulated NAO")

        def final(sid: str) -> bool:
            return any(
                isinstance(e, ScriptEvent) and e.script_id == sid and e.status in FINAL for e in events
            )

        for n in range(rounds):
            simulator.clearCalls()
            sid = f"t{n}"
            runner.submit(script(TIMING, sid))
            await until(lambda sid=sid: final(sid), 30)
            calls = [c for c in simulator.calls() if c["method"] in NAOQI.values()]
            for index, action in enumerate(TIMING):
                if action.name not in NAOQI:
                    continue
                started = [
                    e.time.timestamp()
                    for e in events
                    if isinstance(e, ActionEvent)
                    and e.script_id == sid
                    and e.index == index
                    and e.status == "started"
                ]
                mine = [c for c in calls if c["method"] == NAOQI[action.name]]
                if not started or not mine:
                    raise SystemExit(f"error: action {index} has no started event or no call: {events[-3:]}")
                call = mine.pop(0)
                calls.remove(call)
                found.setdefault(f"{action.name}: reached the robot − started", []).append(
                    call["at"] - started[0]
                )
            await asyncio.sleep(1.5)  # the robot still and silent before the next round

            simulator.clearCalls()
            sid = f"c{n}"
            runner.submit(script(CANCELLED, sid))
            await until(
                lambda sid=sid: any(
                    isinstance(e, ActionEvent)
                    and e.script_id == sid
                    and e.index == 0
                    and e.status == "started"
                    for e in events
                ),
                30,
            )
            await asyncio.sleep(0.3)
            cancelled = time.time()
            runner.cancel(Cancel(origin=ORIGIN, robot="nao"))
            await until(lambda sid=sid: final(sid), 30)
            calls = simulator.calls()
            for method, what in (("stopAll", "speech"), ("killTasksUsingResources", "motion")):
                stops = [c["at"] for c in calls if c["method"] == method]
                if not stops:
                    raise SystemExit(f"error: no {method} reached the robot")
                found.setdefault(f"cancel → {what} stopped on the robot ({method})", []).append(
                    stops[0] - cancelled
                )
            await asyncio.sleep(1.5)
    finally:
        await runner.close()
        await worker
        client.close()
        watcher.close()
    return found


def table(found: dict[str, list[float]]) -> str:
    rows = ["| measure | samples | min | median | max |", "|---|---|---|---|---|"]
    for name, xs in found.items():
        ms = [x * 1000 for x in xs]
        rows.append(
            f"| {name} | {len(ms)} | {min(ms):.0f} ms | {statistics.median(ms):.0f} ms | {max(ms):.0f} ms |"
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, help="write the results here (default: print them)")
    parser.add_argument("--baseline", type=Path, help="an earlier run's output, shown below this one's")
    parser.add_argument("--baseline-label", default="an earlier run", help="what the baseline was")
    args = parser.parse_args(argv)
    baseline = args.baseline.read_text().splitlines() if args.baseline else []  # read first: it may be --out
    described = machine.describe()
    with busy_nao(args.threads) as url:
        found = asyncio.run(measure(url, args.rounds))
    text = "\n".join(
        [
            "# NAO under a small thread pool",
            "",
            f"Machine: {described}.",
            f"Command: `.venv/bin/python benchmarks/nao_pool.py --rounds {args.rounds} --threads {args.threads}`; "
            f"the simulated NAO with `--blocking --threads {args.threads}`, real time (scale 1).",
            "",
            table(found),
            "",
            "A positive lag is a `started` reported before the robot had the action; a negative one, after.",
            "",
        ]
    )
    if baseline:
        said = [line for line in baseline if line.startswith(("Machine:", "Command:"))]
        rows = [line for line in baseline if line.startswith("|")]
        text += "\n".join(["", "## Before: " + args.baseline_label, "", *said, "", *rows, ""])
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

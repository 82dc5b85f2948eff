"""Where the robots' start times go: every HTTP call and driver command timed, and the start spreads.

``.venv/bin/python benchmarks/start_times.py [--behaviours N]`` runs a sample of the census's behaviours
(every k-th, so every intent's) on every simulated robot of the registry in the ``sar compare`` harness
(1/20 of real time, as ``tests/test_compare.py``), and times

- every call a robot client makes through ``shared/robot_http.py`` (by client and path, to its reply);
- every driver command, from the runner's call to the moment the driver says the robot took it (its
  ``started``: Misty's HTTP reply, NAO's ``pCall`` answer; each robot's page in ``docs/robots/`` says
  what its own is), by robot and method;
- per robot, how much later than the earliest robot it started each action, and each behaviour's
  largest start spread, over each pair of robots and over all.

The numbers are wall time on whatever else the computer runs, so the load average at the start and the
end is written beside them. Writes ``benchmarks/results/start_times.md``.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import os
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from machine import describe as machine  # noqa: E402

from sar.commands.compare import census_scripts, simulated  # noqa: E402
from shared.compare import Comparison, compare, simulated_robots  # noqa: E402
from shared.compare.instruments import RecordingDriver  # noqa: E402
from shared.robot_http import Reply, RobotHttpClient  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "start_times.md"
SCALE = 0.05
LIMIT = 0.05  # issue 13: the robots start each action within 50 ms of one another
calls: defaultdict[str, list[float]] = defaultdict(list)
commands: defaultdict[str, list[float]] = defaultdict(list)
robot_of: dict[int, str] = {}  # id of a RecordingDriver → its robot's name


def _time_requests() -> None:
    original = RobotHttpClient.request

    async def timed(self: RobotHttpClient, method: str, path: str, **kwargs: Any) -> Reply:
        start = time.perf_counter()
        try:
            return await original(self, method, path, **kwargs)
        finally:
            calls[f"{self.robot_title}: {method} {path}"].append(time.perf_counter() - start)

    RobotHttpClient.request = timed  # type: ignore[method-assign]


def _time_commands() -> None:
    original = RecordingDriver._call

    async def timed(self: RecordingDriver, method: str, *args: Any) -> Any:
        start = time.perf_counter()
        try:
            return await original(self, method, *args)
        finally:
            commands[f"{robot_of.get(id(self), '?')}: {method}"].append(time.perf_counter() - start)

    RecordingDriver._call = timed  # type: ignore[method-assign]


def _spread(c: Comparison, robots: Sequence[str]) -> float:
    spreads = [0.0]
    for a in c.actions:
        starts = [a.robots[r].started for r in robots]
        if all(s is not None for s in starts):
            spreads.append(max(starts) - min(starts))  # type: ignore[type-var, operator]
    return max(spreads)


def _row(label: str, seconds: list[float]) -> str:
    ms = sorted(s * 1000 for s in seconds)
    if not ms:
        return f"| {label} | 0 | | | |"
    p90 = ms[min(len(ms) - 1, int(len(ms) * 0.9))]
    return f"| {label} | {len(ms)} | {statistics.median(ms):.1f} | {p90:.1f} | {ms[-1]:.1f} |"


HEAD = "| n | p50 ms | p90 ms | max ms |\n|---|---|---|---|---|"


async def measure(behaviours: int) -> tuple[list[str], list[Comparison], tuple[float, float]]:
    _time_requests()
    _time_commands()
    every = [script for _, _, script in census_scripts()]
    sample = every[:: max(1, len(every) // behaviours)][:behaviours]
    async with simulated_robots(simulated(), SCALE) as robots:
        for robot in robots:
            robot_of[id(robot.driver)] = robot.name
        calls.clear()
        commands.clear()
        load_start = os.getloadavg()[0]
        results = [await compare(robots, script, SCALE) for script in sample]
        load_end = os.getloadavg()[0]
    return [r.name for r in robots], results, (load_start, load_end)


def report(names: list[str], results: list[Comparison], load: tuple[float, float], command: str) -> str:
    late: defaultdict[str, list[float]] = defaultdict(list)
    for c in results:
        for a in c.actions:
            starts = {r: o.started for r, o in a.robots.items()}
            if None not in starts.values():
                first = min(starts.values())  # type: ignore[type-var]
                for robot, started in starts.items():
                    late[robot].append(started - first)  # type: ignore[operator]
    lines = [
        "# The robots' start times side by side, and where they go",
        "",
        f"Machine: {machine()}; load average (1 min) {load[0]:.2f} when the behaviours began, "
        f"{load[1]:.2f} at their end.",
        f"Run {datetime.now(UTC):%Y-%m-%d %H:%M} UTC: `{command}`; {len(results)} behaviours of the census "
        f"(every k-th), on {', '.join(names)} at once, simulated time x{SCALE:g} (the `sar compare` "
        "harness, as `tests/test_compare.py`). Wall-clock times, so they carry the machine's load.",
        "",
        "Each behaviour's largest start spread (over its actions, the latest robot's `started` minus the "
        f"earliest's; the issue asks for {LIMIT * 1000:g} ms):",
        "",
        f"| robots {HEAD}",
    ]
    for pair in [*itertools.combinations(names, 2), tuple(names)]:
        spreads = [_spread(c, pair) for c in results]
        over = sum(s > LIMIT for s in spreads)
        label = "all" if len(pair) == len(names) else " and ".join(pair)
        lines.append(_row(f"{label} ({over} over {LIMIT * 1000:g} ms)", spreads))
    lines += ["", "Each action's start after the earliest robot's:", "", f"| robot {HEAD}"]
    lines += [_row(robot, late[robot]) for robot in names]
    lines += [
        "",
        "Each driver command, from the runner's call to the robot taking it (`started`):",
        "",
        f"| robot: driver method {HEAD}",
    ]
    lines += [_row(label, s) for label, s in sorted(commands.items())]
    lines += ["", "Each HTTP call, to its reply:", "", f"| client: call {HEAD}"]
    lines += [_row(label, s) for label, s in sorted(calls.items(), key=lambda kv: -len(kv[1]))]
    lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--behaviours", type=int, default=40, help="how many of the census (%(default)s)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    names, results, load = asyncio.run(measure(args.behaviours))
    command = f".venv/bin/python benchmarks/start_times.py --behaviours {args.behaviours}"
    text = report(names, results, load, command)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()

"""Where the robots' start times go: every HTTP call of the robot clients timed, and the start spreads.

``.venv/bin/python benchmarks/start_times.py [--behaviours N]`` runs a sample of the census's behaviours
on every simulated robot of the registry in the ``sar compare`` harness (1/20 of real time, as
``tests/test_compare.py``), times every call a robot client makes through ``shared/robot_http.py`` (by
client and path, to its reply) and, per robot, how much later than the earliest robot it started each
action, and prints them with each behaviour's largest start spread over all robots. It prints and writes
no results file: the numbers are wall time on whatever else the computer runs, so its load is printed
beside them; ``docs/robots/`` quotes them with it.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import os
import statistics
import time
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

from sar.commands.compare import census_scripts, simulated
from shared.compare import Comparison, compare, simulated_robots
from shared.robot_http import Reply, RobotHttpClient

SCALE = 0.05
LIMIT = 0.05  # issue 13: the robots start each action within 50 ms of one another
timings: defaultdict[str, list[float]] = defaultdict(list)


def _time_requests() -> None:
    original = RobotHttpClient.request

    async def timed(self: RobotHttpClient, method: str, path: str, **kwargs: Any) -> Reply:
        start = time.perf_counter()
        try:
            return await original(self, method, path, **kwargs)
        finally:
            timings[f"{self.robot_title}: {method} {path}"].append(time.perf_counter() - start)

    RobotHttpClient.request = timed  # type: ignore[method-assign]


def _spread(c: Comparison, robots: Sequence[str]) -> float:
    spreads = [0.0]
    for a in c.actions:
        starts = [a.robots[r].started for r in robots]
        if all(s is not None for s in starts):
            spreads.append(max(starts) - min(starts))  # type: ignore[type-var, operator]
    return max(spreads)


def _row(label: str, seconds: list[float]) -> str:
    ms = sorted(s * 1000 for s in seconds)
    p90 = ms[min(len(ms) - 1, int(len(ms) * 0.9))]
    return f"| {label} | {len(ms)} | {statistics.median(ms):.1f} | {p90:.1f} | {ms[-1]:.1f} |"


async def measure(behaviours: int) -> None:
    _time_requests()
    every = [script for _, _, script in census_scripts()]
    sample = every[:: max(1, len(every) // behaviours)][:behaviours]
    load = os.getloadavg()
    async with simulated_robots(simulated(), SCALE) as robots:
        timings.clear()
        results = [await compare(robots, script, SCALE) for script in sample]
    names = [r.name for r in robots]
    late: defaultdict[str, list[float]] = defaultdict(list)
    for c in results:
        for a in c.actions:
            starts = {r: o.started for r, o in a.robots.items()}
            if None not in starts.values():
                first = min(starts.values())  # type: ignore[type-var]
                for robot, started in starts.items():
                    late[robot].append(started - first)  # type: ignore[operator]
    print(
        f"{len(results)} behaviours at x{SCALE:g}; load average {load[0]:.2f} at start, "
        f"{os.getloadavg()[0]:.2f} at the end"
    )
    print("| call, to its reply | n | p50 ms | p90 ms | max ms |\n|---|---|---|---|---|")
    for label, seconds in sorted(timings.items(), key=lambda kv: -len(kv[1])):
        print(_row(label, seconds))
    print("| started after the earliest robot | n | p50 ms | p90 ms | max ms |\n|---|---|---|---|---|")
    for robot in names:
        print(_row(robot, late[robot]))
    print("| largest start spread per behaviour | n | p50 ms | p90 ms | max ms |\n|---|---|---|---|---|")
    for pair in itertools.combinations(names, 2):
        spreads = [_spread(c, pair) for c in results]
        over = sum(s > LIMIT for s in spreads)
        print(_row(f"{' and '.join(pair)} ({over} over {LIMIT * 1000:g} ms)", spreads))
    spreads = [_spread(c, names) for c in results]
    print(_row(f"all ({sum(s > LIMIT for s in spreads)} over {LIMIT * 1000:g} ms)", spreads))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--behaviours", type=int, default=40, help="how many of the census (%(default)s)")
    asyncio.run(measure(parser.parse_args().behaviours))


if __name__ == "__main__":
    main()

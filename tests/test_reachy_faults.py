"""Faults of the Reachy Mini bridge, as ``tests/test_faults.py`` does them to the Misty and NAO bridges: the
bridge killed (``kill -9``, started again as ``sar up`` would) or stopped (SIGSTOP past its Zenoh lease, then
SIGCONT) while intents for the robot flow; every intent still gets exactly one outcome, every script the
bridge accepted exactly one final event, and every script a ``planned`` outcome named reaches the bridge.

The robot is the vendor's own daemon in mockup simulation (``reachy-mini-daemon --mockup-sim``, as in
``tests/test_reachy.py``), with moves at a fifth of their durations; the daemon is never the target. Only the
planner and the bridge run beside the router: what is measured is the bridge's accounting.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from benchmarks.faults import Role, Stack, inject, roles, stack
from services.reachy_bridge.simulator.daemon import Daemon
from shared.bus import Bus

LEASE_MS = 2000  # as tests/test_faults.py: the stop outlasts the lease, which is what loses a session
STOP_S = 3.0
ROBOT = "reachy"


@pytest.fixture(scope="module")
def running() -> Iterator[tuple[Stack, Bus]]:
    with Daemon() as daemon:

        def planner_and_bridge(recordings: Path) -> dict[str, Role]:
            bridge = ("--reachy", daemon.url, "--http", "off", "--sim-scale", "0.2")
            return {
                "planner": roles(recordings)["planner"],
                ROBOT: Role("services.reachy_bridge", bridge, ready="reachy-bridge"),
            }

        with stack("t-faults-reachy", lease_ms=LEASE_MS, roles_of=planner_and_bridge) as both:
            yield both


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["kill", "stop"])
def test_nothing_is_lost_when_the_bridge_is_killed_or_stopped(running: tuple[Stack, Bus], fault: str) -> None:
    s, bus = running
    result = inject(s, bus, ROBOT, fault, STOP_S, robots=(ROBOT,))
    print(f"{ROBOT} {fault}: recovered in {result.recover_s} s; {result}")
    assert result.sent > 10
    assert (result.silent, result.doubled) == (0, 0), result
    assert result.unfinished == 0, f"accepted scripts without a final event: {result}"
    assert result.final_twice == 0, result
    assert result.never_reached == 0, f"planned scripts no bridge answered: {result}"
    assert result.statuses.get("planned", 0) > 0, result.statuses
    if fault == "kill":  # what the killed bridge had accepted was answered by the next one, not run twice
        assert "bridge restarted" in result.errors, result.errors

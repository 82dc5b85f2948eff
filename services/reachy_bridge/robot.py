"""Reachy Mini in the robot registry (``shared/robots.py``): what ``sar up``, compose and ``sar compare`` need.

Its simulator is the vendor's own daemon in its mockup simulation, started through ``simulator`` (which
keeps it on loopback: no telemetry, no mDNS); the daemon comes with PyPI ``reachy-mini``, a test and
simulation dependency, not the bridge's.
"""

from __future__ import annotations

from typing import Final

from shared.robots import RobotEntry, Simulator


def _simulator_args(host: str, port: int) -> tuple[str, ...]:
    return ("--host", host, "--port", str(port))


ROBOT: Final = RobotEntry(
    name="reachy",
    title="Reachy Mini",
    bridge="services.reachy_bridge",
    url_option="--reachy",
    url_example="http://<host>:8000",
    simulator=Simulator(
        module="services.reachy_bridge.simulator",
        args=_simulator_args,
        address="http://{host}:{port}",
        port=8000,  # the daemon's own
    ),
    http_port=8767,
    actions=frozenset({"SayText", "LookInDirection", "TiltHead"}),
    substitutes=frozenset({"PointAt", "SetEyes", "Blink"}),
    simulated="services.reachy_bridge.simulated",
)

"""Misty II in the robot registry (``shared/robots.py``): what ``sar up``, compose and ``sar compare`` need."""

from __future__ import annotations

from typing import Final

from shared.robots import RobotEntry, Simulator


def _simulator_args(host: str, port: int) -> tuple[str, ...]:
    return ("--host", host, "--port", str(port))


ROBOT: Final = RobotEntry(
    name="misty",
    title="Misty II",
    bridge="services.misty_bridge",
    url_option="--misty",
    url_example="http://<ip>",
    simulator=Simulator(
        module="services.misty_bridge.simulator",
        args=_simulator_args,
        address="http://{host}:{port}",
        port=8080,
    ),
    http_port=8765,
    actions=frozenset({"SayText", "LookInDirection", "TiltHead", "PointAt", "SetEyes", "Blink"}),
    simulated="services.misty_bridge.simulated",
)

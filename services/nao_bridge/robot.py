"""NAO in the robot registry (``shared/robots.py``): what ``sar up``, compose and ``sar compare`` need."""

from __future__ import annotations

from typing import Final

from shared.robots import RobotEntry, Simulator


def _simulator_args(host: str, port: int) -> tuple[str, ...]:
    return ("--host", host, "--port", str(port))


ROBOT: Final = RobotEntry(
    name="nao",
    title="NAO",
    bridge="services.nao_bridge",
    url_option="--nao",
    url_example="tcp://<ip>:9559",
    simulator=Simulator(
        module="services.nao_bridge.simulator",
        args=_simulator_args,
        address="tcp://{host}:{port}",
        port=9559,  # NAOqi's own
    ),
    http_port=8766,
    actions=frozenset({"SayText", "LookInDirection", "PointAt", "SetEyes", "Blink"}),
    substitutes=frozenset({"TiltHead"}),
    simulated="services.nao_bridge.simulated",
)

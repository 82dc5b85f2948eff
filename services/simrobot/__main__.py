"""``python -m services.simrobot [--robot NAME] [--http HOST:PORT|off]``: a stand-in robot on the bus.

The shared robot bridge (``shared/robot_bridge.py``: scripts, cancels, events, capabilities, and the
paper's JSON over HTTP when ``--http`` gives an address; off by default) over the stand-in driver
(``driver.py``), as service ``simrobot`` on the bus of the ``SAR_*`` variables.
"""

from __future__ import annotations

import argparse
import sys

from services.simrobot.driver import StandInDriver
from shared.bus import Bus
from shared.keys import check_name
from shared.robot_bridge import HttpAddress, RobotBridge, http_address, run_bridge
from shared.script_runner import Driver

SERVICE = "simrobot"


class StandIn:
    """The bridge's :class:`~shared.robot_bridge.RobotConnection`: no robot to connect to."""

    address = "nowhere (a stand-in)"

    async def open(self) -> Driver:
        return StandInDriver()

    async def close(self) -> None:
        pass


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.simrobot", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="misty", help="the robot's name in the keys (%(default)s)")
    parser.add_argument(
        "--http", default="off", help="HOST:PORT of the script endpoint, or off (%(default)s)"
    )
    args = parser.parse_args(argv)

    def options() -> tuple[str, HttpAddress | None]:
        return check_name(args.robot, "robot"), http_address(args.http)

    def bridge(bus: Bus, opts: tuple[str, HttpAddress | None]) -> RobotBridge:
        robot, http = opts
        return RobotBridge(bus, SERVICE, robot, StandIn(), http=http)

    return run_bridge(SERVICE, options, bridge)


if __name__ == "__main__":
    sys.exit(main())

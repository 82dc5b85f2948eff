"""``python -m services.simrobot --robot NAME [--speed X]``: run a stand-in robot on the bus."""

from __future__ import annotations

import argparse
import sys

from services.simrobot.service import SimRobot
from shared import logs
from shared.bus import Bus, BusError
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.simrobot", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="misty", help="the robot's name in the keys (%(default)s)")
    parser.add_argument(
        "--speed", type=float, default=1.0, help="how much faster than real time (%(default)s)"
    )
    args = parser.parse_args(argv)
    if args.speed <= 0:
        parser.error("--speed must be positive")
    try:
        config = BusConfig.from_env()
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure("simrobot", config.instance, config.log_level)
    try:
        with Bus("simrobot", config) as bus:
            SimRobot(bus, args.robot, speed=args.speed).run()
    except (BusError, KeyExprError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

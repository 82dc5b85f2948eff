"""``python -m services.misty_bridge [--misty URL | --simulate] [--robot NAME] [--http HOST:PORT|off]``.

Runs the Misty bridge (see ``service.py``) on the bus of the ``SAR_*`` variables: against a robot
(``--misty http://<robot-ip>``), a simulator started apart (``python -m services.misty_bridge.simulator``),
or one in this process (``--simulate``). ``--limits FILE`` narrows the safe ranges to a calibrated robot's:
a TOML table of ``"head.pitch" = [-30, 20]`` entries (names as in ``client.MISTY_LIMITS``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

from services.misty_bridge.client import MISTY_LIMITS, Retry
from services.misty_bridge.mapping import Timing
from services.misty_bridge.service import HTTP_PORT, SERVICE, MistyBridge, Options
from shared import logs
from shared.bus import Bus, BusError
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError, check_name
from shared.robot_bridge import add_http_option, http_address
from shared.robot_limits import LimitError, Limits


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m services.misty_bridge", description=__doc__.splitlines()[0]
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--misty",
        default=os.environ.get("SAR_MISTY_URL", "http://127.0.0.1:8080"),
        help="Misty's base URL (default: $SAR_MISTY_URL or %(default)s)",
    )
    where.add_argument("--simulate", action="store_true", help="run a simulated Misty in this process")
    parser.add_argument("--robot", default="misty", help="the robot's name in the keys (%(default)s)")
    add_http_option(parser, HTTP_PORT)
    parser.add_argument("--timeout", type=float, default=3.0, help="seconds per Misty call (%(default)s)")
    parser.add_argument(
        "--retries", type=int, default=4, help="tries per call when unreachable (%(default)s)"
    )
    parser.add_argument("--queue-size", type=int, default=8, help="scripts that may wait (%(default)s)")
    parser.add_argument("--limits", type=Path, help="TOML of calibrated ranges (see above)")
    parser.add_argument(
        "--motion-scale", type=float, default=1.0, help="scale motion durations (%(default)s)"
    )
    parser.add_argument(
        "--sim-speed", type=float, default=1.0, help="--simulate: speech speed-up (%(default)s)"
    )
    return parser.parse_args(argv)


def options(args: argparse.Namespace) -> Options:
    """The bridge's options from the command line; ValueError for a bad one."""
    check_name(args.robot, "robot")
    http = http_address(args.http)
    t = Timing()
    scale = args.motion_scale
    if scale <= 0 or args.sim_speed <= 0 or args.retries < 1 or args.queue_size < 1:
        raise ValueError(
            "--motion-scale and --sim-speed must be positive, --retries and --queue-size at least 1"
        )
    return Options(
        robot=args.robot,
        misty=None if args.simulate else args.misty,
        http=http,
        timeout=args.timeout,
        retry=Retry(attempts=args.retries),
        limits=load_limits(args.limits) if args.limits else MISTY_LIMITS,
        timing=Timing(look=t.look * scale, tilt=t.tilt * scale, point=t.point * scale),
        queue_size=args.queue_size,
        simulator_speed=args.sim_speed,
    )


def load_limits(path: Path) -> Limits:
    """:data:`MISTY_LIMITS` with the ranges of ``path``; only narrower ranges are taken (safety)."""
    ranges = dict(MISTY_LIMITS.ranges)
    for name, pair in tomllib.loads(path.read_text()).items():
        if name not in ranges or not (isinstance(pair, list) and len(pair) == 2):
            raise ValueError(f"{path}: {name!r} must be one of {', '.join(ranges)} = [low, high]")
        known = ranges[name]
        low, high = max(known.low, float(pair[0])), min(known.high, float(pair[1]))
        ranges[name] = replace(known, low=low, high=high)
    return Limits(ranges)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        config = BusConfig.from_env()
        opts = options(args)
    except (ConfigError, KeyExprError, LimitError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure(SERVICE, config.instance, config.log_level)
    try:
        with Bus(SERVICE, config) as bus:
            MistyBridge(bus, opts).run()
    except (BusError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``python -m services.misty_bridge [--misty URL | --simulate] [--robot NAME] [--http HOST:PORT|off]``.

Runs the Misty bridge (see ``service.py``) on the bus of the ``SAR_*`` variables: against a robot
(``--misty http://<robot-ip>``; default ``$SAR_MISTY_URL``, else ``http://127.0.0.1:8080``), a simulator
started apart (``python -m services.misty_bridge.simulator``), or one in this process (``--simulate``, its
durations times ``--sim-scale``). The options every bridge has are ``shared.robot_bridge``'s
(``add_bridge_options``); Misty's own: ``--limits FILE`` narrows the safe ranges to a calibrated robot's,
a TOML table of ``"head.pitch" = [-30, 20]`` entries (names as in ``client.MISTY_LIMITS``);
``--motion-scale`` times the Duration of every motion Misty is told; ``--timeout``, ``--retries`` per call.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

from services.misty_bridge.client import MISTY_LIMITS, Retry
from services.misty_bridge.mapping import Timing
from services.misty_bridge.robot import ROBOT
from services.misty_bridge.service import SERVICE, MistyBridge, Options
from shared.robot_bridge import add_bridge_options, bridge_options, run_bridge
from shared.robot_limits import Limits


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m services.misty_bridge", description=__doc__.splitlines()[0]
    )
    add_bridge_options(parser, ROBOT)
    parser.add_argument("--timeout", type=float, default=3.0, help="seconds per Misty call (%(default)s)")
    parser.add_argument(
        "--retries", type=int, default=4, help="tries per call when unreachable (%(default)s)"
    )
    parser.add_argument("--limits", type=Path, help="TOML of calibrated ranges (see above)")
    parser.add_argument(
        "--motion-scale", type=float, default=1.0, help="scale motion durations (%(default)s)"
    )
    return parser.parse_args(argv)


def options(args: argparse.Namespace) -> Options:
    """The bridge's options from the command line; ValueError for a bad one."""
    t = Timing()
    scale = args.motion_scale
    if scale <= 0 or args.retries < 1:
        raise ValueError("--motion-scale must be positive, --retries at least 1")
    return Options(
        bridge=bridge_options(args),
        timeout=args.timeout,
        retry=Retry(attempts=args.retries),
        limits=load_limits(args.limits) if args.limits else MISTY_LIMITS,
        timing=Timing(look=t.look * scale, tilt=t.tilt * scale, point=t.point * scale),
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
    return run_bridge(SERVICE, lambda: options(args), MistyBridge)


if __name__ == "__main__":
    sys.exit(main())

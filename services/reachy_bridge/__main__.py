"""``python -m services.reachy_bridge [--reachy URL | --simulate] [--robot reachy] [--http HOST:PORT|off]``.

Runs the Reachy Mini bridge (see ``service.py``) on the bus of the ``SAR_*`` variables: against the
robot's daemon (``--reachy http://<host>:8000``; default ``$SAR_REACHY_URL``, else
``http://127.0.0.1:8000``, where the daemon of a Reachy Mini Lite plugged into this computer listens), a
simulated one started apart (``python -m services.reachy_bridge.simulator``), or one for this bridge
(``--simulate``: the vendor's daemon in its mockup simulation on a free loopback port, its moves' durations
times ``--sim-scale``). The bridge's code is the same in all three: it speaks the daemon's HTTP and
WebSocket API. The options are those every bridge has (``shared.robot_bridge.add_bridge_options``).
"""

from __future__ import annotations

import argparse
import sys

from services.reachy_bridge.robot import ROBOT
from services.reachy_bridge.service import SERVICE, Options, ReachyBridge
from shared.robot_bridge import add_bridge_options, bridge_options, run_bridge


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m services.reachy_bridge", description=__doc__.splitlines()[0]
    )
    add_bridge_options(parser, ROBOT)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return run_bridge(SERVICE, lambda: Options(bridge=bridge_options(args)), ReachyBridge)


if __name__ == "__main__":
    sys.exit(main())

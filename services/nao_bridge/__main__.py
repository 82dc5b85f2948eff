"""``python -m services.nao_bridge [--nao tcp://host:9559 | --simulate] [--robot nao] [--http HOST:PORT|off]``.

Runs the NAO bridge (see ``service.py``) on the bus of the ``SAR_*`` variables: against a robot
(``--nao tcp://<robot-ip>:9559``; default ``$SAR_NAO_URL``, else ``tcp://127.0.0.1:9559``), a simulator
started apart (``python -m services.nao_bridge.simulator``), or one in this process (``--simulate``, on a
free loopback port, its durations times ``--sim-scale``). The bridge's code is the same in all three: it
speaks NAOqi over qi. It serves at once and connects to NAO in the background, and again whenever the
session is lost. The options every bridge has are ``shared.robot_bridge``'s (``add_bridge_options``);
NAO's own: ``--posture NAME`` takes a posture on each connection.
"""

from __future__ import annotations

import argparse
import sys

from services.nao_bridge.robot import ROBOT
from services.nao_bridge.service import SERVICE, NaoBridge, Options
from shared.robot_bridge import add_bridge_options, bridge_options, run_bridge


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m services.nao_bridge", description=__doc__.splitlines()[0]
    )
    add_bridge_options(parser, ROBOT)
    parser.add_argument("--posture", help="a posture to take on each connection (e.g. Crouch); default: stay")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return run_bridge(SERVICE, lambda: Options(bridge=bridge_options(args), posture=args.posture), NaoBridge)


if __name__ == "__main__":
    sys.exit(main())

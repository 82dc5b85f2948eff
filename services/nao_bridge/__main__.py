"""``python -m services.nao_bridge [--nao tcp://host:9559 | --simulate] [--robot nao] [--http HOST:PORT|off]``.

Runs the NAO bridge (see ``service.py``) on the bus of the ``SAR_*`` variables: against a robot
(``--nao tcp://<robot-ip>:9559``; default ``$SAR_NAO_URL``, else ``tcp://127.0.0.1:9559``), a simulator
started apart (``python -m services.nao_bridge.simulator``), or one in this process (``--simulate``,
on a free loopback port). The bridge's code is the same in all three: it speaks NAOqi over qi. It serves at
once and connects to NAO in the background, and again whenever the session is lost. ``--posture NAME``
takes a posture on each connection; ``--http`` is where it takes scripts in the paper's JSON (see
``service.py``), ``off`` for nowhere.
"""

from __future__ import annotations

import argparse
import os
import sys
from contextlib import ExitStack
from functools import partial

from services.nao_bridge.client import NaoClient
from services.nao_bridge.driver import prepare
from services.nao_bridge.service import HTTP_PORT, SERVICE, NaoBridge
from shared import logs
from shared.bus import Bus, BusError
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError, check_name
from shared.robot_bridge import add_http_option, http_address

DEFAULT_URL = "tcp://127.0.0.1:9559"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m services.nao_bridge", description=__doc__.splitlines()[0]
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--nao",
        default=os.environ.get("SAR_NAO_URL", DEFAULT_URL),
        help="NAOqi's address (default: $SAR_NAO_URL or %(default)s)",
    )
    where.add_argument("--simulate", action="store_true", help="run a simulated NAO in this process")
    parser.add_argument("--robot", default="nao", help="the robot's name in the keys (%(default)s)")
    parser.add_argument("--posture", help="a posture to take on each connection (e.g. Crouch); default: stay")
    add_http_option(parser, HTTP_PORT)
    parser.add_argument("--queue-size", type=int, default=8, help="scripts that may wait (%(default)s)")
    parser.add_argument("--sim-scale", type=float, default=1.0, help="--simulate: times each duration")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        config = BusConfig.from_env()
        check_name(args.robot, "robot")
        http = http_address(args.http)
        if args.queue_size < 1 or args.sim_scale <= 0:
            raise ValueError("--queue-size must be at least 1 and --sim-scale positive")
    except (ConfigError, KeyExprError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure(SERVICE, config.instance, config.log_level)
    with ExitStack() as stack:
        url = args.nao
        if args.simulate:
            from services.nao_bridge.simulator.server import (
                SimulatedNao,
            )  # only a simulating bridge serves one

            url = stack.enter_context(SimulatedNao(scale=args.sim_scale)).url
        client = NaoClient(url, on_connect=partial(prepare, posture=args.posture))
        try:
            bus = stack.enter_context(Bus(SERVICE, config))
            NaoBridge(bus, client, args.robot, queue_size=args.queue_size, http=http).run()
        except (BusError, OSError) as err:  # OSError: the HTTP port is taken
            print(f"error: {err}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``python -m services.perception [--domain NAME] [--seed N] [--rate HZ]``: run a simulated user on the bus.

``--domain`` picks the task (as hddl/domains.toml names it): the tangram user (``simulated.py``) or the
tea user (``tea.py``); the state source is the domain's name unless ``--source`` says otherwise.
"""

from __future__ import annotations

import argparse
import sys

from services.perception.sdk import Perception
from services.perception.service import SimulatedPerception
from services.perception.signals import Signals
from services.perception.simulated import Session, Temperament
from services.perception.tea import TeaSession, TeaTemperament
from shared import logs
from shared.bus import BusError
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError

# The simulated user of each task domain, and its temperament (with and without a warm-up).
SESSIONS: dict[str, tuple[type[Session], type[Temperament]]] = {
    "tangram": (Session, Temperament),
    "tea": (TeaSession, TeaTemperament),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m services.perception", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--seed", type=int, default=7, help="the simulated user's seed (%(default)s)")
    parser.add_argument("--rate", type=float, default=2.0, help="ticks per second (%(default)s)")
    parser.add_argument(
        "--domain", choices=list(SESSIONS), default="tangram", help="the task the user does (%(default)s)"
    )
    parser.add_argument("--source", default=None, help="the state source to publish as (default: the domain)")
    parser.add_argument("--no-warm-up", action="store_true", help="start with the task, not the warm-up")
    parser.add_argument("--repeat", action="store_true", help="begin a new figure when one is done")
    parser.add_argument(
        "--no-percepts", action="store_true", help="publish state only, no percepts for the reactive layer"
    )
    args = parser.parse_args(argv)
    if args.rate <= 0:
        parser.error("--rate must be positive")
    try:
        config = BusConfig.from_env()
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure("perception", config.instance, config.log_level)
    session_type, temperament_type = SESSIONS[args.domain]
    temperament = temperament_type(warm_up_ticks=0) if args.no_warm_up else temperament_type()
    try:
        with Perception(args.source or args.domain, config, service="perception") as perception:
            session = session_type(args.seed, temperament, perception.ontology)
            signals = None if args.no_percepts else Signals(args.seed, 1.0 / args.rate)
            SimulatedPerception(perception, session, args.rate, args.repeat, signals).run()
    except (BusError, KeyExprError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

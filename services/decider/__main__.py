"""``python -m services.decider [--rules FILE] [--robot NAME]...``: run the default decider on the bus."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.decider.cueing import Cueing
from services.decider.rules import RulesError, load_rules, rules_file
from services.decider.service import Decider
from shared import logs
from shared.bus import Bus, BusError
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.decider", description=__doc__.splitlines()[0])
    parser.add_argument("--rules", type=Path, default=None, help="the rules file (default: the domain's)")
    parser.add_argument(
        "--domain",
        default=None,
        metavar="NAME",
        help="the task domain whose rules to use: rules.toml for tangram (the default), NAME.rules.toml beside it",
    )
    parser.add_argument(
        "--robot",
        action="append",
        default=[],
        help="a robot the intents are for (repeat; default: every robot)",
    )
    parser.add_argument("--tick", type=float, default=0.25, help="seconds between idle checks (%(default)s)")
    args = parser.parse_args(argv)
    try:
        rules = load_rules(args.rules or rules_file(args.domain))
        config = BusConfig.from_env()
    except (RulesError, ConfigError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure("decider", config.instance, config.log_level)
    try:
        with Bus("decider", config) as bus:
            Decider(bus, Cueing(rules), args.robot, args.tick).run()
    except (BusError, KeyExprError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

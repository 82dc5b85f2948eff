"""``python -m services.reactive --robot NAME [--robot NAME]... [--rules FILE] [--seed N]``: run the reactive layer."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.reactive.core import Reactions
from services.reactive.rules import RULES_FILE, RulesError, load_rules
from services.reactive.service import Reactive
from shared import logs
from shared.bus import Bus, BusError
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.reactive", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--rules", type=Path, default=RULES_FILE, help="the rules file (default: %(default)s)"
    )
    parser.add_argument("--robot", action="append", required=True, help="a robot to react with (repeat)")
    parser.add_argument("--seed", type=int, default=0, help="draws among a rule's alternatives (%(default)s)")
    args = parser.parse_args(argv)
    try:
        rules = load_rules(args.rules)
        config = BusConfig.from_env()
    except (RulesError, ConfigError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logs.configure("reactive", config.instance, config.log_level)
    try:
        with Bus("reactive", config) as bus:
            Reactive(bus, Reactions(rules, args.seed), args.robot).run()
    except (BusError, KeyExprError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

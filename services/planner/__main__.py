"""``python -m services.planner [--domain NAME | --models FILE...] [--robots NAME...]``: run the planner service.

``--domain`` serves a task domain of hddl/domains.toml (its models and lexicons; default: the first,
tangram); ``--models`` and ``--lexicon`` override its files.

The bus comes from the ``SAR_*`` variables (``shared/config.py``); see ``service.py`` for what it does.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.planner.behaviour.models import domain_names, task_domain
from services.planner.service import run
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError, check_name


def _robot(text: str) -> str:
    try:
        return check_name(text, "robot")
    except KeyExprError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m services.planner", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--domain",
        choices=domain_names(),
        default=None,
        help="the task domain to serve (default: the first, tangram)",
    )
    parser.add_argument(
        "--models",
        nargs="+",
        type=Path,
        default=None,
        metavar="FILE",
        help="HDDL domain files, composed in order (default: the domain's: the social library and its own)",
    )
    parser.add_argument(
        "--lexicon", nargs="+", type=Path, default=None, metavar="FILE", help="phrase lexicons (TOML), merged"
    )
    parser.add_argument(
        "--robots",
        nargs="*",
        type=_robot,
        default=None,
        metavar="NAME",
        help="robots an intent goes to when it names none (default: the robots alive on the bus)",
    )
    parser.add_argument(
        "--model-root",
        type=Path,
        default=None,
        metavar="DIR",
        help="the folder a reload may load models from (default: the folder of --models)",
    )
    args = parser.parse_args(argv)
    domain = task_domain(args.domain)
    args.models = args.models or list(domain.models)
    args.lexicon = args.lexicon or list(domain.lexicons)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        config = BusConfig.from_env()
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return run(
        args.models, lexicon=args.lexicon, robots=args.robots, model_root=args.model_root, config=config
    )


if __name__ == "__main__":
    sys.exit(main())

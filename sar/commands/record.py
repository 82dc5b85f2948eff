"""`sar record`: run the recorder in the foreground (the same as ``python -m services.recorder``), until Ctrl-C."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

from sar.cli import BAD_INPUT
from services.recorder import service
from shared import logs
from shared.bus import BusError
from shared.config import BusConfig, ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record every message of a namespace to JSONL and MCAP files")
    service.add_arguments(p)
    p.add_argument("--ns", help="the namespace to record (default: $SAR_NAMESPACE or 'default')")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        config = BusConfig.from_env()
        if args.ns:
            config = replace(config, namespace=args.ns)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return BAD_INPUT
    logs.configure(service.SERVICE, config.instance, config.log_level)
    try:
        return service.record(args, config)
    except (BusError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return BAD_INPUT

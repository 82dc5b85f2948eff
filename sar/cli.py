"""The `sar` command: one entry point whose subcommands live in `sar/commands/`, one module each.

A command is added by adding its module; each exposes ``register(subparsers)``, which adds its parser and sets ``func`` to a
function taking the parsed arguments and returning the exit code.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from sar import commands

# Exit codes shared by every command.
OK = 0
NO_PLAN = 1  # the model is fine but there is no plan / behaviour / the plan is invalid
BAD_INPUT = 2  # a file or argument could not be used
TIMEOUT = 3  # the search ran out of time or hit a bound


def command_modules() -> list[str]:
    """Every module of `sar.commands` not starting with `_` is a command (`import_legacy` → `import-legacy`)."""
    return sorted(m.name for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_"))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sar", description="Assistive behaviours for social robots.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in command_modules():
        importlib.import_module(f"sar.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return OK


if __name__ == "__main__":
    sys.exit(main())

"""The `sar` command: one entry point whose subcommands live in `sar/commands/`, one module each.

A command is its module plus a line in :data:`COMMANDS`. The module exposes ``register(subparsers)``,
which adds its parser and sets ``func`` to a function taking the parsed arguments and returning the exit
code. Only the chosen command's module is imported: the others appear in ``sar --help`` through their
line in the table, so a command never pays for another's imports (the recorder, asyncio, the
simulators...).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

# Exit codes shared by every command.
OK = 0
NO_PLAN = 1  # the model is fine but there is no plan / behaviour / the plan is invalid
BAD_INPUT = 2  # a file or argument could not be used
TIMEOUT = 3  # the search ran out of time or hit a bound

# Every command and its one-line help, as `sar --help` lists them; the module is `sar.commands.<name>`
# with `-` as `_`. tests/test_cli.py holds each line to the help its module registers.
COMMANDS: dict[str, str] = {
    "behave": "plan one assistive behaviour for an intent in a state",
    "behaviours": "count or list every distinct behaviour the models can produce",
    "check": "parse and validate HDDL files (domains compose; problems are checked against them)",
    "compare": "run one script on every simulated robot and compare their timing",
    "doctor": "check the stack: router, TLS, services, versions, clocks",
    "echo": "print what is put on a key, decoded as its message type",
    "import-legacy": "convert the original's models to standard HDDL",
    "nodes": "who is alive on the bus, with versions",
    "plan": "plan an HDDL problem",
    "pub": "put a message on a key, validated against the key's message type",
    "record": "record every message of a namespace to JSONL and MCAP files",
    "replay": "put a recording (JSONL or MCAP) back on the bus, with its timing",
    "secure": "make a deployment's certificates, users, passwords and access policy",
    "trace": "follow a live stack: one line per message, grouped by intent",
    "up": "run the whole stack here: router, services, simulated robots, live trace",
    "verify": "check that a plan solves a problem",
}


class _Formatter(argparse.HelpFormatter):
    """argparse's help formatter, given the terminal's width: left to find it, argparse imports shutil
    (and with it bz2 and lzma) in every process, a few milliseconds of a command's start."""

    def __init__(self, prog: str, **kwargs) -> None:
        kwargs.setdefault("width", _columns() - 2)  # the margin argparse keeps
        super().__init__(prog, **kwargs)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser with :class:`_Formatter`; the commands' subparsers are of this class too."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)


def _columns() -> int:
    """The width ``shutil.get_terminal_size()`` gives: ``$COLUMNS``, else stdout's terminal, else 80."""
    try:
        columns = int(os.environ.get("COLUMNS", ""))
    except ValueError:
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns if columns > 0 else 80


def module_name(command: str) -> str:
    """The module that implements ``command`` (`import-legacy` → `sar.commands.import_legacy`)."""
    return "sar.commands." + command.replace("-", "_")


def chosen_command(argv: Sequence[str]) -> str | None:
    """The command ``argv`` names: its first word that is not an option (`sar` itself has only ``-h``)."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg if arg in COMMANDS else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser for ``command``, registered in full by its module; with none, every command listed
    (for ``sar --help`` and the error that names an unknown one). A chosen command gets no stubs of the
    others: each costs argparse a parser of its own and a search for translations on disk."""
    parser = _Parser(prog="sar", description="Assistive behaviours for social robots.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    if command is not None:
        importlib.import_module(module_name(command)).register(sub)
        return parser
    for name, help_text in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(chosen_command(argv)).parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return OK


if __name__ == "__main__":
    sys.exit(main())

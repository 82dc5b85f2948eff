"""`sar check FILE...`: parse and validate HDDL domains and problems, listing every error."""

from __future__ import annotations

import argparse
import sys

from sar.cli import BAD_INPUT, OK
from sar.commands._common import load_model, report


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check", help="parse and validate HDDL files (domains compose; problems are checked against them)"
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="domain and problem files, in any order")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    domain, problems, found = load_model(args.files)
    if found:
        count = report(found)
        print(f"{count} error(s) in {len(args.files)} file(s)", file=sys.stderr)
        return BAD_INPUT
    assert domain is not None
    print(
        f"ok: domain '{domain.name}' ({len(domain.tasks)} tasks, {len(domain.methods)} methods, "
        f"{len(domain.actions)} actions) and {len(problems)} problem(s)"
    )
    return OK

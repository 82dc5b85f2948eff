"""``sar import-legacy FILE... -o OUT.hddl``: turn the original sarBehaviorGen models into standard HDDL.

Writes the standard domain and, beside it, its phrase lexicon (``OUT.lexicon.toml``, in the format of
``hddl/lexicon.toml``), prints the repair report, and checks the output with the project's own parser and
validator before writing it. With ``--task`` (and
``--facts``) it also writes a problem for one of the original's requests, e.g.
``--facts '(level l1)' --task 'confirm misty'``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sar.cli import BAD_INPUT, OK
from services.planner.errors import Diagnostic, HddlError
from services.planner.io.legacy import (
    Imported,
    format_report,
    import_legacy,
    legacy_problem,
    lexicon_toml,
)
from services.planner.io.parser import parse_domain, parse_problem
from services.planner.io.writer import write_domain, write_problem
from services.planner.model import Domain
from services.planner.validate import validate


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-legacy",
        help="convert the original's models to standard HDDL",
        description="Read models in the original sarBehaviorGen dialect (task-specific files first, as the "
        "original loaded them), write one standard HDDL domain and its phrase lexicon, and report every "
        "repair made on the way.",
    )
    parser.add_argument("files", nargs="+", metavar="FILE", help="legacy model files, tried in this order")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.hddl", help="the domain file to write")
    parser.add_argument("--name", help="the domain's name (default: the input files' names)")
    parser.add_argument("--summary", action="store_true", help="print only the count of each kind of repair")
    parser.add_argument(
        "--task", metavar="TASK", help="also write a problem for this request, e.g. 'instruct misty'"
    )
    parser.add_argument("--facts", default="", metavar="FACTS", help="the request's state, e.g. '(level l4)'")
    parser.add_argument(
        "--problem", metavar="PROBLEM.hddl", help="where to write it (default: OUT.problem.hddl)"
    )
    parser.set_defaults(func=run)


def lexicon_path(hddl: Path) -> Path:
    """Where a model's lexicon lives: ``x.hddl`` → ``x.lexicon.toml``."""
    return hddl.with_name(hddl.stem + ".lexicon.toml")


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    try:
        imported = import_legacy(*args.files, name=args.name)
        domain = _write_domain(imported, out, args.files)
        print(format_report(imported.repairs, details=not args.summary), end="")
        print(_summary(imported, out))
        if args.task:
            problem = Path(args.problem) if args.problem else out.with_name(out.stem + ".problem.hddl")
            _write_problem(imported, domain, args, problem)
    except HddlError as err:
        print(err, file=sys.stderr)
        return BAD_INPUT
    except OSError as err:
        print(f"sar import-legacy: cannot write: {err}", file=sys.stderr)
        return BAD_INPUT
    return OK


def _write_domain(imported: Imported, out: Path, sources: list[str]) -> Domain:
    """Write the domain and its lexicon; the domain as the project's parser reads it back."""
    # Checked first as imported, so that a problem is named at its place in the files read; then as
    # written and read back, which is what `sar plan` will see.
    _check(validate(imported.domain), "domain")
    text = write_domain(imported.domain)
    domain = parse_domain(text, str(out))
    _check(validate(domain), "domain")
    origin = "Imported by `sar import-legacy` from " + ", ".join(Path(s).name for s in sources) + "."
    out.write_text(
        f"; {origin}\n; Phrase wordings and integers: {lexicon_path(out).name}\n{text}", encoding="utf-8"
    )
    lexicon_path(out).write_text(
        lexicon_toml(imported.lexicon, f"Lexicon of {out.name}. {origin}"), encoding="utf-8"
    )
    return domain


def _check(problems: list[Diagnostic], what: str) -> None:
    """The output must pass the project's validator; nothing that fails it is written."""
    if problems:
        raise HddlError(
            [Diagnostic(f"the imported {what} does not validate: {d.message}", d.pos) for d in problems]
        )


def _write_problem(imported: Imported, domain: Domain, args: argparse.Namespace, path: Path) -> None:
    scenario = legacy_problem(imported, args.facts, args.task, name=path.stem.replace(".", "-"))
    _check(validate(imported.domain, scenario.problem), "problem")
    text = write_problem(scenario.problem)
    _check(validate(domain, parse_problem(text, str(path))), "problem")
    path.write_text(text, encoding="utf-8")
    if scenario.lexicon.phrases or scenario.lexicon.numbers:
        lexicon_path(path).write_text(
            lexicon_toml(scenario.lexicon, f"Lexicon of {path.name}."), encoding="utf-8"
        )
    for r in scenario.repairs:
        print(r)
    print(f"problem: {path}")


def _summary(imported: Imported, out: Path) -> str:
    d = imported.domain
    return (
        f"imported {len(d.methods)} methods, {len(d.tasks)} tasks, {len(d.actions)} actions, "
        f"{len(imported.lexicon.phrases)} phrases, {len(imported.lexicon.numbers)} integers "
        f"-> {out}, {lexicon_path(out)}"
    )

"""`sar behaviours count|list|reuse`: enumerate every distinct behaviour of the models.

The space is every intent crossed with every level, rapport, affect and gaze and with the task situations
of ``hddl/situations.toml``; every method choice the planner can make is explored. A behaviour is a
distinct symbolic action script (phrase symbols, before a wording is chosen). ``count`` also reports how
many arise under the deterministic ``first`` strategy, and with ``--rendered`` how many distinct scripts
the wordings make. ``reuse`` reports how much of the behaviour comes from the social library
(``services/planner/behaviour/reuse.py``). ``--domain`` picks a task domain of ``hddl/domains.toml``
(default: the first, tangram) with its models, lexicons and situations.
"""

from __future__ import annotations

import argparse
import json
import sys
from itertools import islice
from pathlib import Path

import msgspec

from sar.cli import BAD_INPUT, OK
from sar.commands._behaviour import add_model_arguments, load_planner
from sar.commands._common import report
from services.planner.behaviour import Census, behaviours, census, load_situations
from services.planner.behaviour.models import task_domain
from services.planner.behaviour.reuse import Reuse, reuse
from services.planner.errors import HddlError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("behaviours", help="count or list every distinct behaviour the models can produce")
    p.add_argument("action", choices=["count", "list", "reuse"])
    p.add_argument("--intent", nargs="+", action="extend", default=[], help="only these intents")
    p.add_argument(
        "--situations", default=None, metavar="FILE", help="task situations (default: the domain's)"
    )
    add_model_arguments(p)
    p.add_argument("--language", default=None, help="lexicon language for speech")
    p.add_argument("--rendered", action="store_true", help="count: also distinct scripts after wording")
    p.add_argument("--limit", type=int, default=None, help="list: at most this many behaviours")
    p.add_argument("--json", action="store_true", help="JSON (count) or one JSON script per line (list)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        planner = load_planner(args)
        situations = load_situations(
            Path(args.situations) if args.situations else task_domain(args.domain).situations
        )
        unknown = [i for i in args.intent if i not in planner.intents]
        if unknown:
            raise ValueError(f"unknown intent(s): {', '.join(unknown)} (known: {', '.join(planner.intents)})")
        intents = args.intent or None
        if args.action == "reuse":
            print_reuse(reuse(planner, situations), planner, args.json)
            return OK
        if args.action == "count":
            print_census(
                census(planner, situations, rendered=args.rendered, intents=intents), planner, args.json
            )
            return OK
        found = behaviours(planner, situations, intents)
        for intent, state, script in islice(found, args.limit):
            if args.json:
                rendered = planner.behaviour_of_symbolic(intent, script)
                print(json.dumps({"state": state, **rendered.paper()}, ensure_ascii=False))
            else:
                steps = " ".join(f"({' '.join((name, *a))})" for name, a in script)
                print(f"{intent} {_state_text(state)}: {steps}")
        return OK
    except HddlError as err:
        report(err.diagnostics)
        return BAD_INPUT
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return BAD_INPUT


def _state_text(state: dict[str, object]) -> str:
    return " ".join(f"{k}={v}" for k, v in state.items())


def print_census(c: Census, planner, as_json: bool) -> None:
    domain = planner.domain
    if as_json:
        data = msgspec.to_builtins(c)
        data.update(methods=len(domain.methods), tasks=len(domain.tasks))
        print(json.dumps(data, indent=2))
        return
    print(f"model: {len(domain.methods)} methods on {len(domain.tasks)} tasks ({', '.join(domain.sources)})")
    print(f"{'intent':<18}{'states':>8}{'plans':>8}{'unique':>8}{'first':>8}{'none':>6}")
    for i in c.intents:
        print(f"{i.intent:<18}{i.states:>8}{i.plans:>8}{i.unique:>8}{i.first:>8}{i.no_behaviour:>6}")
    print(f"{'all (distinct)':<18}{c.states:>8}{c.plans:>8}{c.unique:>8}{c.first:>8}")
    print(
        f"{c.unique} unique behaviours (distinct symbolic action scripts), {c.first} under the `first` strategy; "
        f"{c.seconds:.2f} s, {c.planner_calls} planner enumerations"
    )
    if c.rendered is not None:
        print(f"{c.rendered} distinct scripts once wordings are chosen")


def print_reuse(r: Reuse, planner, as_json: bool) -> None:
    if as_json:
        data = msgspec.to_builtins(r)
        for key in ("methods_declared", "tasks_declared", "methods_used", "applications", "actions"):
            data[key]["fraction"] = round(getattr(r, key).fraction, 4)
        print(json.dumps(data, indent=2))
        return
    print(f"model: {', '.join(planner.domain.sources)}; library: {r.library}")
    print(f"{'':<34}{'library':>9}{'domain':>9}{'library %':>11}")
    for label, share in (
        ("methods declared", r.methods_declared),
        ("tasks with methods", r.tasks_declared),
        ("methods used (any choice)", r.methods_used),
        ("method applications (`first`)", r.applications),
        ("robot actions emitted (`first`)", r.actions),
    ):
        print(f"{label:<34}{share.library:>9}{share.domain:>9}{100 * share.fraction:>10.1f}%")
    print(
        f"{r.states} census states, {r.no_behaviour} without a behaviour; library methods never used: "
        f"{', '.join(r.library_methods_unused) or 'none'}"
    )

"""What the behaviour commands (`behave`, `behaviours`, `compare`) share: the state and model options,
and loading the planner those options name. Kept apart from any one command so that none of them
imports another's module."""

from __future__ import annotations

import argparse
from pathlib import Path

from services.planner.behaviour import BehaviourPlanner
from services.planner.behaviour.models import domain_names, task_domain


def add_state_arguments(p: argparse.ArgumentParser) -> None:
    """The options every behaviour command shares: the state, the models, the lexicon and the language."""
    p.add_argument(
        "--state",
        nargs="+",
        action="extend",
        default=[],
        metavar="K=V",
        help="state descriptors, e.g. level=3 rapport=low 'next-move=small-blue-triangle spin clockwise'",
    )
    add_model_arguments(p)
    p.add_argument("--language", default=None, help="lexicon language for speech (default: the lexicon's)")


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    """Which models to plan with: a task domain of hddl/domains.toml, or HDDL files and lexicons."""
    p.add_argument(
        "--domain",
        default=None,
        metavar="NAME",
        help=f"task domain of hddl/domains.toml ({', '.join(domain_names())}; default: the first)",
    )
    p.add_argument(
        "--model", nargs="+", default=None, metavar="FILE", help="HDDL domain files (default: the domain's)"
    )
    p.add_argument(
        "--lexicon",
        nargs="+",
        default=None,
        metavar="FILE",
        help="phrase lexicons, merged in order (default: the domain's)",
    )


def parse_state(pairs: list[str]) -> dict[str, object]:
    """``k=v`` pairs as a state dict; integers become ints, a repeated key a list."""
    state: dict[str, object] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"state '{pair}' is not of the form key=value")
        parsed: object = int(value) if value.strip().isdigit() else value.strip()
        if key in state:
            old = state[key]
            state[key] = [*(old if isinstance(old, list) else [old]), parsed]
        else:
            state[key] = parsed
    return state


def load_planner(args: argparse.Namespace) -> BehaviourPlanner:
    """The planner the options name: ``--model``/``--lexicon`` override the ``--domain``'s files."""
    domain = task_domain(args.domain)  # a ValueError names the known domains
    models = [Path(m) for m in args.model] if args.model else list(domain.models)
    lexicons = [Path(p) for p in args.lexicon] if args.lexicon else list(domain.lexicons)
    return BehaviourPlanner.load(models, lexicons, language=args.language)

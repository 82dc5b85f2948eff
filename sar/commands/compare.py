"""`sar compare [SCRIPT | --intent I --state k=v ... | --census]`: one script on every simulated robot.

Runs the script (a JSON file in the paper's format, read by ``shared/paper_script.py`` as a bridge's
``POST /script`` reads it; or the behaviour the planner gives for ``--intent`` and ``--state``;
``--census``: every distinct behaviour of the model (of `--domain`, default tangram), one after another) on every robot's
simulator (in this process, or with ``--simulators processes`` each in a process of its own, as a robot
is a machine of its own) through their bridges' drivers and the shared script runner (the harness is
``shared/compare/``; each bridge's ``simulated.py`` says how its robot runs simulated), and reports per
action the calls each robot received, its start and completion times, substitutions and skips, any
command clamped into a robot's limits, and the largest start-time difference. Exit 1 if an action is lost
or fails on a robot, or two robots start an action more than ``--max-diff`` ms apart; 2 for a script
that cannot be read or planned.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from sar import robots as registry
from sar.cli import BAD_INPUT, NO_PLAN, OK
from sar.commands._behaviour import add_state_arguments, load_planner, parse_state
from services.planner.behaviour import BehaviourError, NoBehaviour
from shared import logs
from shared.compare import (
    MAX_START_DIFF,
    ORIGIN,
    Comparison,
    SimulatedRobot,
    as_script,
    compare,
    simulated_robots,
    simulator_processes,
)
from shared.messages import Action, ActionScript, MessageError
from shared.paper_script import read_script
from shared.robots import RobotEntryError


def simulated(names: Sequence[str] | None = None) -> tuple[SimulatedRobot, ...]:
    """The robots compared: every robot of the registry (``sar/robots.py``) that runs simulated (or those
    ``names`` names), each as its bridge package's ``simulated.py`` runs it."""
    robots = registry.simulated_robots()
    if names is None:
        return robots
    unknown = sorted(set(names) - {r.name for r in robots})
    if unknown:
        known = ", ".join(r.name for r in robots)
        raise RobotEntryError(f"--robots: no simulated robot {', '.join(unknown)} (there are: {known})")
    return tuple(r for r in robots if r.name in names)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="run one script on every simulated robot and compare their timing")
    p.add_argument("script", nargs="?", type=Path, help="a script in the paper's JSON format")
    p.add_argument("--intent", help="plan this intent's behaviour (with --state) instead of a file")
    p.add_argument("--census", action="store_true", help="every distinct behaviour of the model")
    add_state_arguments(p)
    p.add_argument("--seed", type=int, default=None, help="--intent: method choices and wordings seed")
    p.add_argument(
        "--scale",
        type=float,
        default=1.0,
        help="times every simulated duration (%(default)s; 0.1: 10x faster)",
    )
    p.add_argument(
        "--max-diff", type=float, default=MAX_START_DIFF * 1000, help="ms two starts may differ (%(default)g)"
    )
    p.add_argument(
        "--simulators",
        choices=("in-process", "processes"),
        default="in-process",
        help="run the simulators in this process (%(default)s) or each in a process of its own, as a robot",
    )
    p.add_argument(
        "--robots", nargs="+", metavar="NAME", help="only these robots (default: every registered one)"
    )
    p.add_argument("--json", action="store_true", help="the full comparison as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    logs.configure("compare", "compare", "error")
    if sum(map(bool, (args.script, args.intent, args.census))) != 1 or args.scale <= 0:
        print("error: give one of SCRIPT, --intent or --census, and a positive --scale", file=sys.stderr)
        return BAD_INPUT
    try:
        scripts = _scripts(args)
    except NoBehaviour as err:
        print(f"error: {err}", file=sys.stderr)
        return NO_PLAN
    except MessageError as err:
        print(f"error: {args.script}: {err}", file=sys.stderr)
        return BAD_INPUT
    except (BehaviourError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return BAD_INPUT
    try:
        robots = simulated(args.robots)
    except RobotEntryError as err:
        print(f"error: {err}", file=sys.stderr)
        return BAD_INPUT
    if args.simulators == "processes":
        with simulator_processes(robots, args.scale) as urls:
            results = asyncio.run(_compare_all(robots, scripts, args.scale, urls))
    else:
        results = asyncio.run(_compare_all(robots, scripts, args.scale))
    bad = 0
    for c in results:
        problems = c.problems(args.max_diff / 1000)
        bad += bool(problems)
        if args.json:
            print(json.dumps(c.to_builtins(), ensure_ascii=False))
        elif not args.census or problems:
            print(format_comparison(c, problems))
    if args.census or len(results) > 1:
        print(summary(results, bad), file=sys.stderr if args.json else sys.stdout)
    return 1 if bad else OK


def _scripts(args: argparse.Namespace) -> Iterable[ActionScript]:
    if args.census:
        return (script for _, _, script in census_scripts(domain=args.domain))
    if args.intent:
        planned = load_planner(args).plan(args.intent, parse_state(args.state), args.seed)
        actions = [Action(a.name, tuple(a.args)) for a in planned.action_list]
        return [as_script(planned.intent, planned.description, actions)]
    return [read_script(args.script.read_bytes(), origin=ORIGIN, robot="any")]


async def _compare_all(
    robots: Sequence[SimulatedRobot],
    scripts: Iterable[ActionScript],
    scale: float,
    urls: dict[str, str] | None = None,
) -> list[Comparison]:
    async with simulated_robots(robots, scale, urls=urls) as running:
        return [await compare(running, script, scale) for script in scripts]


def census_scripts(
    intents: Sequence[str] | None = None, domain: str | None = None
) -> Iterator[tuple[str, dict[str, Any], ActionScript]]:
    """Every distinct behaviour of a task domain's model (default: tangram; the census's unique scripts),
    first wording each."""
    from services.planner.behaviour import BehaviourPlanner, behaviours, default_planner, load_situations
    from services.planner.behaviour.models import task_domain

    bp = default_planner() if domain is None else BehaviourPlanner.for_domain(domain)
    situations = load_situations(task_domain(domain).situations)
    for intent, state, symbolic in behaviours(bp, situations, intents=intents):
        rendered = bp.behaviour_of_symbolic(intent, symbolic)
        yield intent, state, as_script(intent, rendered.description, rendered.action_list)


def format_comparison(c: Comparison, problems: list[str]) -> str:
    """Per action: each robot's events, times (ms since submission) and calls; then the verdict."""
    lines = [f"{c.script.intent}: {c.script.description}  (scale {c.scale:g})"]
    width = max((len(r) for a in c.actions for r in a.robots), default=0) + 1
    for a in c.actions:
        diff = "" if a.start_diff is None else f"  Δstart {a.start_diff * 1000:.1f} ms"
        lines.append(f"  [{a.index}] {a.action.name} {list(a.action.args)}{diff}")
        for robot, o in a.robots.items():
            lines.append(
                f"      {robot:<{width}}{_times(o.started, o.completed)}  {' → '.join(o.statuses) or 'LOST'}"
            )
            if o.substitute:
                lines.append(f"            substituted by {[(s.name, *s.args) for s in o.substitute]}")
            if o.skipped:
                lines.append(f"            skipped: {o.skipped}")
            if o.error:
                lines.append(f"            failed: {o.error}")
            lines += [f"            {raw}" for call in o.calls for raw in call.raw]
    status = ", ".join(f"{r} {s}" for r, s in c.script_status.items())
    lines.append(f"  script: {status}; max start difference {c.max_start_diff * 1000:.1f} ms")
    for robot, counts in sorted(c.clamps.items()):
        lines.append(f"  {robot} clamped into its limits: {_counts(counts)}")
    lines += [f"  PROBLEM: {p}" for p in problems] or ["  consistent"]
    return "\n".join(lines)


def _times(started: float | None, completed: float | None) -> str:
    def ms(t: float | None) -> str:
        return "-" if t is None else f"{t * 1000:.1f}"

    return f"start {ms(started):>8} ms  done {ms(completed):>8} ms"


def summary(results: list[Comparison], bad: int) -> str:
    worst = max((c.max_start_diff for c in results), default=0.0)
    subs: dict[str, dict[str, int]] = {}
    clamps: dict[str, dict[str, int]] = {}
    for c in results:
        for robot, found in c.clamps.items():
            counts = clamps.setdefault(robot, {})
            for name, n in found.items():
                counts[name] = counts.get(name, 0) + n
        for a in c.actions:
            for robot, o in a.robots.items():
                kind = "substituted" if o.substitute else "skipped" if o.skipped else ""
                if kind:
                    counts = subs.setdefault(robot, {})
                    key = f"{kind} {a.action.name}"
                    counts[key] = counts.get(key, 0) + 1
    parts: list[Any] = [
        f"{len(results)} scripts, {bad} inconsistent; max start difference {worst * 1000:.1f} ms"
    ]
    for robot, counts in sorted(subs.items()):
        parts.append(f"{robot}: {_counts(counts)}")
    for robot, counts in sorted(clamps.items()):
        parts.append(f"{robot} clamped into its limits: {_counts(counts)}")
    return "\n".join(parts)


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} x{n}" for k, n in sorted(counts.items()))

"""`sar up`: run the main job. For now: plan the example tangram problem, verify the plan, print it.

(The stack issue turns this into starting every service over Zenoh.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sar.cli import BAD_INPUT, NO_PLAN, OK
from sar.commands._common import load_planning_input, report
from services.planner.io.plan_format import write_ipc
from services.planner.plan import Status
from services.planner.search import plan
from services.planner.verify import verify

MODELS = Path(__file__).resolve().parents[2] / "hddl"
EXAMPLE = MODELS / "problems" / "instruct-spin.hddl"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="run the main job (for now: plan and verify the example tangram problem)")
    p.add_argument("--problem", default=str(EXAMPLE), help="the problem to plan (default: %(default)s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    domains = [str(MODELS / "social.hddl"), str(MODELS / "tangram.hddl")]
    loaded = load_planning_input(domains, args.problem)
    if loaded is None:
        return BAD_INPUT
    domain, problem = loaded
    print(f"planning {problem.name} with {', '.join(Path(d).name for d in domains)}")
    result = plan(domain, problem)
    if result.status is not Status.SOLVED or result.plan is None:
        print(f"{result.status.value}: {result.reason}")
        return NO_PLAN
    print(write_ipc(result.plan), end="")
    problems = verify(domain, problem, result.plan)
    if problems:
        report(problems)
        return NO_PLAN
    print(f"plan valid: {len(result.plan.steps)} actions, found in {result.seconds * 1000:.2f} ms")
    return OK

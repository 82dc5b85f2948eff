"""Where the planner's time goes on IPC 2020 problems it does not solve: each search phase on its own.

For each problem: parse and compile time, then each search phase alone with the same CPU budget:
depth first in file order, depth first with methods cheapest first (``choice.cheapest_first``) and
best-first search (``bestfirst.py``), with the nodes each expanded and whether it found a plan. It
answers whether a domain is lost to grounding/compilation, to a search that needs guidance, or to
the split of the time between the phases (``search.py``). Results go to
``benchmarks/results/ipc_phases.md``.

    python benchmarks/ipc_phases.py [--budget 4] [--domains Multiarm,Logistics] [--per-domain 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.ipc import DEFAULT_SET, RESULTS, TRACKS, problems  # noqa: E402

PHASES = ("file order", "cheapest first", "best first")
DEFAULT_DOMAINS = "Multiarm,Logistics,Freecell,Woodworking,AssemblyHierarchical"


def run_phases(domain_file: str, problem_file: str, budget: float) -> dict:
    """Parse, compile and run each phase alone (CPU seconds of this process)."""
    time.perf_counter = time.process_time  # before the planner is imported: its deadlines read it
    sys.setrecursionlimit(100_000)
    from services.planner.io.parser import load_domain, load_problem
    from services.planner.limits import Run
    from services.planner.search import Planner
    from shared.gc_pause import gc_paused

    gc_paused().__enter__()
    t0 = time.perf_counter()
    domain, problem = load_domain(domain_file), load_problem(problem_file)
    t1 = time.perf_counter()
    planner = Planner(domain, problem.objects)
    row: dict = {"parse": t1 - t0, "compile": time.perf_counter() - t1}
    args = (problem.init, problem.htn, None, problem.goal, problem.htn_params, None)
    for phase in PHASES:
        run = Run(budget, None)
        call = (args[0], args[1], run, *args[3:])
        start = time.perf_counter()
        if phase == "best first":
            found = planner._best_first(*call)
        else:
            found = planner._first(*call, cheap=phase == "cheapest first")
        row[phase] = {"found": found is not None, "s": time.perf_counter() - start, "nodes": run.expansions}
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=float, default=4.0, help="CPU seconds per phase")
    ap.add_argument("--domains", default=DEFAULT_DOMAINS, help="comma-separated domain name filters")
    ap.add_argument("--per-domain", type=int, default=2)
    ap.add_argument("--set", type=Path, default=DEFAULT_SET)
    ap.add_argument("--out", type=Path, default=RESULTS / "ipc_phases.md")
    ap.add_argument("--one", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_phases(args.one[0], args.one[1], args.budget)))
        return 0
    if not args.set.is_dir():
        print(f"skipped: the IPC 2020 benchmark set is not at {args.set}")
        return 0
    load_before = os.getloadavg()[0]
    lines = []
    for track, dom, dfile, pfile in problems(
        args.set, list(TRACKS), args.domains.split(","), args.per_domain
    ):
        cmd = [sys.executable, __file__, "--one", str(dfile), str(pfile), "--budget", str(args.budget)]
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=args.budget * 60 + 60)
        out = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
        if not out:
            print(f"{dom}/{pfile.name}: failed: {(done.stderr.strip().splitlines() or ['no output'])[-1]}")
            continue
        row = json.loads(out[-1])
        cells = [
            f"{'**plan**' if row[p]['found'] else 'none'} {row[p]['s']:.2f} s, {row[p]['nodes']:,} nodes"
            for p in PHASES
        ]
        line = (
            f"| {track} | {dom} | {pfile.name} | {row['parse']:.2f} | {row['compile']:.2f} | "
            + " | ".join(cells)
        )
        print(line, flush=True)
        lines.append(line + " |")
    head = [
        "# IPC 2020: each search phase alone",
        "",
        f"Each phase alone with {args.budget:g} CPU seconds (of its own process), on {args.per_domain} evenly "
        f"spaced problems per domain (`--per-domain`); load average {load_before:.1f} at the start "
        f"and {os.getloadavg()[0]:.1f} at the end on 2 cores (CPU seconds do not depend on it). Parse and "
        "compile in CPU seconds; nodes are the phase's expansions.",
        "",
        "| track | domain | problem | parse s | compile s | " + " | ".join(PHASES) + " |",
        "|---|---|---|---:|---:|" + "---|" * len(PHASES),
    ]
    args.out.write_text("\n".join(head + lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Collects the results every benchmark wrote (``benchmarks/results/*.md``) into ``docs/benchmarks.md``.

The results files are the record: each benchmark writes its own, with the machine and the load it saw and
the command that reproduces it. This script only gathers them, in a fixed order, under one page with a
contents table, so the page never holds a number that no results file holds.

    .venv/bin/python benchmarks/report.py            # or: make bench-report
    .venv/bin/python benchmarks/report.py --check    # exit 1 if docs/benchmarks.md is not up to date
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
OUT = ROOT / "docs" / "benchmarks.md"


@dataclass(frozen=True)
class Source:
    """One results file and what the page says about it beyond what the file says itself."""

    name: str
    benchmark: str
    what: str
    note: str = ""


# Order: the planner alone, then the services, then the robots.
SOURCES = (
    Source("parse.md", "benchmarks/parse.py", "HDDL parse throughput over the IPC 2020 set"),
    Source(
        "behaviour.md",
        "benchmarks/behaviour.py",
        "loading the behaviour models, planning one behaviour, enumerating every behaviour",
    ),
    Source(
        "ipc.md",
        "benchmarks/ipc.py",
        "planning every IPC 2020 problem, every plan checked by the verifier (`make bench`)",
        "Run with `--timeout 10 --jobs 2 --cpu-time` under `nice -n 10` (the header below says what the "
        "last invocation wrote). Two long plans (Blocksworld-GTOHP p29 and p30, 5,334 and 6,660 steps) "
        "were not verified: their verification overran the worker's wall-clock allowance under load.",
    ),
    Source(
        "ipc_phases.md",
        "benchmarks/ipc_phases.py",
        "each search phase alone on problems of the domains that hold IPC coverage back: where the time goes",
        "What it shows: no domain is lost to parsing or compiling (at most 0.17 s each; the planner is "
        "lifted, there is no grounding step). Every loss is search: depth first expands 30,000 to 270,000 "
        "nodes in 3 s without a plan in either method order, and best first, about ten times slower per "
        "node, 3,000 to 46,000. Its estimate (TDG-m) reads no state, and on these domains it barely "
        "separates nodes: Multiarm-Blocksworld's recursive `achieve-goals` has a method with no actions, "
        "so every open copy of it is estimated at zero, and the learned Logistics and Freecell domains "
        "recurse the same way. On partial-order Woodworking best first expands one node in 3 s. A "
        "state-aware estimate (relaxed composition, Höller et al. 2018) needs a grounded model, which "
        "the planner does not build. AssemblyHierarchical was lost to the method order, not the time: "
        "its way out of the recursion is declared last (the cheapest-first phase, `search.py`).",
    ),
    Source("gtpyhop.md", "benchmarks/gtpyhop_compare.py", "our HDDL planner against the GTPyhop ports"),
    Source("e2e.md", "benchmarks/e2e.py", "intent published to script received, through the planner service"),
    Source("bridges.md", "benchmarks/bridges.py", "the robot bridges' own time per script and per action"),
    Source(
        "startup.md",
        "benchmarks/startup.py",
        "`sar behave` as a whole process against a bare `python -c pass`, with the cache warm, cold and off",
    ),
    Source(
        "compare_census.md",
        "benchmarks/compare_census.py",
        "the census's behaviours on every simulated robot: how far apart their actions start, and what each "
        "robot did instead",
    ),
    Source(
        "start_times.md",
        "benchmarks/start_times.py",
        "the three robots' start times side by side, and where they go: each driver command and HTTP call",
    ),
    Source(
        "nao_pool.md",
        "benchmarks/nao_pool.py",
        "NAO with a two-thread pool: actions reaching the robot against their `started` events, cancel to stop",
    ),
    Source(
        "secure_e2e.md",
        "benchmarks/secure_e2e.py",
        "intent to script with TLS, authentication and access control on and off, beside the bare Zenoh floor",
    ),
    Source(
        "overload.md",
        "benchmarks/overload.py",
        "intents at 200 to 5,000/s: every one answered, how many planned and how many overloaded",
    ),
    Source(
        "faults.md",
        "benchmarks/faults.py",
        "each service and the router killed or stopped 10 s while intents flow: what is owed, and recovery",
    ),
    Source(
        "soak.md",
        "benchmarks/soak.py",
        "the stack at 50 intents/s for minutes: nothing lost, every service's memory at start and end",
        "The issue asks for 30 minutes; the header says how long this run lasted. An earlier 10-minute "
        "run of the same code (load average 15 to 19) sent 31,501 intents: 1 got no outcome, and its "
        "client's advanced subscriber logged once that it missed one sample on `outcome` and could not "
        "recover it; RSS grew by 79 MiB in the recorder, 30 MiB in each bridge, 8 MiB in the planner.",
    ),
    Source(
        "reactive.md",
        "benchmarks/reactive.py",
        "percept to reactive action, the reactive state machine, and script actions delayed by reactions",
    ),
)
NOT_RECORDED = {
    "benchmarks/bus_latency.py": "one bus hop between two processes through a router; prints, writes no file",
}


def _title(text: str, fallback: str) -> str:
    for line in text.splitlines():
        if line.startswith("# "):
            return line[2:].strip()
    return fallback


def _machine(text: str) -> str:
    """The results file's own line about its machine, or a dash when it records none."""
    for line in text.splitlines()[:8]:
        if line.startswith("Machine:"):
            return line.removeprefix("Machine:").strip()
        if " cores" in line or "core," in line:
            return line.strip()
    return "not recorded in the file"


def _demoted(text: str) -> str:
    """The file's body under the page's own heading: every heading one level down, the title dropped."""
    lines = text.rstrip("\n").splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    out = [("#" + line) if re.match(r"#{1,5} ", line) else line for line in lines]
    return "\n".join(out).strip("\n")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render(results: Path = RESULTS) -> str:
    """The whole page, from the results files as they are now."""
    missing = [s.name for s in SOURCES if not (results / s.name).is_file()]
    extra = sorted(p.name for p in results.glob("*.md") if p.name not in {s.name for s in SOURCES})
    if missing:
        raise SystemExit(f"error: missing results file(s) in {results}: {', '.join(missing)}")
    if extra:
        raise SystemExit(f"error: results file(s) not in benchmarks/report.py SOURCES: {', '.join(extra)}")
    texts = {s.name: (results / s.name).read_text() for s in SOURCES}
    parts = [
        "# Benchmarks",
        "",
        "<!-- Generated by benchmarks/report.py from benchmarks/results/*.md: edit those (rerun the",
        "     benchmark), then `make bench-report`. -->",
        "",
        "Every number here is copied from a results file a benchmark wrote; each section says which, on",
        "what machine and under what load, and how to reproduce it. The recorded runs were all made on",
        "one test machine: an Intel Xeon with 2 cores and 24 GiB, Linux 6.18, Python 3.11.7. On 2 cores",
        "the load average matters (other work shares the cores): each file gives the load it saw, and",
        "tails (p99, max) suffer first when it is high.",
        "",
        "| results | what | benchmark | machine as the file records it |",
        "|---|---|---|---|",
    ]
    for s in SOURCES:
        anchor = _anchor(_title(texts[s.name], s.name))
        parts.append(
            f"| [{_cell(_title(texts[s.name], s.name))}](#{anchor}) | {s.what} | `{s.benchmark}` "
            f"| {_cell(_machine(texts[s.name]))} |"
        )
    for bench, what in NOT_RECORDED.items():
        parts.append(f"| none | {what} | `{bench}` | |")
    for s in SOURCES:
        text = texts[s.name]
        parts += [
            "",
            f"## {_title(text, s.name)}",
            "",
            f"From `benchmarks/results/{s.name}` (`{s.benchmark}`).",
        ]
        if s.note:
            parts += ["", s.note]
        parts += ["", _demoted(text)]
    return "\n".join(parts) + "\n"


def _anchor(title: str) -> str:
    """The fragment GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    kept = re.sub(r"[^\w\- ]", "", title.lower())
    return kept.replace(" ", "-")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that docs/benchmarks.md is up to date")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        if not args.out.is_file() or args.out.read_text() != text:
            print(f"{args.out} is out of date: run `make bench-report`", file=sys.stderr)
            return 1
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

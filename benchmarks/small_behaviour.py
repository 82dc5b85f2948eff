"""How long one small behaviour takes to plan with a compiled planner reused across calls.

The model (``tests/data/search/assist-domain.hddl``) decomposes one intent into 12 actions through 6
compound tasks over a 7-fact state, the size of the paper's behaviours. The planner is compiled once;
each call plans from scratch (state reset, search, plan and decomposition tree built). Prints p50/p99
per strategy, and writes them to ``benchmarks/results/small_behaviour.md``.

    python benchmarks/small_behaviour.py [--calls 5000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from services.planner.io.parser import load_domain, load_problem  # noqa: E402
from services.planner.search import Planner  # noqa: E402

DATA = ROOT / "tests" / "data" / "search"


def timings(calls: int, **kw: object) -> list[float]:
    domain = load_domain(DATA / "assist-domain.hddl")
    problem = load_problem(DATA / "assist.hddl")
    planner = Planner(domain, problem.objects)
    facts, tasks = problem.init, problem.htn
    out = []
    for i in range(calls):
        if kw.get("strategy") == "random":
            kw["seed"] = i
        start = time.perf_counter()
        result = planner.solve(facts, tasks, **kw)  # type: ignore[arg-type]
        out.append(time.perf_counter() - start)
        assert result.plan is not None  # `random` may pick the plainer methods: fewer steps
    return out


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(int(q * len(ordered)), len(ordered) - 1)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "small_behaviour.md")
    args = ap.parse_args(argv)
    lines = [
        "# Planning one small behaviour with a compiled planner",
        "",
        f"{args.calls} calls each; 12 actions, 6 decompositions, 7 facts (`tests/data/search/assist*.hddl`).",
        "",
        "| strategy | p50 ms | p99 ms | mean ms |",
        "|---|---:|---:|---:|",
    ]
    for label, kw in (("first", {}), ("random (seed = call number)", {"strategy": "random"})):
        t = timings(args.calls, **kw)
        ms = [x * 1000 for x in t]
        lines.append(
            f"| {label} | {percentile(ms, 0.5):.4f} | {percentile(ms, 0.99):.4f} | {statistics.mean(ms):.4f} |"
        )
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

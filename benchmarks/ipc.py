"""Run the planner over the IPC 2020 HTN benchmarks and tabulate coverage, validity and time.

Every problem runs in its own subprocess (a crash or a runaway search cannot take the run down) with a
time limit for parsing plus search (``--timeout``, default 10 s); every plan found is checked by the
project's verifier. Results go to ``benchmarks/results/ipc.md`` (and the raw rows to ``ipc.json``).

    python benchmarks/ipc.py [--timeout 10] [--jobs 2] [--domains Childsnack,Transport] [--tracks total-order]
                             [--per-domain N]   # a sample: N problems per domain, evenly spaced by name
                             [--cpu-time]       # the limit counts the worker's CPU seconds, not wall-clock

``--cpu-time`` is for a shared, busy machine, where a wall-clock limit measures the other users' load:
each worker then runs on the process's CPU clock (the planner's deadlines and the reported times are
CPU seconds of that process), so a problem gets the same computation whatever else runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SET = ROOT.parent / "shared" / "benchmarks" / "ipc2020"
RESULTS = ROOT / "benchmarks" / "results"
TRACKS = ("total-order", "partial-order")
VERIFY_GRACE = 60.0  # seconds past the limit a worker may take to verify its plan before it is killed
CPU_WALL_FACTOR = 20  # with --cpu-time: wall-clock seconds per CPU second before a worker is killed


def problems(
    base: Path, tracks: list[str], domains: list[str], per_domain: int = 0
) -> list[tuple[str, str, Path, Path]]:
    """(track, domain, domain file, problem file) for every problem, in name order (``per_domain``:
    only that many per domain, evenly spaced)."""
    found = []
    for track in tracks:
        for folder in sorted(p for p in (base / track).iterdir() if p.is_dir()):
            if domains and not any(d.lower() in folder.name.lower() for d in domains):
                continue
            probs = [
                p
                for p in sorted(folder.glob("*.hddl"))
                if p.name != "domain.hddl" and not p.stem.endswith("-domain")
            ]
            if per_domain and len(probs) > per_domain:
                probs = [probs[i * len(probs) // per_domain] for i in range(per_domain)]
            for prob in probs:
                own = prob.with_name(prob.stem + "-domain.hddl")
                dom = own if own.exists() else folder / "domain.hddl"
                if dom.exists():
                    found.append((track, folder.name, dom, prob))
    return found


def run_one(domain_file: str, problem_file: str, timeout: float, cpu_time: bool = False) -> dict:
    """Parse, plan and verify one problem in this process; the result as a JSON-able row."""
    if cpu_time:
        # Before the planner is imported, so every deadline it sets and checks reads the CPU clock.
        time.perf_counter = time.process_time
    sys.path.insert(0, str(ROOT))
    from services.planner.io.parser import load_domain, load_problem
    from services.planner.search import plan
    from shared.gc_pause import gc_paused

    gc_paused().__enter__()  # this process only parses, plans and verifies (shared/gc_pause.py)
    row: dict = {"status": "error", "parse": 0.0, "search": 0.0, "valid": None, "steps": 0}
    t0 = time.perf_counter()
    domain = load_domain(domain_file)
    problem = load_problem(problem_file)
    row["parse"] = time.perf_counter() - t0
    result = plan(domain, problem, timeout=max(timeout - row["parse"], 0.01))
    row["search"] = time.perf_counter() - t0 - row["parse"]
    row["status"] = result.status.value
    row["reason"] = result.reason
    if result.plan is not None:
        row["steps"] = len(result.plan.steps)
        # Report the planning result first: if verifying overruns, the parent still has it.
        print(json.dumps({**row, "problems": ["not verified: the verifier ran out of time"]}), flush=True)
        try:
            from services.planner.verify import verify
        except ImportError:
            row["valid"] = None
        else:
            try:
                problems = deep_call(verify, domain, problem, result.plan)
            except Exception as err:  # a verifier bug must not hide the planner's result
                row["valid"] = None
                row["problems"] = [f"verifier crashed: {type(err).__name__}: {str(err)[:200]}"]
            else:
                row["valid"] = not problems
                row["problems"] = [str(p) for p in problems[:3]]
    return row


def deep_call(fn, *args):  # noqa: ANN001, ANN201 - a thin helper for the verifier call only
    """``fn(*args)`` in a thread with a large stack and recursion limit: the verifier recurses once
    per task of a root network, and plans here have tens of thousands of them."""
    out: dict = {}

    def target() -> None:
        try:
            out["value"] = fn(*args)
        except BaseException as err:  # handed back to the caller
            out["error"] = err

    sys.setrecursionlimit(1_000_000)
    threading.stack_size(1 << 30)
    worker = threading.Thread(target=target)
    worker.start()
    worker.join()
    if "error" in out:
        raise out["error"]
    return out["value"]


def run_subprocess(domain_file: Path, problem_file: Path, timeout: float, cpu_time: bool = False) -> dict:
    """One problem in a fresh interpreter, killed if it overruns its limit by more than a grace period
    (on the wall clock: with ``cpu_time``, a generous multiple of the CPU limit)."""
    cmd = [sys.executable, __file__, "--one", str(domain_file), str(problem_file), "--timeout", str(timeout)]
    cmd += ["--cpu-time"] if cpu_time else []
    wall = timeout * CPU_WALL_FACTOR if cpu_time else timeout
    start = time.perf_counter()
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=wall + VERIFY_GRACE, cwd=ROOT)
    except subprocess.TimeoutExpired as err:
        out = err.stdout.decode() if isinstance(err.stdout, bytes) else (err.stdout or "")
        partial = [ln for ln in out.splitlines() if ln.startswith("{")]
        if partial:
            return json.loads(partial[-1])
        return {"status": "killed", "parse": 0.0, "search": time.perf_counter() - start, "valid": None}
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return {"status": "error", "parse": 0.0, "search": 0.0, "valid": None, "reason": tail[:200]}
    row = json.loads(lines[-1])
    if done.returncode != 0:  # died while verifying: the planning result stands, unverified
        row["problems"] = [f"verifier crashed (exit status {done.returncode})"]
    return row


def solved(row: dict, timeout: float) -> bool:
    return row["status"] == "solved" and row["parse"] + row["search"] <= timeout


def table(rows: list[dict], timeout: float) -> str:
    """Markdown tables, one per track: per domain solved/total, valid, median/max time, parse time."""
    out = []
    for track in TRACKS:
        mine = [r for r in rows if r["track"] == track]
        if not mine:
            continue
        out += [
            f"### {track}",
            "",
            "| domain | solved | valid | median s | max s | median parse s |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for dom in sorted({r["domain"] for r in mine}):
            out.append(_line(dom, [r for r in mine if r["domain"] == dom], timeout))
        out.append(_line("**total**", mine, timeout))
        out.append("")
    return "\n".join(out)


def _line(name: str, rows: list[dict], timeout: float) -> str:
    ok = [r for r in rows if solved(r, timeout)]
    valid = sum(1 for r in ok if r.get("valid"))
    times = [r["parse"] + r["search"] for r in ok]
    parse = [r["parse"] for r in rows if r["parse"]]
    med = f"{statistics.median(times):.3f}" if times else "-"
    top = f"{max(times):.3f}" if times else "-"
    mparse = f"{statistics.median(parse):.3f}" if parse else "-"
    return f"| {name} | {len(ok)}/{len(rows)} | {valid} | {med} | {top} | {mparse} |"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds per problem (parse + search)")
    ap.add_argument("--jobs", type=int, default=2, help="problems run at once")
    ap.add_argument("--domains", default="", help="comma-separated domain name filters (substring match)")
    ap.add_argument("--tracks", default=",".join(TRACKS), help="comma-separated tracks")
    ap.add_argument("--per-domain", type=int, default=0, help="a sample: at most N problems per domain")
    ap.add_argument("--set", type=Path, default=DEFAULT_SET, help="the ipc2020 benchmark folder")
    ap.add_argument("--out", type=Path, default=RESULTS / "ipc.md")
    ap.add_argument("--resume", action="store_true", help="keep the rows of an interrupted run (<out>.jsonl)")
    ap.add_argument("--cpu-time", action="store_true", help="limit and times in CPU seconds per worker")
    ap.add_argument("--one", nargs=2, metavar=("DOMAIN", "PROBLEM"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(args.one[0], args.one[1], args.timeout, args.cpu_time)))
        return 0
    if not args.set.is_dir():
        print(f"skipped: the IPC 2020 benchmark set is not at {args.set}")
        return 0
    todo = problems(
        args.set,
        [t for t in args.tracks.split(",") if t],
        [d for d in args.domains.split(",") if d],
        args.per_domain,
    )
    log = args.out.with_suffix(".jsonl")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done = _load_rows(log) if args.resume else []
    if not args.resume:
        log.write_text("")
    load_start = os.getloadavg()[0]
    rows = _run_all(todo, args.timeout, args.jobs, done, log, args.cpu_time)
    report = _report(rows, args.timeout, args.jobs, args.cpu_time, (load_start, os.getloadavg()[0]))
    args.out.write_text(report)
    args.out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    print(report)
    return 0


def _load_rows(log: Path) -> list[dict]:
    if not log.exists():
        return []
    return [json.loads(line) for line in log.read_text().splitlines() if line.strip()]


def _run_all(
    todo: list[tuple[str, str, Path, Path]],
    timeout: float,
    jobs: int,
    done: list[dict],
    log: Path,
    cpu_time: bool = False,
) -> list[dict]:
    """Run every problem of ``todo`` not already in ``done``. Each finished row is appended to ``log``
    at once, so an interrupted run can be resumed with ``--resume``."""
    rows: list[dict] = list(done)
    seen = {(r["track"], r["domain"], r["problem"]) for r in done}
    lock = threading.Lock()

    def one(job: tuple[str, str, Path, Path]) -> dict:
        track, dom, dfile, pfile = job
        row = run_subprocess(dfile, pfile, timeout, cpu_time)
        row.update(track=track, domain=dom, problem=pfile.name)
        with lock:
            rows.append(row)
            with log.open("a") as out:
                out.write(json.dumps(row) + "\n")
        valid = {True: "valid", False: "INVALID", None: ""}[row.get("valid")]
        total = row["parse"] + row["search"]
        note = row.get("reason", "") if row["status"] != "solved" else valid
        print(
            f"[{len(rows)}/{len(todo)}] {track}/{dom}/{pfile.name}: {row['status']} {total:.2f} s {note}",
            flush=True,
        )
        return row

    left = [job for job in todo if (job[0], job[1], job[3].name) not in seen]
    with ThreadPoolExecutor(max_workers=max(jobs, 1)) as pool:
        list(pool.map(one, left))
    order = {(job[0], job[1], job[3].name): i for i, job in enumerate(todo)}
    return sorted(rows, key=lambda r: order.get((r["track"], r["domain"], r["problem"]), len(order)))


def _report(
    rows: list[dict],
    timeout: float,
    jobs: int,
    cpu_time: bool = False,
    load: tuple[float, float] | None = None,
) -> str:
    clock = "CPU seconds of the worker process" if cpu_time else "s wall-clock"
    busy = f" Load average {load[0]:.1f} at the start and {load[1]:.1f} at the end (2 cores)." if load else ""
    head = [
        "# IPC 2020 HTN benchmarks",
        "",
        f"Time limit {timeout:g} {clock} per problem (parse + search), {jobs} jobs at once, strategy `first`. "
        "A problem counts as solved when a plan was found within the limit; `valid` counts the solved "
        "ones the verifier (`sar verify`, strict: each id list in an order the ordering allows) accepted. "
        f"Times are parse + search of solved problems.{busy}",
        "",
    ]
    return "\n".join(head) + table(rows, timeout) + "\n"


if __name__ == "__main__":
    sys.exit(main())

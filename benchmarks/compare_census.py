"""Every behaviour of the tangram model on every simulated robot of the registry: do they start each action
together?

Runs every distinct behaviour of the census (``sar.commands.compare.census_scripts``, 7158) through ``sar compare``'s
machinery: every registered robot's driver (``sar/robots.py``) under the shared script runner, each against
its simulator speaking its real protocol, the same script submitted to all at once. Per behaviour it keeps the largest
difference between the robots' start times of one action (the issue's target: within 50 ms for every
behaviour), what was lost (an action neither started, skipped nor failed: must never happen) or failed,
and which robot started late. A behaviour over 50 ms runs once more at the end of its worker's pass;
both runs are reported. Any behaviour over ``--detail-ms`` (10; the issue asks for 30) keeps its full
comparison (``Comparison.to_builtins``) and what else went on meanwhile: the comparing process's
garbage-collector passes, how late its loop woke, how busy the machine was and how much of it the
hypervisor took (``/proc/stat``).

- ``--scale``: simulated time (Pauses, speech, motion) runs at this fraction of real time; 0.05 (1/20),
  as ``tests/test_compare.py``: faster would squeeze 200 ms Pauses below a Misty HTTP call's own time,
  so commands for one part would pile up as they never do at real speed, and the run would measure that.
- ``--simulators``: ``processes`` (default) runs each simulator in a process of its own, as a robot is a
  machine of its own; ``in-process`` runs them on the comparing process's loop and qi threads (as
  ``sar compare`` does), where a simulator's work delays the other robot's client too.
- ``--workers N``: N independent pairs of simulated robots, each in its own process(es), each taking every
  N-th behaviour. Default 2: on the 2-core machine two pairs gave the same numbers as one (the first 2000
  behaviours: p99 6.77 ms against 6.40, max 9.49 against 9.26) in half the time; four began to show
  in the tail (p99 8.08, max 10.64). See the results' notes.
- ``--limit N``: only the first N behaviours (a quick run; the results file is then not the census's).
- ``--every K``: only every K-th behaviour of the census (0, K, 2K, …: every intent's behaviours, a
  K-th of the time; the results file says which were run).

Writes ``benchmarks/results/compare_census.md`` and ``.json`` (per behaviour its largest start difference,
and the full detail of any over ``--detail-ms``).

    .venv/bin/python benchmarks/compare_census.py [--scale 0.05] [--workers 2] [--limit N] [--every K]
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections import Counter, defaultdict
from contextlib import AsyncExitStack, ExitStack
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from machine import describe as machine  # noqa: E402

from sar.commands.compare import census_scripts, simulated  # noqa: E402
from shared.compare import (  # noqa: E402
    MAX_START_DIFF,
    Comparison,
    as_script,
    compare,
    simulated_robots,
    simulator_processes,
)

RESULTS = Path(__file__).with_name("results") / "compare_census.md"
DETAIL_MS = 10.0  # behaviours over this keep their full comparison (the issue asks for those over 30)
LIMIT_MS = MAX_START_DIFF * 1000


# ---- one worker: a pair of simulated robots, every N-th behaviour ------------------------------------
class Watch:
    """What else happened while one behaviour ran: this process's garbage-collector passes, how late its
    loop woke (a task that sleeps ``TICK`` s at a time notes its lateness) and how busy the machine was."""

    TICK = 0.005

    def __init__(self) -> None:
        self.passes: list[tuple[int, float]] = []  # (generation, ms) since :meth:`begin`
        self.lag = 0.0  # s: the loop's largest lateness since :meth:`begin`
        self._gc_start = 0.0
        self._busy = _cpu_jiffies()
        gc.callbacks.append(self._note)

    def _note(self, phase: str, info: dict[str, Any]) -> None:
        now = time.perf_counter()
        if phase == "start":
            self._gc_start = now
        else:
            self.passes.append((info["generation"], round((now - self._gc_start) * 1000, 3)))

    async def ticker(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            before = loop.time()
            await asyncio.sleep(self.TICK)
            self.lag = max(self.lag, loop.time() - before - self.TICK)

    def begin(self) -> None:
        self.passes, self.lag, self._busy = [], 0.0, _cpu_jiffies()

    def end(self) -> dict[str, Any]:
        busy, steal, total = (now - then for now, then in zip(_cpu_jiffies(), self._busy, strict=True))
        return {
            "gc": self.passes,
            "lag_ms": round(self.lag * 1000, 3),
            "machine_busy": round(busy / total, 3) if total else None,  # of all cores, all processes
            "steal": round(steal / total, 3) if total else None,  # taken by the hypervisor
        }


def _cpu_jiffies() -> tuple[int, int, int]:
    """(busy, stolen, total) CPU time of the whole machine so far, from /proc/stat (zeros elsewhere)."""
    try:
        with open("/proc/stat") as stat:
            fields = [int(v) for v in stat.readline().split()[1:]]
    except (OSError, ValueError):
        return 0, 0, 0
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    steal = fields[7] if len(fields) > 7 else 0
    return sum(fields) - idle, steal, sum(fields)


def record(i: int, c: Comparison, seen: dict[str, Any], detail_ms: float) -> dict[str, Any]:
    """What the parent keeps of one comparison (and the full comparison when over ``detail_ms``)."""
    worst: dict[str, Any] | None = None
    diffs = []
    for a in c.actions:
        d = a.start_diff
        if d is None:
            continue
        starts = {r: o.started for r, o in a.robots.items()}
        late = max(starts, key=lambda r: starts[r])  # type: ignore[arg-type, return-value]
        diffs.append((a.action.name, late, round(d * 1000, 3)))
        if worst is None or d * 1000 > worst["ms"]:
            worst = {"index": a.index, "action": a.action.name, "late": late, "ms": round(d * 1000, 3)}
    instead: dict[
        str, dict[str, int]
    ] = {}  # robot → "TiltHead → LookInDirection" / "SetEyes skipped" → count
    for a in c.actions:
        for robot, o in a.robots.items():
            if o.substitute:
                what = f"{a.action.name} → {' + '.join(x.name for x in o.substitute)}"
            elif o.skipped:
                what = f"{a.action.name} skipped"
            else:
                continue
            instead.setdefault(robot, {})[what] = instead.setdefault(robot, {}).get(what, 0) + 1
    out: dict[str, Any] = {
        "i": i,
        "instead": instead,
        "intent": c.script.intent,
        "max_ms": round(c.max_start_diff * 1000, 3),
        "worst": worst,
        "lost": c.lost(),
        "failed": c.failed(),
        "interrupted": [
            (a.index, r, o.interrupted) for a in c.actions for r, o in a.robots.items() if o.interrupted
        ],
        "status": c.script_status,
        "clamps": c.clamps,
        "full_gc": [ms for g, ms in seen["gc"] if g == 2],
        "lag_ms": seen["lag_ms"],
        "machine_busy": seen["machine_busy"],
        "steal": seen["steal"],
        "diffs": diffs,
    }
    if out["max_ms"] > detail_ms:
        out["gc"] = seen["gc"]
        out["detail"] = c.to_builtins()
    return out


async def work(args: argparse.Namespace) -> None:
    """Run this worker's share of the census; one JSON line a behaviour on stdout, then a summary line."""
    chosen = [(i, script) for i, (_, _, script) in enumerate(list(census_scripts())[: args.limit])]
    chosen = chosen[:: args.every]
    mine = [(i, script) for k, (i, script) in enumerate(chosen) if k % args.workers == args.worker]
    watch = Watch()
    out = sys.stdout

    def emit(kind: str, body: dict[str, Any]) -> None:
        out.write(json.dumps({"kind": kind, **body}) + "\n")
        out.flush()

    async def run(i: int, script: Any) -> dict[str, Any]:
        watch.begin()
        c = await compare(robots, script, args.scale)
        return record(i, c, watch.end(), args.detail_ms)

    async with AsyncExitStack() as stack:
        urls = None
        if args.simulators == "processes":
            urls = stack.enter_context(simulator_processes(simulated(), args.scale))
        robots = await stack.enter_async_context(simulated_robots(simulated(), args.scale, urls=urls))
        ticker = asyncio.get_running_loop().create_task(watch.ticker())
        stack.callback(ticker.cancel)
        emit("ready", {"worker": args.worker})
        await asyncio.to_thread(sys.stdin.readline)  # the others' setting up would disturb this one's runs
        wall, cpu = time.perf_counter(), time.process_time()
        late: list[tuple[int, Any]] = []
        for i, script in mine:
            found = await run(i, script)
            found["at_s"] = round(time.perf_counter() - wall, 1)
            emit("first", found)
            if found["max_ms"] > LIMIT_MS:
                late.append((i, script))
        for i, script in late:  # once more, at the end: not in the moment that made it late
            again = as_script(script.intent, script.description, script.actionList)  # a new id: not refused
            emit("rerun", await run(i, again))
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        emit("end", {"worker": args.worker, "wall_s": wall, "cpu_s": cpu})


# ---- the parent: workers, progress, the results ---------------------------------------------------
def run_workers(
    args: argparse.Namespace,
) -> tuple[dict[str, dict[int, dict[str, Any]]], list[dict[str, Any]]]:
    """Start the workers and gather their lines: ({"first"|"rerun": {i: record}}, [worker summaries])."""
    lines: queue.Queue[tuple[int, str | None]] = queue.Queue()
    runs: dict[str, dict[int, dict[str, Any]]] = {"first": {}, "rerun": {}}
    ends: list[dict[str, Any]] = []
    total = len(list(census_scripts())[: args.limit][:: args.every])
    with ExitStack() as stack:
        procs = []
        for k in range(args.workers):
            command = [sys.executable, __file__, "--worker", str(k), "--workers", str(args.workers)]
            command += ["--scale", repr(args.scale), "--simulators", args.simulators]
            command += ["--detail-ms", repr(args.detail_ms)]
            command += ["--limit", str(args.limit)] if args.limit else []
            command += ["--every", str(args.every)]
            proc = subprocess.Popen(
                command, cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
            )
            stack.callback(proc.wait)
            procs.append(proc)
            threading.Thread(target=_read, args=(k, proc, lines), daemon=True).start()
        running, ready, started = len(procs), 0, time.perf_counter()
        while running:
            k, line = lines.get()
            if line is None:
                running -= 1
                continue
            found = json.loads(line)
            kind = found.pop("kind")
            if kind == "ready":  # all set up: once every worker is, they start together
                ready += 1
                if ready == len(procs):
                    for proc in procs:
                        assert proc.stdin is not None
                        proc.stdin.write("go\n")
                        proc.stdin.close()
                    started = time.perf_counter()
                continue
            if kind == "end":
                ends.append(found)
                continue
            runs[kind][found["i"]] = found
            n = len(runs["first"])
            if kind == "first" and (n % args.progress == 0 or n == total):
                over = sum(r["max_ms"] > LIMIT_MS for r in runs["first"].values())
                print(
                    f"  {n}/{total} behaviours, {time.perf_counter() - started:.0f} s, "
                    f"{over} over {LIMIT_MS:g} ms, load {os.getloadavg()[0]:.2f}",
                    file=sys.stderr,
                    flush=True,
                )
        failed = [p.args for p in procs if p.wait() != 0]
        if failed:
            raise SystemExit(f"a worker failed: {failed}")
    return runs, ends


def _read(k: int, proc: subprocess.Popen[str], lines: queue.Queue[tuple[int, str | None]]) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("{"):
            lines.put((k, line))
    lines.put((k, None))


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else 0.0


def dist(values: list[float]) -> str:
    return " | ".join(f"{pct(values, q):.2f}" for q in (0.5, 0.9, 0.99)) + f" | {max(values, default=0):.2f}"


def report(
    args: argparse.Namespace,
    where: str,
    when: datetime,
    runs: dict[str, Any],
    ends: list[dict[str, Any]],
    wall: float,
) -> str:
    first: dict[int, dict[str, Any]] = runs["first"]
    rerun: dict[int, dict[str, Any]] = runs["rerun"]
    n = len(first)
    actions = sum(len(r["diffs"]) for r in first.values())
    lost = sum(len(r["lost"]) for r in first.values()) + sum(len(r["lost"]) for r in rerun.values())
    failed = sum(len(r["failed"]) for r in first.values()) + sum(len(r["failed"]) for r in rerun.values())
    interrupted = [x for r in [*first.values(), *rerun.values()] for x in r.get("interrupted", [])]
    unfinished = sum(
        any(s != "finished" for s in r["status"].values()) for r in [*first.values(), *rerun.values()]
    )
    over = sorted(i for i, r in first.items() if r["max_ms"] > LIMIT_MS)
    still = sorted(i for i, r in rerun.items() if r["max_ms"] > LIMIT_MS)
    maxes = [r["max_ms"] for r in first.values()]
    settled = [rerun.get(i, r)["max_ms"] for i, r in first.items()]
    clamps: Counter[str] = Counter()
    for r in first.values():
        for robot, counts in r["clamps"].items():
            clamps.update({f"{robot} {name}": k for name, k in counts.items()})
    full_gc = [ms for r in first.values() for ms in r["full_gc"]]
    instead: Counter[tuple[str, str]] = Counter()
    for r in first.values():
        for robot, counts in r.get("instead", {}).items():
            instead.update({(robot, what): k for what, k in counts.items()})
    cpu = sum(e["cpu_s"] for e in ends)
    census = len(list(census_scripts()))
    scope = "every behaviour of the census" if not args.limit else f"the first {args.limit} behaviours"
    if args.every > 1:
        scope = f"every {args.every}th of {scope} (0, {args.every}, {2 * args.every}, …)"
    scope += f": {n} of {census}"
    command = (
        f"`.venv/bin/python benchmarks/compare_census.py --scale {args.scale:g} --workers {args.workers}"
    )
    command += f" --simulators {args.simulators}" + (f" --limit {args.limit}" if args.limit else "")
    command += (f" --every {args.every}" if args.every > 1 else "") + "`"
    load_end = " ".join(f"{x:.2f}" for x in os.getloadavg())
    ok = not (lost or failed or interrupted or unfinished or still)
    names = [r.name for r in simulated()]
    lines = [
        f"# Every simulated robot ({', '.join(names)}), the census's behaviours: action start times side by side",
        "",
        f"Machine: {where}; load average at the end {load_end}.",
        f"Run {when:%Y-%m-%d %H:%M} UTC: {command}; {scope}, simulated time x{args.scale:g},"
        f" simulators {args.simulators.replace('-', ' ')}, {args.workers} worker(s);"
        f" {wall / 60:.1f} min wall, {cpu / 60:.1f} min CPU in the comparing process(es)"
        f" ({cpu / max(n, 1) * 1000:.0f} ms a behaviour).",
        "",
        f"**{'Met' if ok and not over else 'Met on the rerun' if ok else 'Not met'}:** {n} behaviours, {actions}"
        f" actions started on every robot; {lost} lost, {failed} failed; {len(over)} over {LIMIT_MS:g} ms on"
        f" the first run, {len(still)} still over on their rerun; largest start difference per behaviour"
        f" p50 {pct(maxes, 0.5):.2f} ms, p99 {pct(maxes, 0.99):.2f} ms, max {max(maxes, default=0):.2f} ms.",
        "",
        "| measure | value | target |",
        "|---|---|---|",
        f"| behaviours | {n} | every one of the census |",
        f"| actions lost (neither started, skipped nor failed), both runs | {lost} | 0 |",
        f"| actions failed, both runs | {failed} | 0 |",
        f"| actions interrupted (cut short outside the stack), both runs | {len(interrupted)}"
        f"{' (' + '; '.join(sorted({f'{robot}: {why}' for _, robot, why in interrupted})[:5]) + ')' if interrupted else ''}"
        " | 0 |",
        f"| scripts not `finished` on every robot, both runs | {unfinished} | 0 |",
        f"| behaviours over {LIMIT_MS:g} ms, first run | {len(over)} | 0 |",
        f"| … still over on their rerun | {len(still)} | 0 |",
        f"| commands clamped into a robot's limits | {sum(clamps.values())}"
        f"{' (' + ', '.join(f'{k} x{v}' for k, v in sorted(clamps.items())) + ')' if clamps else ''} | |",
        f"| full (generation 2) collections during a behaviour, longest | {len(full_gc)},"
        f" {max(full_gc, default=0):.1f} ms | |",
        "",
        "What each robot did instead (first runs; substituted: the robot did other actions; skipped: nothing):",
        "",
        "| robot | action | times |",
        "|---|---|---|",
        *(f"| {robot} | {what} | {k} |" for (robot, what), k in sorted(instead.items())),
        *(["| (none) | every action performed as written | |"] if not instead else []),
        "",
        "Largest start difference per behaviour (ms):",
        "",
        "| run | p50 | p90 | p99 | max |",
        "|---|---|---|---|---|",
        f"| first run | {dist(maxes)} |",
        f"| with each rerun in place of its first run | {dist(settled)} |",
        "",
        "By action (every action every robot started; `late` is the robot that started it last; a Pause"
        " starts when the runner reaches it, after the commands due before it went out):",
        "",
        "| action | actions | Δstart p50 | p99 | max | "
        + " | ".join(f"{name} late" for name in names)
        + " | largest Δ of its behaviour |",
        "|---|---|---|---|---|" + "---|" * len(names) + "---|",
    ]
    by_action: dict[str, list[tuple[str, float]]] = defaultdict(list)
    for r in first.values():
        for name, late, ms in r["diffs"]:
            by_action[name].append((late, ms))
    worst_of = Counter(f"{r['worst']['action']}" for r in first.values() if r["worst"])
    worst_late = Counter(r["worst"]["late"] for r in first.values() if r["worst"])
    for name, found in sorted(by_action.items()):
        ms = [d for _, d in found]
        shares = " | ".join(f"{sum(late == r for late, _ in found) / len(found):.0%}" for r in names)
        lines.append(
            f"| {name} | {len(found)} | {pct(ms, 0.5):.2f} | {pct(ms, 0.99):.2f} | {max(ms):.2f} |"
            f" {shares} | {worst_of[name]} |"
        )
    lines += [
        "",
        "The robot that started a behaviour's worst action later: "
        + ", ".join(f"{robot} {worst_late[robot]}" for robot in names)
        + ".",
        "",
    ]
    lags = [r["lag_ms"] for r in first.values()]
    busy = [100 * r["machine_busy"] for r in first.values() if r["machine_busy"] is not None]
    steal = [100 * r["steal"] for r in first.values() if r["steal"] is not None]
    lines += [
        "While a behaviour ran (p50 / p99 / max): the comparing process's loop woke up to"
        f" {pct(lags, 0.5):.2f} / {pct(lags, 0.99):.2f} / {max(lags, default=0):.2f} ms late (a"
        f" {Watch.TICK * 1000:g} ms ticker's worst lateness); the machine's cores were"
        f" {pct(busy, 0.5):.0f} / {pct(busy, 0.99):.0f} / {max(busy, default=0):.0f}% busy (all processes),"
        f" the hypervisor taking {pct(steal, 0.5):.0f} / {pct(steal, 0.99):.0f} / {max(steal, default=0):.0f}%.",
        "",
    ]
    detail = sorted((r for r in first.values() if "detail" in r), key=lambda r: -r["max_ms"])
    if detail:
        lines += [
            f"Behaviours over {args.detail_ms:g} ms on the first run (full comparisons in the .json):",
            "",
            "| behaviour | intent | run at | first run | rerun | worst action | late | GC passes (gen: ms)"
            " | loop late | machine busy (stolen) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in detail:
            again = rerun.get(r["i"])
            w = r["worst"]
            gcs = ", ".join(f"{g}: {ms:.1f}" for g, ms in r.get("gc", []) if ms >= 1) or "none over 1 ms"
            lines.append(
                f"| {r['i']} | {r['intent']} | {r['at_s'] / 60:.1f} min | {r['max_ms']:.1f} ms | "
                f"{'-' if again is None else format(again['max_ms'], '.1f') + ' ms'} | "
                f"[{w['index']}] {w['action']} | {w['late']} | {gcs} | {r['lag_ms']:.1f} ms |"
                f" {100 * (r['machine_busy'] or 0):.0f}% ({100 * (r['steal'] or 0):.0f}%) |"
            )
        lines.append("")
    lines += NOTES
    return "\n".join(lines)


NOTES = [
    "A behaviour's start difference is, over its actions, the largest gap between the robots' `started`",
    "events, in wall-clock time from the common submission (not divided by the scale: what the clients and",
    "simulators add does not shrink with it). Misty's `started` is its HTTP reply (the robot took the",
    "command); NAO's is the qi call going out (NAOqi says nothing sooner than the result), so Misty starts",
    "each command a loopback HTTP round trip later, and commands due together, and for one part of the",
    "robot, queue behind each other's round trips. Speech queued behind speech starts when the robot",
    "reports the first one done (Misty: its `TextToSpeechComplete` event; NAO: `say` returning); the two",
    "simulators speak at one rate, so that is the same moment on both. A robot simulated by its vendor's",
    "own daemon runs it in a process of its own even with `--simulators in-process`: its `started` is the",
    "daemon's answer, a loopback round trip to another process, which is most of what it starts later",
    "than the others (each robot's page in `docs/robots/`; `benchmarks/start_times.py`).",
    "",
    "How the set-up moves the numbers (the first 2000 behaviours, 2026-12-14, quiet machine; largest start",
    "difference per behaviour p50 / p99 / max in ms): simulators in processes of their own, 1 worker",
    "3.39 / 6.40 / 9.26; 2 workers 3.29 / 6.77 / 9.49; 4 workers 3.50 / 8.08 / 10.64; simulators in the",
    "comparing process (as `sar compare` runs them), 1 worker 3.82 / 8.71 / 17.07, its 10 ms full",
    "collections now holding the simulators' call records too. Before the fixes of 2026-12-14 (the Misty",
    "client on httpx, 1.4 ms of CPU a call; the simulators' call records growing without bound, so full",
    "collections grew to 100 ms; motion Durations scaled below Misty's 0.1 s minimum and clamped; the two",
    "simulated voices 2.5% apart) the census gave p50 8.8 ms, p99 19.5 ms, 21 behaviours over 50 ms.",
    "",
]


def write(args: argparse.Namespace, text: str, runs: dict[str, Any]) -> None:
    out = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    slim = {
        kind: {
            str(i): {k: v for k, v in r.items() if k != "diffs"} if "detail" in r else r["max_ms"]
            for i, r in sorted(found.items())
        }
        for kind, found in runs.items()
    }
    body = {"scale": args.scale, "workers": args.workers, "simulators": args.simulators, **slim}
    out.with_suffix(".json").write_text(json.dumps(body, separators=(",", ":"), ensure_ascii=False) + "\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=0.05, help="speed of simulated time (%(default)s)")
    parser.add_argument(
        "--workers", type=int, default=2, help="simulated robot pairs in parallel (%(default)s)"
    )
    parser.add_argument(
        "--simulators", choices=("processes", "in-process"), default="processes", help="(%(default)s)"
    )
    parser.add_argument("--limit", type=int, default=None, help="only the first N behaviours")
    parser.add_argument("--every", type=int, default=1, help="only every K-th behaviour (%(default)s: all)")
    parser.add_argument("--progress", type=int, default=250, help="a progress line every N behaviours")
    parser.add_argument(
        "--detail-ms", type=float, default=DETAIL_MS, help="keep the full comparison over this (%(default)g)"
    )
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.scale <= 0 or args.workers < 1 or args.every < 1:
        parser.error("--scale must be positive, --workers and --every at least 1")
    if args.worker is not None:
        from shared import logs

        logs.configure("compare-census", f"worker-{args.worker}", "warning")
        asyncio.run(work(args))
        return 0
    where, when = machine(), datetime.now(UTC)
    print(f"{where}", file=sys.stderr)
    started = time.perf_counter()
    runs, ends = run_workers(args)
    text = report(args, where, when, runs, ends, time.perf_counter() - started)
    write(args, text, runs)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""What grew in a service's Python heap between two snapshots of ``benchmarks/soak.py --profile DIR``.

    .venv/bin/python benchmarks/memdiff.py DIR INSTANCE [--from S] [--to S] [--top 15] [--by lineno|traceback]

Takes INSTANCE's snapshots at (or just after) ``--from`` and the last one (or at ``--to``) seconds of its
life, and prints the allocation sites whose size grew most, with the total traced size at each end.
"""

from __future__ import annotations

import argparse
import sys
import tracemalloc
from pathlib import Path

_IGNORE = (
    tracemalloc.Filter(False, tracemalloc.__file__),
    tracemalloc.Filter(False, "<frozen importlib._bootstrap>"),
    tracemalloc.Filter(False, "<frozen importlib._bootstrap_external>"),
    tracemalloc.Filter(False, "<unknown>"),
)


def snapshots(folder: Path, instance: str) -> list[tuple[float, Path]]:
    """INSTANCE's snapshots in FOLDER, by seconds since its process started (the last process's)."""
    found = []
    for path in folder.glob(f"{instance}-*.snap"):
        _, pid, at = path.stem.rsplit("-", 2)
        found.append((int(pid), float(at), path))
    last_pid = max((pid for pid, _, _ in found), default=None)
    return sorted((at, path) for pid, at, path in found if pid == last_pid)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("instance")
    parser.add_argument("--from", dest="since", type=float, default=0.0)
    parser.add_argument("--to", type=float, default=None)
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--by", choices=("lineno", "traceback", "filename"), default="lineno")
    args = parser.parse_args(argv)
    found = snapshots(args.folder, args.instance)
    if len(found) < 2:
        print(f"error: fewer than two snapshots of {args.instance} in {args.folder}", file=sys.stderr)
        return 2
    first = next((s for s in found if s[0] >= args.since), found[-2])
    last = next((s for s in found if args.to is not None and s[0] >= args.to), found[-1])
    old = tracemalloc.Snapshot.load(str(first[1])).filter_traces(_IGNORE)
    new = tracemalloc.Snapshot.load(str(last[1])).filter_traces(_IGNORE)
    size = lambda snap: sum(t.size for t in snap.traces) / 2**20  # noqa: E731
    print(
        f"{args.instance}: {first[0]:.0f} s {size(old):.2f} MiB -> {last[0]:.0f} s {size(new):.2f} MiB traced"
    )
    for stat in new.compare_to(old, args.by)[: args.top]:
        print(
            f"{stat.size_diff / 1024:+9.1f} KiB {stat.count_diff:+7d} blocks  now {stat.size / 1024:8.1f} KiB"
        )
        for line in stat.traceback.format()[-(8 if args.by == "traceback" else 2) :]:
            print(f"      {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

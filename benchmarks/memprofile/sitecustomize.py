"""A memory profile of a service process, for ``benchmarks/soak.py --profile DIR``: on this folder in
``PYTHONPATH``, Python imports it at start, and with ``SAR_MEMPROFILE_DIR`` set it traces the Python heap
(``tracemalloc``, :data:`FRAMES` frames a block) and writes a snapshot every ``SAR_MEMPROFILE_EVERY``
seconds (default 60) and at exit, ``<instance>-<pid>-<seconds>.snap``, beside each a line in
``memory.tsv``: instance, pid, seconds, RSS and RssAnon, the traced size, tracemalloc's own memory, and
glibc's heap (held from the system, in use, free but kept), all in KiB. ``benchmarks/memdiff.py`` diffs two snapshots.

What tracemalloc does not see (the Zenoh library's Rust heap, freed memory glibc keeps) is the difference
between the RSS and the traced size."""

from __future__ import annotations

import atexit
import ctypes
import os
import threading
import time
import tracemalloc
from pathlib import Path

FRAMES = int(os.environ.get("SAR_MEMPROFILE_FRAMES", "8"))


def _rss_kib(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1])
    return 0


class _MallInfo2(ctypes.Structure):
    _fields_ = [  # noqa: RUF012 - ctypes' own protocol
        (name, ctypes.c_size_t)
        for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks")
        + ("uordblks", "fordblks", "keepcost")
    ]


def _malloc_kib() -> tuple[int, int, int]:
    """glibc's heap: (bytes held from the system outside mmap, in use, free but kept), in KiB; zeros
    where glibc has no mallinfo2."""
    try:
        mallinfo2 = ctypes.CDLL("libc.so.6").mallinfo2
    except (OSError, AttributeError):
        return 0, 0, 0
    mallinfo2.restype = _MallInfo2
    info = mallinfo2()
    return (info.arena + info.hblkhd) // 1024, (info.uordblks + info.hblkhd) // 1024, info.fordblks // 1024


def _queued() -> int:
    """Messages waiting in every bus worker's queue of this process now (``shared.bus``)."""
    import gc
    import sys

    bus = sys.modules.get("shared.bus")
    if bus is None:
        return 0
    return sum(o.queued for o in gc.get_objects() if type(o) is bus._Worker)


def _light(folder: Path, every: float) -> None:
    """Without tracemalloc (the service at its own speed): a line of ``memory-light.tsv`` every ``every``
    s, and at once on SIGUSR1 (``benchmarks/soak.py`` asks so when it reads the RSS): instance, pid,
    seconds, RSS, RssAnon, glibc's heap (held, in use, free but kept), all in KiB, Python's allocated
    blocks, the messages queued in the bus's workers, and why the line was written (``every``,
    ``asked``)."""
    import signal
    import sys

    folder.mkdir(parents=True, exist_ok=True)
    instance = os.environ.get("SAR_INSTANCE", "main")
    began = time.monotonic()
    lock = threading.Lock()

    def write(why: str) -> None:
        with lock:
            held, used, free = _malloc_kib()
            with open(folder / "memory-light.tsv", "a") as out:
                out.write(
                    f"{instance}\t{os.getpid()}\t{time.monotonic() - began:.0f}\t{_rss_kib('VmRSS')}"
                    f"\t{_rss_kib('RssAnon')}\t{held}\t{used}\t{free}\t{sys.getallocatedblocks()}"
                    f"\t{_queued()}\t{why}\n"
                )

    def loop() -> None:
        while True:
            time.sleep(every)
            write("every")

    threading.Thread(target=loop, name="memprofile", daemon=True).start()
    # On the main thread, between two of its waits: written by a thread of its own, not in the handler.
    signal.signal(signal.SIGUSR1, lambda *_: threading.Thread(target=write, args=("asked",)).start())


def _start(folder: Path, every: float) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    instance = os.environ.get("SAR_INSTANCE", "main")
    began = time.monotonic()
    lock = threading.Lock()

    def dump() -> None:
        with lock:
            at = time.monotonic() - began
            tracemalloc.take_snapshot().dump(str(folder / f"{instance}-{os.getpid()}-{at:06.0f}.snap"))
            traced, _ = tracemalloc.get_traced_memory()
            overhead = tracemalloc.get_tracemalloc_memory()
            held, used, free = _malloc_kib()
            with open(folder / "memory.tsv", "a") as out:
                out.write(
                    f"{instance}\t{os.getpid()}\t{at:.0f}\t{_rss_kib('VmRSS')}\t{_rss_kib('RssAnon')}"
                    f"\t{traced // 1024}\t{overhead // 1024}\t{held}\t{used}\t{free}\n"
                )

    def loop() -> None:
        while True:
            time.sleep(every)
            dump()

    tracemalloc.start(FRAMES)
    threading.Thread(target=loop, name="memprofile", daemon=True).start()
    atexit.register(dump)


_ONLY = os.environ.get("SAR_MEMPROFILE_ONLY", "")  # instances traced (comma-separated); the rest: light
_TRACED = not _ONLY or os.environ.get("SAR_INSTANCE", "main") in _ONLY.split(",")
if os.environ.get("SAR_MEMPROFILE_DIR") and (os.environ.get("SAR_MEMPROFILE_LIGHT") or not _TRACED):
    _light(Path(os.environ["SAR_MEMPROFILE_DIR"]), float(os.environ.get("SAR_MEMPROFILE_EVERY", "60")))
elif os.environ.get("SAR_MEMPROFILE_DIR"):
    _start(Path(os.environ["SAR_MEMPROFILE_DIR"]), float(os.environ.get("SAR_MEMPROFILE_EVERY", "60")))

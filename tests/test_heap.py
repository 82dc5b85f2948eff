"""The heap's free pages go back to the system (``shared/heap.py``), and a serving service does so on
its own every ``heap.TRIM_SECONDS`` (``Bus.serve``): what a burst made it hold does not stay in its RSS."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from shared import heap
from shared.bus import Bus
from shared.testing import ROOT, start_router

# A burst held and let go, the way a service's heap is used: payloads of a few KB (queued messages),
# with small objects that stay allocated between them, so glibc cannot give the space back by itself.
BURST = """
import random, sys
from shared import heap

def private_mib():
    for line in open("/proc/self/status"):
        if line.startswith("RssAnon:"):
            return int(line.split()[1]) / 1024

random.seed(1)
kept, held = [], []
for i in range(20_000):
    held.append(bytes(random.randint(500, 7_000)))
    if i % 10 == 0:
        kept.append(str(i) * 20)
del held
before = private_mib()
if sys.argv[1] == "trim":
    assert heap.trim()
print(before, private_mib())
"""


def _burst(trimmed: bool) -> tuple[float, float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", BURST, "trim" if trimmed else "keep"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout.split()
    return float(out[0]), float(out[1])


@pytest.mark.skipif(
    not Path("/proc/self/status").exists() or heap._malloc_trim() is None, reason="glibc only"
)
def test_a_trim_gives_back_what_a_burst_left_free() -> None:
    before, after = _burst(trimmed=True)
    assert before - after > 40, (before, after)  # about 70 MiB let go: most of it back to the system
    kept_before, kept_after = _burst(trimmed=False)
    assert kept_after > kept_before - 5, (kept_before, kept_after)  # untrimmed, the process keeps it


def test_a_serving_service_trims_its_heap_while_it_waits(monkeypatch: pytest.MonkeyPatch) -> None:
    trims = threading.Event()
    monkeypatch.setattr(heap, "TRIM_SECONDS", 0.0)
    monkeypatch.setattr(heap, "trim", trims.set)
    with start_router(in_process=True) as router, Bus("heap-test", router.client_config("heap")) as bus:

        def stop_after_a_trim() -> None:
            trims.wait(10)  # (stopped all the same after 10 s: a serve that never trims fails, not hangs)
            os.kill(os.getpid(), signal.SIGTERM)

        stopper = threading.Thread(target=stop_after_a_trim)
        stopper.start()
        stopped = bus.serve()
        stopper.join()
    assert trims.is_set()
    assert stopped == signal.SIGTERM

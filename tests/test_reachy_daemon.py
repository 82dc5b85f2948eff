"""The vendor daemon the Reachy bridge simulates with never outlives whoever started it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from shared.testing import wait_until

ROOT = Path(__file__).resolve().parents[1]
STARTER = """
import sys, time
from services.reachy_bridge.simulator.daemon import Daemon
daemon = Daemon()
daemon.start()
print(daemon.process.pid, flush=True)
time.sleep(600)
"""


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone for our purpose: it has ended and waits only for init to reap it
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"


def test_a_daemon_whose_starter_is_killed_stops_itself() -> None:
    starter = subprocess.Popen([sys.executable, "-c", STARTER], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert starter.stdout is not None
        daemon = int(starter.stdout.readline())
        assert alive(daemon)
        starter.kill()  # no stop(), no signal the daemon could see: its session is its own
        starter.wait()
        assert wait_until(lambda: not alive(daemon), timeout=30), f"daemon {daemon} outlived its starter"
    finally:
        starter.kill()

"""The vendor's daemon in its mockup simulation, as a child process on a loopback port.

    with Daemon() as daemon:          # a free port; returns once the daemon answers as running
        daemon.url                    # http://127.0.0.1:<port>

It runs ``reachy-mini-daemon --mockup-sim --headless --no-media`` (no physics, no display, no camera or
audio; the pose follows the commands) with ``--no-preload-datasets --dataset-update-interval 0`` (nothing
fetched), through ``vendor.py`` (no telemetry, no mDNS). It takes about 10 s to come up on two cores.

The daemon runs in an environment of its own where there is one (:func:`daemon_python`): the vendor's
package brings about thirty dependencies (numpy, onnxruntime, fastapi, rich ...) that sar's processes do not
use, and one of them costs each of them start-up time (structlog imports rich wherever it is installed).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Final, TextIO

from services.reachy_bridge.simulator.vendor import QUIET_ENV

READY_TIMEOUT: Final = 90.0
STOP_TIMEOUT: Final = 15.0
SOURCE_ROOT: Final = Path(__file__).resolve().parents[3]  # the folder that holds ``services/``
OWN_ENVIRONMENT: Final = SOURCE_ROOT / ".venv-reachy" / "bin" / "python"  # made by the Makefile
DAEMON_PYTHON_ENV: Final = "SAR_REACHY_DAEMON_PYTHON"


def daemon_python() -> str:
    """The interpreter that runs the daemon: ``$SAR_REACHY_DAEMON_PYTHON``, else the daemon's own
    environment beside the sources (``.venv-reachy``, which ``make`` installs), else this one (an
    environment with ``reachy-mini`` installed beside sar, as in the container image)."""
    chosen = os.environ.get(DAEMON_PYTHON_ENV)
    if chosen:
        return chosen
    return str(OWN_ENVIRONMENT) if OWN_ENVIRONMENT.exists() else sys.executable


MOCKUP: Final = (
    "--mockup-sim",
    "--headless",
    "--no-media",
    "--no-preload-datasets",
    "--dataset-update-interval",
    "0",
    "--no-goto-sleep-on-stop",
)


class DaemonError(RuntimeError):
    """The daemon did not start (its exit status, or what it answered, says why)."""


def free_port(host: str) -> int:
    with socket.socket() as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


class Daemon:
    """``reachy-mini-daemon`` in mockup simulation on ``host:port`` (0: a free port); its output goes to
    ``log`` (default: nowhere)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, log: Path | None = None) -> None:
        self.host, self.port = host, port or free_port(host)
        self.log = log
        self.process: subprocess.Popen[bytes] | None = None
        self._out: TextIO | None = None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def __enter__(self) -> Daemon:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    def start(self, timeout: float = READY_TIMEOUT) -> None:
        """Start the daemon and wait until it answers ``GET /api/daemon/status`` with state running."""
        args = [
            *MOCKUP,
            "--fastapi-host",
            self.host,
            "--fastapi-port",
            str(self.port),
            "--log-level",
            "WARNING",
        ]
        self._out = open(self.log, "a") if self.log else None  # noqa: SIM115 - closed in stop()
        python = daemon_python()
        # another environment does not have sar installed: it finds vendor.py (stdlib and reachy_mini only)
        # through the sources
        path = os.pathsep.join(filter(None, [str(SOURCE_ROOT), os.environ.get("PYTHONPATH")]))
        self.process = subprocess.Popen(
            [python, "-m", "services.reachy_bridge.simulator.vendor", *args],
            stdout=self._out or subprocess.DEVNULL,
            stderr=subprocess.STDOUT if self._out else subprocess.DEVNULL,
            env={**os.environ, **QUIET_ENV, **({"PYTHONPATH": path} if python != sys.executable else {})},
            start_new_session=True,  # a Ctrl-C meant for the caller reaches it through stop()
        )
        try:
            self._wait_ready(timeout)
        except BaseException:
            self.stop()
            raise

    def _wait_ready(self, timeout: float) -> None:
        assert self.process is not None
        deadline, last = time.monotonic() + timeout, "no answer"
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise DaemonError(f"reachy-mini-daemon exited with status {self.process.returncode}")
            try:
                with urllib.request.urlopen(self.url + "/api/daemon/status", timeout=2) as reply:
                    status = json.loads(reply.read())
                if status.get("state") == "running":
                    return
                last = f"state {status.get('state')!r}, error {status.get('error')!r}"
            except (urllib.error.URLError, OSError, ValueError) as err:
                last = repr(err)
            time.sleep(0.25)
        raise DaemonError(f"reachy-mini-daemon at {self.url} not running after {timeout:g} s: {last}")

    def stop(self) -> None:
        """SIGTERM, then SIGKILL if it has not stopped within :data:`STOP_TIMEOUT`."""
        process, self.process = self.process, None
        if process is not None and process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        if self._out is not None:
            self._out.close()
            self._out = None

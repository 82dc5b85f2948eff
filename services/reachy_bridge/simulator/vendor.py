"""``python -m services.reachy_bridge.simulator.vendor ARGS``: Pollen Robotics' ``reachy-mini-daemon``, quiet.

The daemon as its ``reachy-mini-daemon`` command runs it (``ARGS`` are that command's), with two things
turned off that would leave the machine: its anonymous telemetry (sent to PostHog unless an environment
variable forbids it; the daemon's ``telemetry.py`` reads ``REACHY_MINI_TELEMETRY`` and ``DO_NOT_TRACK``)
and its mDNS advertisement on every network interface (no option turns it off, so its registration is
replaced by one that does nothing). Hugging Face Hub access is set offline too (the daemon's recorded
moves come from there; ``--no-preload-datasets --dataset-update-interval 0`` keeps it from asking).

The daemon runs in a session of its own (a Ctrl-C for its starter reaches it through a stop), so nothing
would end it if its starter died unannounced (``kill -9``, a test worker killed): it watches its parent
and stops itself when the parent is gone.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

QUIET_ENV = {
    "REACHY_MINI_TELEMETRY": "0",
    "DO_NOT_TRACK": "1",
    "HF_HUB_DISABLE_TELEMETRY": "1",
    "HF_HUB_OFFLINE": "1",
}


PARENT_POLL = 0.5  # s between two looks at the parent
STOP_GRACE = 5.0  # s the daemon has to stop on SIGTERM before the process ends regardless


def _stop_when_orphaned(parent: int) -> None:
    """Stop this process once ``parent`` is no longer its parent (it died and we were re-parented)."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(STOP_GRACE)
    os._exit(1)


def main(argv: list[str] | None = None) -> None:
    os.environ.update(QUIET_ENV)
    threading.Thread(target=_stop_when_orphaned, args=(os.getppid(),), daemon=True).start()
    try:
        from reachy_mini.daemon.app import main as daemon
        from reachy_mini.utils import discovery
    except ImportError as err:
        print(
            f"error: the Reachy Mini daemon is not installed ({err}); pip install 'sar[test]'",
            file=sys.stderr,
        )
        sys.exit(2)

    def stay_local(*_: object, **__: object) -> None:
        """Advertise nothing: the simulated robot is for this machine only."""

    discovery.MdnsServiceRegistration.register = stay_local  # type: ignore[method-assign]
    discovery.MdnsServiceRegistration.unregister = stay_local  # type: ignore[method-assign]
    discovery.MdnsServiceRegistration.update_name = stay_local  # type: ignore[method-assign]
    sys.argv = ["reachy-mini-daemon", *(sys.argv[1:] if argv is None else argv)]
    daemon.main()


if __name__ == "__main__":
    main()

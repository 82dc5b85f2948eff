"""Every entry point reads the bus settings the same way: ``SAR_*`` through ``BusConfig.from_env``, and a
value it cannot use is exit 2 with a message naming the variable, before anything starts, never a
traceback. ``sar up`` reads them for its router: ``SAR_ZENOH_LISTEN`` is where it listens,
``SAR_ZENOH_CONFIG`` the file it starts from, and a client mode makes no sense for it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from shared.config import BusConfig, ConfigError
from shared.testing import wait_until

ROOT = Path(__file__).resolve().parents[1]
MISSING = "/nonexistent/sar/zenoh.json5"


def run(
    module: str, *args: str, env: dict[str, str], timeout: float = 60
) -> subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items() if not k.startswith("SAR_")}
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=ROOT,
        env={**base, **env},
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


ENTRY_POINTS = [
    ("services.planner", ()),
    ("services.recorder", ("--out", "{tmp}")),
    ("services.decider", ()),
    ("services.perception", ()),
    ("services.misty_bridge", ("--http", "off")),
    ("services.nao_bridge", ("--http", "off")),
    ("services.simrobot", ()),
    ("services.perception.examples.gaze_tracker", ()),
    ("sar.cli", ("trace",)),
    ("sar.cli", ("record", "--out", "{tmp}")),
    ("sar.cli", ("replay", "{tmp}/none.jsonl")),
    ("sar.cli", ("up", "--port", "0", "--secure", "{tmp}/secure", "--out", "{tmp}")),
]


@pytest.mark.parametrize(
    ("module", "args"), ENTRY_POINTS, ids=[" ".join([m, *a[:1]]) for m, a in ENTRY_POINTS]
)
def test_a_missing_zenoh_config_file_is_exit_2_naming_it(
    module: str, args: tuple[str, ...], tmp_path: Path
) -> None:
    done = run(module, *(a.format(tmp=tmp_path) for a in args), env={"SAR_ZENOH_CONFIG": MISSING})
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"SAR_ZENOH_CONFIG={MISSING}: no such file" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr + done.stdout
    assert not (tmp_path / "secure").exists()  # sar up stopped before making anything


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("{ mode: 'client', ", "not json5 at line:column"),
        ("{ mode: 42 }", "invalid type: integer `42`"),
    ],
)
def test_a_zenoh_config_zenoh_cannot_read_is_told_at_load(text: str, problem: str, tmp_path: Path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text(text)
    with pytest.raises(ConfigError, match=f"SAR_ZENOH_CONFIG {path}: .*{problem}"):
        BusConfig.from_env({"SAR_ZENOH_CONFIG": str(path)})


def test_a_zenoh_config_of_a_kind_zenoh_does_not_read_is_named(tmp_path: Path) -> None:
    path = tmp_path / "zenoh.conf"
    path.write_text("{}")
    with pytest.raises(ConfigError, match=r"reads \.json5, \.json or \.yaml files, not '\.conf'"):
        BusConfig.from_env({"SAR_ZENOH_CONFIG": str(path)})
    with pytest.raises(ConfigError, match="SAR_ZENOH_CONFIG is set but empty"):
        BusConfig.from_env({"SAR_ZENOH_CONFIG": " "})


def test_a_planner_given_a_bad_zenoh_config_says_so_and_exits_2(tmp_path: Path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text("{ mode: 42 }")
    done = run("services.planner", env={"SAR_ZENOH_CONFIG": str(path)})
    assert done.returncode == 2 and "invalid type: integer `42`" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize(
    ("env", "args", "problem"),
    [
        ({"SAR_ZENOH_MODE": "client"}, (), "SAR_ZENOH_MODE=client: sar up runs the router itself"),
        ({"SAR_ZENOH_LISTEN": "tls/127.0.0.1:0"}, ("--port", "0"), "both --port and SAR_ZENOH_LISTEN"),
        ({"SAR_ZENOH_LISTEN": "tcp/127.0.0.1:0"}, (), "with security on the router listens on tls/"),
        ({"SAR_ZENOH_LISTEN": "127.0.0.1:7447"}, (), "(SAR_ZENOH_LISTEN) '127.0.0.1:7447' is not"),
        ({"SAR_ZENOH_MULTICAST": "perhaps"}, (), "SAR_ZENOH_MULTICAST='perhaps': expected true or false"),
    ],
)
def test_sar_up_refuses_settings_it_cannot_use_before_starting_anything(
    env: dict[str, str], args: tuple[str, ...], problem: str, tmp_path: Path
) -> None:
    done = run("sar.cli", "up", *args, "--secure", str(tmp_path / "secure"), "--out", str(tmp_path), env=env)
    assert done.returncode == 2, done.stderr
    assert "sar up: cannot start" in done.stderr and problem in done.stderr, done.stderr
    assert "started" not in done.stderr and not (tmp_path / "secure").exists()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_sar_up_listens_where_sar_zenoh_listen_says(tmp_path: Path) -> None:
    where = f"tls/127.0.0.1:{free_port()}"
    base = {k: v for k, v in os.environ.items() if not k.startswith("SAR_")}
    stderr = tmp_path / "up.stderr"
    with open(stderr, "wb") as err:
        up = subprocess.Popen(
            [sys.executable, "-m", "sar.cli", "up", "--no-trace", "--secure", str(tmp_path / "s")]
            + ["--out", str(tmp_path / "run")],
            cwd=ROOT,
            env={**base, "SAR_ZENOH_LISTEN": where},
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            wait_until(lambda: "started recorder" in stderr.read_text() or up.poll() is not None)
            assert up.poll() is None, stderr.read_text()
        finally:
            up.send_signal(signal.SIGTERM)
            up.wait(30)
    text = stderr.read_text()
    assert f"router on {where} (TLS, role users and access control from {tmp_path / 's'} (made now))" in text
    assert up.returncode == 0, text

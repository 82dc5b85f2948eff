"""The bridges' HTTP endpoints: loopback by default, a token when exposed (and whenever set), no
cross-origin requests; a refused request never reaches the robot.

The header rules run against a real aiohttp server with the guard in front; the exposure rule and the
token against a real bridge process (``python -m services.nao_bridge --simulate``) on a real router.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from shared import http_guard
from shared.bus import Bus, Received, open_router
from shared.messages import ScriptEvent
from shared.testing import wait_until

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "x" * 40


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# ---- the rules, header by header -------------------------------------------------------------------
LOCAL = {"Host": "127.0.0.1:8766"}


@pytest.mark.parametrize(
    ("headers", "loopback", "token", "status"),
    [
        (LOCAL, True, None, None),  # curl on the same machine
        ({"Host": "localhost:8766"}, True, None, None),
        ({"Host": "[::1]:8766"}, True, None, None),
        ({"Host": "evil.example:8766"}, True, None, 403),  # DNS rebinding
        ({**LOCAL, "Sec-Fetch-Site": "cross-site"}, True, None, 403),
        ({**LOCAL, "Sec-Fetch-Site": "same-site"}, True, None, 403),
        ({**LOCAL, "Sec-Fetch-Site": "same-origin"}, True, None, None),
        ({**LOCAL, "Sec-Fetch-Site": "none"}, True, None, None),
        ({**LOCAL, "Origin": "http://evil.example"}, True, None, 403),
        ({**LOCAL, "Origin": "null"}, True, None, 403),  # a sandboxed frame or a file:// page
        ({**LOCAL, "Origin": "http://127.0.0.1:8766"}, True, None, None),
        (LOCAL, True, TOKEN, 401),
        ({**LOCAL, "Authorization": f"Bearer {TOKEN}"}, True, TOKEN, None),
        ({**LOCAL, "Authorization": f"Bearer {TOKEN[:-1]}y"}, True, TOKEN, 401),
        ({**LOCAL, "Authorization": f"Basic {TOKEN}"}, True, TOKEN, 401),
        ({"Host": "10.0.0.5:8766", "Authorization": f"Bearer {TOKEN}"}, False, TOKEN, None),
        ({"Host": "10.0.0.5:8766"}, False, TOKEN, 401),
    ],
)
def test_each_rule(headers: dict[str, str], loopback: bool, token: str | None, status: int | None) -> None:
    refusal = http_guard.refusal_of(headers, loopback, token)
    assert (refusal[0] if refusal else None) == status, refusal


def test_a_pages_cookie_stands_for_the_token() -> None:
    assert http_guard.refusal_of(LOCAL, True, TOKEN, TOKEN) is None
    assert http_guard.refusal_of(LOCAL, True, TOKEN, TOKEN[:-1] + "y") == (401, ANY_401)
    assert http_guard.refusal_of({**LOCAL, "Authorization": "Bearer wrong"}, True, TOKEN, TOKEN)[0] == 401
    assert http_guard.refusal_of({**LOCAL, "Origin": "http://evil.example"}, True, TOKEN, TOKEN)[0] == 403


ANY_401 = "this endpoint needs its token: Authorization: Bearer <SAR_HTTP_TOKEN>"


def test_an_exposed_endpoint_needs_a_token_of_some_length() -> None:
    http_guard.check_exposure("127.0.0.1", {})
    http_guard.check_exposure("::1", {})
    with pytest.raises(http_guard.ExposureError, match="reachable from other machines: set SAR_HTTP_TOKEN"):
        http_guard.check_exposure("0.0.0.0", {})  # noqa: S104
    with pytest.raises(http_guard.ExposureError, match="SAR_HTTP_TOKEN is 5 characters: use at least 16"):
        http_guard.check_exposure("0.0.0.0", {"SAR_HTTP_TOKEN": "short"})  # noqa: S104
    http_guard.check_exposure("0.0.0.0", {"SAR_HTTP_TOKEN": TOKEN})  # noqa: S104
    http_guard.check_exposure("0.0.0.0", {}, given=TOKEN)  # noqa: S104 - the console's --token
    with pytest.raises(http_guard.ExposureError, match="the token is 6 characters"):
        http_guard.check_exposure("0.0.0.0", {}, given="s3cret")  # noqa: S104


# ---- a real bridge ---------------------------------------------------------------------------------
def bridge_env(config_env: dict[str, str], **extra: str) -> dict[str, str]:
    base = {k: v for k, v in os.environ.items() if not k.startswith("SAR_")}
    return {**base, "PYTHONPATH": str(ROOT), **config_env, **extra}


def test_a_bridge_will_not_listen_beyond_the_loopback_without_a_token() -> None:
    with open_router() as router:
        env = bridge_env(router.client_config("t-http").env())
        done = subprocess.run(
            [sys.executable, "-m", "services.nao_bridge", "--simulate", "--http", f"0.0.0.0:{free_port()}"],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert done.returncode == 2, done.stderr
    assert "reachable from other machines: set SAR_HTTP_TOKEN" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.fixture
def exposed_bridge() -> Iterator[tuple[str, list[str]]]:
    """A NAO bridge (simulated NAO) with its endpoint on every address and a token; the script ids whose
    events the bus carried."""
    port = free_port()
    with open_router() as router:
        config = router.client_config("t-http")
        env = bridge_env(config.env(), SAR_HTTP_TOKEN=TOKEN, SAR_INSTANCE="nao-http")
        process = subprocess.Popen(
            [sys.executable, "-m", "services.nao_bridge", "--simulate", "--http", f"0.0.0.0:{port}"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        seen: list[str] = []
        lock = threading.Lock()

        def on_event(event: ScriptEvent, _: Received) -> None:
            with lock:
                seen.append(event.script_id)

        try:
            with Bus("test", config) as bus:
                bus.subscribe(bus.keys.event("nao"), ScriptEvent, on_event)
                url = f"http://127.0.0.1:{port}"
                deadline = time.monotonic() + 30
                while time.monotonic() < deadline:
                    assert process.poll() is None
                    try:
                        httpx.get(f"{url}/capabilities", timeout=1)
                        break
                    except httpx.TransportError:
                        time.sleep(0.1)
                yield url, seen
        finally:
            process.terminate()
            process.wait(10)


SCRIPT = {"intent": "confirm", "description": "t", "actionList": [{"name": "Pause", "args": [10]}]}


def test_an_exposed_bridge_takes_a_script_with_its_token_only_and_no_cross_origin_one(
    exposed_bridge: tuple[str, list[str]],
) -> None:
    url, seen = exposed_bridge
    auth = {"Authorization": f"Bearer {TOKEN}"}
    no_token = httpx.post(f"{url}/script", json=SCRIPT, timeout=5)
    assert no_token.status_code == 401 and "needs its token" in no_token.json()["error"]
    assert TOKEN not in no_token.text
    cross = httpx.post(
        f"{url}/script", json=SCRIPT, headers={**auth, "Origin": "http://evil.example"}, timeout=5
    )
    assert cross.status_code == 403 and "cross-origin" in cross.json()["error"]
    cancel = httpx.post(f"{url}/cancel", json={}, headers={"Sec-Fetch-Site": "cross-site", **auth}, timeout=5)
    assert cancel.status_code == 403
    assert httpx.get(f"{url}/capabilities", timeout=5).status_code == 401
    taken = httpx.post(f"{url}/script", json=SCRIPT, headers=auth, timeout=5)
    assert taken.status_code == 202, taken.text
    script_id = taken.json()["script_id"]
    assert wait_until(lambda: script_id in seen), seen
    assert set(seen) == {script_id}  # the refused ones never reached the robot


def test_an_over_limit_body_is_refused_before_the_robot_sees_it(
    exposed_bridge: tuple[str, list[str]],
) -> None:
    url, seen = exposed_bridge
    auth = {"Authorization": f"Bearer {TOKEN}"}
    huge = httpx.post(f"{url}/script", content=b"x" * 300_000, headers=auth, timeout=10)
    assert huge.status_code == 413
    nested = (
        b'{"intent": "confirm", "description": "d", "actionList": ' + b"[" * 50_000 + b"]" * 50_000 + b"}"
    )
    deep = httpx.post(f"{url}/script", content=nested, headers=auth, timeout=10)
    assert deep.status_code == 400 and "MAX_DEPTH" in deep.json()["error"], deep.text
    bidi = {**SCRIPT, "actionList": [{"name": "SayText", "args": ["open\u202ethe door"]}]}
    refused = httpx.post(f"{url}/script", json=bidi, headers=auth, timeout=10)
    assert refused.status_code == 400 and "U+202E" in refused.json()["error"], refused.text
    assert seen == []

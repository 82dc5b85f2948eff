"""The console, end to end in a real browser: `sar up` with the real bridges and their simulators and
the console on a free loopback port, driven by headless Debian chromium (/usr/bin/chromium, ``make
chromium``) through Playwright, never a downloaded browser. Then the console's rules as HTTP sees them
(same origin only, the token beyond the loopback, bad input named).

The tests of the stack run in order on one stack and one page: send an intent from the page and see its
script and both robots' events (NAO's substitution shown), cancel one robot, preview without executing,
a keyboard shortcut, the timelines, the model view, a recording of this very stack opened, scrubbed and
exported. Every screenshot is checked not blank (the variance of its pixels, measured in the page); the
first replaces docs/console.png (the README's picture) only when SAR_UPDATE_SCREENSHOT=1 is set, so a test
run leaves the checkout as it found it.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sar import robots as registry
from shared.ontology import load as load_ontology
from shared.testing import wait_until

pytestmark = pytest.mark.browser
playwright_api = pytest.importorskip("playwright.sync_api", reason="pip install -e '.[test]'")

ROOT = Path(__file__).resolve().parents[1]
SCREENSHOT = (
    ROOT / "docs" / "console.png"
    if os.environ.get("SAR_UPDATE_SCREENSHOT") == "1"
    else Path(tempfile.gettempdir()) / f"sar-console-{os.getpid()}.png"
)
CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# instruct at level 2 with this task state has a TiltHead, which NAO (no head roll) substitutes.
# Every descriptor the choice reads is set, so the live state of the simulated session cannot change it.
LEVEL2 = {
    "level": "2",
    "task-state": '"error"',
    "rapport": '"high"',
    "affect": '"positive"',
    "gaze": '"task"',
}
MOVE = ("yellow-square", "slide", "up")
# The robots `sar up` runs: the registry's whose simulators can run here.
ROBOTS = sorted(
    e.name for e in registry.robots() if not e.simulator.program or shutil.which(e.simulator.program)
)
FINISHED: list[str] = []  # the intent the first test saw run to the end on both robots


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.fail(
            "no /usr/bin/chromium: run `make system-deps` as root (apt-get install -y chromium) first"
        )
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield browser
        browser.close()


def not_blank(page: object, path: Path) -> float:
    """Take a screenshot to ``path`` and return the variance of its grey levels, measured in the page."""
    png = page.screenshot(path=str(path), full_page=False)
    data = "data:image/png;base64," + base64.b64encode(png).decode()
    variance = page.evaluate(
        """async (src) => {
            const img = new Image(); img.src = src; await img.decode();
            const c = document.createElement('canvas'); c.width = img.width; c.height = img.height;
            const g = c.getContext('2d'); g.drawImage(img, 0, 0);
            const d = g.getImageData(0, 0, c.width, c.height).data;
            let sum = 0, sq = 0, n = d.length / 4;
            for (let i = 0; i < d.length; i += 4) { const v = (d[i] + d[i+1] + d[i+2]) / 3; sum += v; sq += v * v; }
            return sq / n - (sum / n) ** 2;
        }""",
        data,
    )
    assert variance > 100, f"{path.name} looks blank (grey-level variance {variance:.1f})"
    return variance


# ---- the stack --------------------------------------------------------------------------------------
class Stack:
    """`sar up` on free ports, its stderr collected; ``url`` is the console's."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        env = {k: v for k, v in os.environ.items() if not k.startswith("SAR_")}
        env["PYTHONPATH"] = str(ROOT)
        argv = [sys.executable, "-m", "sar.cli", "up", "--port", "0", "--no-trace", "--out", str(out)]
        argv += ["--secure", str(out / "secure")]  # its own deployment, not .sar/ in the checkout
        argv += ["--namespace", f"t-console-{os.getpid()}", "--console", f"127.0.0.1:{self.port}"]
        self.process = subprocess.Popen(
            argv, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))

    def stderr(self) -> str:
        return "\n".join(self.lines)

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self._reader.join(5)


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    up = Stack(tmp_path_factory.mktemp("console-stack"))
    try:
        ready = ("console is up", "misty is up", "nao is up", "planner is up", "stack up")
        assert wait_until(lambda: all(r in up.stderr() for r in ready), timeout=90), up.stderr()
        yield up
    finally:
        up.close()


@pytest.fixture(scope="module")
def page(browser: object, stack: Stack) -> Iterator[object]:
    context = browser.new_context(viewport={"width": 1400, "height": 900}, accept_downloads=True)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda err: errors.append(str(err)))
    page.goto(stack.url)
    page.wait_for_selector("body[data-ready=true]", timeout=20_000)
    page.errors = errors
    yield page
    assert not errors, errors
    context.close()


def choose_state(page: object, values: dict[str, str], move: tuple[str, str, str] | None = MOVE) -> None:
    page.fill("#priority", "100")  # above the simulated session's own intents, which would preempt it
    for descriptor, value in values.items():
        page.select_option(f"#cond-{descriptor}", value)
    if move:
        for part, value in zip(("piece", "move", "target"), move, strict=True):
            page.select_option(f"#cond-next-move-{part}", value)


def sent_id(page: object) -> str:
    page.wait_for_function("window.__console.sent !== undefined")
    return page.evaluate("window.__console.sent.id")


def group(page: object, intent_id: str) -> str:
    return f'#live .group[data-intent="{intent_id}"]'


def script_status(page: object, intent_id: str, robot: str) -> str:
    locator = page.locator(f'{group(page, intent_id)} .robot[data-robot="{robot}"] > .status')
    return locator.inner_text() if locator.count() else ""


# ---- the page against the stack -------------------------------------------------------------------
def test_the_page_offers_only_what_the_ontology_allows(page: object) -> None:
    from shared.ontology import load

    o = load()
    levels = page.eval_on_selector_all("#cond-level option", "os => os.map(o => o.textContent)")
    help_levels = [str(v.value) for v in o.vocabulary_by_name["help-level"].values]
    assert levels == ["(current)", *help_levels]
    intents = page.eval_on_selector_all("#intent option", "os => os.map(o => o.value)")
    assert sorted(intents) == sorted(i.name for i in o.intents)
    pieces = page.eval_on_selector_all("#cond-next-move-piece option", "os => os.slice(1).map(o => o.value)")
    assert pieces == [str(v.value) for v in o.symbols("piece").values()]
    robots = page.eval_on_selector_all("#robots input", "is => is.map(i => i.value)")
    assert robots == ROBOTS


def test_an_intent_sent_from_the_page_shows_its_script_and_both_robots_events(
    page: object, stack: Stack
) -> None:
    page.select_option("#intent", "instruct")
    choose_state(page, LEVEL2)
    page.click("#send")
    intent_id = sent_id(page)
    box = group(page, intent_id)
    page.wait_for_selector(f"{box} .status.planned", timeout=10_000)
    for robot in ("misty", "nao"):
        page.wait_for_selector(f'{box} .robot[data-robot="{robot}"] .ev', timeout=15_000)
    assert wait_until(lambda: script_status(page, intent_id, "misty") == "finished", 30), page.inner_text(box)
    assert wait_until(lambda: script_status(page, intent_id, "nao") == "finished", 30), page.inner_text(box)
    FINISHED.append(intent_id)
    text = page.inner_text(box)
    assert "TiltHead" in page.inner_text(f'{box} .robot[data-robot="nao"] .script-text')
    # NAO has no head roll: its bridge substitutes a look, and the page says so.
    substituted = page.inner_text(f'{box} .robot[data-robot="nao"] .ev.substituted')
    assert substituted.startswith("[") and "TiltHead substituted → LookInDirection" in substituted
    assert not page.locator(f'{box} .robot[data-robot="misty"] .ev.substituted').count()
    assert "script accepted" in text and "SayText completed" in text
    # The live view also holds the state the simulated session reports.
    page.wait_for_selector("#state-now th", timeout=15_000)
    shown = page.eval_on_selector_all("#state-now th", "ths => ths.map(t => t.textContent)")
    assert shown and set(shown) <= {d.name for d in load_ontology().descriptors}
    not_blank(page, SCREENSHOT)


def test_one_click_cancels_one_robot_and_the_other_carries_on(page: object) -> None:
    page.select_option("#intent", "instruct")
    choose_state(page, LEVEL2)
    page.evaluate("delete window.__console.sent")
    page.click("#send")
    intent_id = sent_id(page)
    box = group(page, intent_id)
    page.wait_for_selector(f'{box} .robot[data-robot="misty"] .ev', timeout=15_000)
    page.click("#cancel-misty")
    assert wait_until(lambda: script_status(page, intent_id, "misty") == "cancelled", 15), page.inner_text(
        box
    )
    assert wait_until(lambda: script_status(page, intent_id, "nao") == "finished", 30), page.inner_text(box)
    assert page.inner_text("#message").startswith("cancelled misty")


def test_preview_explains_the_behaviour_and_executes_nothing(page: object, stack: Stack) -> None:
    seen: list[str] = []
    page.on("request", lambda r: seen.append(f"{r.method} {r.url}"))
    before = page.evaluate("window.__console.live.stats.scripts")
    page.select_option("#intent", "instruct")
    choose_state(page, LEVEL2)
    page.evaluate("delete window.__console.preview")
    page.click("#preview")
    page.wait_for_function("window.__console.preview !== undefined")
    preview = page.evaluate("window.__console.preview")
    assert preview["outcome"]["status"] == "planned"
    actions = page.eval_on_selector_all("#preview-out .actions li", "ls => ls.map(l => l.textContent)")
    assert [a.split()[0] for a in actions] == [a["name"] for a in preview["scripts"][0]["actionList"]]
    methods = page.inner_text("#preview-out .methods")
    assert "instruct-l2" in methods  # the method chosen for level 2
    assert "(level l2)" in page.inner_text("#preview-out .tree")  # and the fact that chose it
    time.sleep(2)
    intent_id = preview["intent"]["id"]
    assert not page.locator(group(page, intent_id)).count()  # nothing on the bus for it
    assert page.evaluate("window.__console.live.stats.scripts") >= before
    assert not [r for r in seen if r.endswith("/api/intent")]


def test_a_keyboard_shortcut_sends_a_common_intent(page: object) -> None:
    page.evaluate("delete window.__console.sent")
    page.click("h1")  # focus off the form
    page.keyboard.press("1")
    intent_id = sent_id(page)
    assert page.evaluate("window.__console.sent.intent") == "instruct"
    page.wait_for_selector(f"{group(page, intent_id)} .status", timeout=10_000)


def test_the_timelines_draw_each_robots_lanes_from_the_events(page: object, tmp_path: Path) -> None:
    page.click("nav button[data-view=timelines]")
    page.select_option("#timeline-intent", FINISHED[0])
    page.wait_for_selector(f'#timeline svg.timeline[data-intent="{FINISHED[0]}"]')
    labels = page.eval_on_selector_all("#timeline svg text[data-robot]", "ts => ts.map(t => t.textContent)")
    assert labels == ROBOTS
    bars = page.eval_on_selector_all("#timeline svg g.bar", "gs => gs.map(g => g.dataset.action)")
    assert {"SayText", "Pause", "PointAt", "LookInDirection", "SetEyes"} <= set(bars)
    marks = page.eval_on_selector_all(
        "#timeline svg g.mark.substituted", "gs => gs.map(g => [g.dataset.robot, g.dataset.action])"
    )
    # each robot's substitutions, marked where they were made: NAO's TiltHead (it has no head roll) among them
    entries = registry.registry()
    assert all(action in entries[robot].substitutes for robot, action in marks), marks
    assert ["nao", "TiltHead"] in marks
    with page.expect_download() as download:
        page.click("#export-live-svg")
    path = tmp_path / "timeline.svg"
    download.value.save_as(path)
    svg = path.read_text()
    assert svg.startswith("<svg") and 'class="bar"' in svg
    not_blank(page, tmp_path / "timelines.png")


def test_the_model_view_shows_each_intent_and_its_behaviours(page: object, tmp_path: Path) -> None:
    page.click("nav button[data-view=model]")
    page.click("#load-model")
    page.wait_for_selector("#model table", timeout=60_000)
    rows = page.eval_on_selector_all(
        "#model tbody tr",
        "rs => rs.map(r => [r.dataset.intent, Number(r.querySelector('.behaviours').textContent)])",
    )
    counts = dict(rows)
    assert "instruct" in counts and counts["instruct"] > 0
    assert all(n >= 0 for n in counts.values())
    not_blank(page, tmp_path / "model.png")


def test_a_recording_of_the_stack_opens_scrubs_and_exports(
    page: object, stack: Stack, tmp_path: Path
) -> None:
    recordings = sorted(stack.out.glob("*.jsonl"))
    assert recordings, list(stack.out.iterdir())
    page.click("nav button[data-view=session]")
    page.set_input_files("#session-file", str(recordings[0]))
    page.wait_for_selector("#session-controls:not([hidden])", timeout=20_000)
    info = page.inner_text("#session-info")
    total = int(re.search(r": (\d+) messages", info)[1])
    assert total > 50
    full = page.evaluate("window.__console.session.stats.received")
    page.fill("#scrub", "300")
    page.dispatch_event("#scrub", "input")
    part = page.evaluate("window.__console.session.stats.received")
    assert 0 < part < full
    page.fill("#scrub", "1000")
    page.dispatch_event("#scrub", "input")
    page.wait_for_selector("#session-timeline svg.timeline")
    with page.expect_download() as download:
        page.click("#export-html")
    path = tmp_path / "session.html"
    download.value.save_as(path)
    html = path.read_text()
    assert html.startswith("<!doctype html>") and html.count("<svg") >= 1
    assert "cdn" not in html.lower() and "http://" not in html.replace("http://www.w3.org/2000/svg", "")
    not_blank(page, tmp_path / "session.png")


def test_the_mcap_being_written_opens_up_to_where_it_ends(page: object, stack: Stack) -> None:
    (mcap,) = sorted(stack.out.glob("*.mcap"))[:1]
    page.click("nav button[data-view=session]")
    page.set_input_files("#session-file", str(mcap))
    page.wait_for_function(f"document.querySelector('#session-info').textContent.startsWith('{mcap.name}:')")
    info = page.inner_text("#session-info")
    # The recorder is still writing it: its summary is not there yet, and the page says so.
    assert int(re.search(r": (\d+) messages", info)[1]) > 0
    assert "the recording ends early" in info
    assert page.evaluate("window.__console.session.stats.intents") > 0


def test_a_file_that_is_no_recording_is_named_as_such(page: object, tmp_path: Path) -> None:
    bad = tmp_path / "notes.jsonl"
    bad.write_text("this is not json\n")
    page.set_input_files("#session-file", str(bad))
    page.wait_for_function("document.querySelector('#session-info').textContent.startsWith('cannot open')")
    assert "not a recording" in page.inner_text("#session-info")


def test_the_live_view_draws_every_event_of_the_intents_it_shows(page: object) -> None:
    page.click("nav button[data-view=live]")
    page.wait_for_timeout(500)
    # Compared in one animation frame once the page has drawn all it holds (messages keep coming).
    drawn, kept = page.evaluate(
        """() => new Promise((resolve) => {
            const look = () => {
                if (window.__console.live.dirty.size) { requestAnimationFrame(look); return; }
                const drawn = {}, kept = {};
                for (const box of document.querySelectorAll('#live .group')) {
                    drawn[box.dataset.intent] = box.querySelectorAll('.ev').length;
                    const g = window.__console.live.groups.get(box.dataset.intent);
                    kept[box.dataset.intent] = Object.values(g.events).reduce((n, es) => n + es.length, 0);
                }
                resolve([drawn, kept]);
            };
            requestAnimationFrame(look);
        })"""
    )
    assert drawn and drawn == kept


def test_sar_up_takes_a_free_port_when_the_consoles_is_taken() -> None:
    from sar.commands.up import console_service

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        service = console_service(f"127.0.0.1:{port}")
    assert service is not None and service.module == "services.console"
    assert service.args[1].startswith("127.0.0.1:") and service.args[1] != f"127.0.0.1:{port}"
    assert console_service("off") is None
    with pytest.raises(ValueError, match="loopback"):
        console_service("0.0.0.0:8765")


# ---- the console's rules, over HTTP -----------------------------------------------------------------
def http(url: str, method: str = "GET", body: bytes | None = None, headers: dict | None = None):
    import httpx

    return httpx.request(method, url, content=body, headers=headers or {}, timeout=10)


def test_a_cross_origin_request_is_refused(stack: Stack) -> None:
    intent = json.dumps({"intent": "instruct"}).encode()
    done = http(
        stack.url + "api/intent",
        "POST",
        intent,
        {"Content-Type": "application/json", "Origin": "http://elsewhere.example"},
    )
    assert done.status_code == 403 and "cross-origin" in done.text
    form = http(stack.url + "api/intent", "POST", b"intent=instruct", {"Content-Type": "text/plain"})
    assert form.status_code == 415
    cross_site = http(stack.url + "api/vocabulary", headers={"Sec-Fetch-Site": "cross-site"})
    assert cross_site.status_code == 403
    rebound = http(stack.url + "api/vocabulary", headers={"Host": "attacker.example"})
    assert rebound.status_code == 403


def test_bad_intent_requests_are_named(stack: Stack) -> None:
    headers = {"Content-Type": "application/json"}
    done = http(stack.url + "api/intent", "POST", b'{"intent": "instruct", "priority": 300}', headers)
    assert done.status_code == 400 and "$.priority" in done.json()["error"]
    done = http(
        stack.url + "api/preview", "POST", b'{"intent": "instruct", "conditions": {"level": 9}}', headers
    )
    assert done.status_code == 400 and "'level' cannot be 9" in done.json()["error"]


def test_beyond_the_loopback_the_console_needs_a_token() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "services.console", "--listen", "0.0.0.0:0"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
        env={**os.environ, "PYTHONPATH": str(ROOT), "SAR_HTTP_TOKEN": ""},
    )
    assert done.returncode == 2
    assert "reachable from other machines: set SAR_HTTP_TOKEN" in done.stderr


def test_with_a_token_every_request_needs_it() -> None:
    from shared.testing import run_service, start_router

    port = free_port()
    with start_router() as router:
        config = router.client_config("t-console-token")
        with run_service(
            "services.console",
            "--listen",
            f"127.0.0.1:{port}",
            "--token",
            "s3cret-console-token",
            config=config,
            ready="console",
        ):
            url = f"http://127.0.0.1:{port}/"
            assert http(url + "api/vocabulary").status_code == 401
            assert http(url + "api/vocabulary", headers={"Authorization": "Bearer wrong"}).status_code == 401
            assert (
                http(
                    url + "api/vocabulary", headers={"Authorization": "Bearer s3cret-console-token"}
                ).status_code
                == 200
            )
            opened = http(url + "?token=s3cret-console-token")
            assert (
                opened.status_code == 302
                and "sar_console=s3cret-console-token" in opened.headers["set-cookie"]
            )
            assert (
                http(
                    url + "api/vocabulary", headers={"Cookie": "sar_console=s3cret-console-token"}
                ).status_code
                == 200
            )

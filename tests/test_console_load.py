"""The console page keeps up: 50 intents a second for a minute with the page open in headless chromium,
against a stack of its own (router, planner, two stand-in robots, console; no simulated session, so
every message is the test's). Every message the bus carried reaches the page's live view (none missed:
its sequence numbers have no gap and its counts equal what a subscriber of the test's own saw), and the
page's JavaScript heap (Chrome DevTools Protocol, after a garbage collection) stays bounded.
"""

from __future__ import annotations

import os
import threading
import time
from collections import Counter
from dataclasses import replace

import pytest

from shared.bus import Bus, RawSample, Received
from shared.messages import AnyMessage, Cancel, Intent, MessageError, decode
from shared.testing import run_service, start_router
from tests.test_console import ARGS, CHROMIUM, free_port, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.slow]
playwright_api = pytest.importorskip("playwright.sync_api", reason="pip install -e '.[test]'")

RATE = 50  # intents per second
SECONDS = float(os.environ.get("SAR_CONSOLE_LOAD_SECONDS", "60"))
CONDITIONS = {"level": 3, "task-state": "error", "next-move": "yellow-square slide up"}
HEAP_BOUND = 64 * 2**20  # bytes of JS heap the page may use at most


def heap(cdp: object) -> int:
    cdp.send("HeapProfiler.collectGarbage")
    metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
    return int(metrics["JSHeapUsedSize"])


def test_the_page_keeps_up_with_50_intents_a_second_for_a_minute() -> None:
    if not CHROMIUM.exists():
        pytest.fail("no /usr/bin/chromium: run `make system-deps` (as root) first")
    port = free_port()
    with start_router() as router:
        config = router.client_config("t-console-load")
        with (
            run_service("services.planner", config=replace(config, instance="planner"), ready="planner"),
            run_service(
                "services.simrobot",
                "--robot",
                "misty",
                config=replace(config, instance="misty"),
                ready="simrobot",
            ),
            run_service(
                "services.simrobot",
                "--robot",
                "nao",
                config=replace(config, instance="nao"),
                ready="simrobot",
            ),
            run_service(
                "services.console",
                "--listen",
                f"127.0.0.1:{port}",
                config=replace(config, instance="console"),
                ready="console",
            ) as console,
            Bus("load", replace(config, instance="load")) as bus,
            playwright_api.sync_playwright() as p,
        ):
            seen: Counter[str] = Counter()
            lock = threading.Lock()

            def count(sample: RawSample, _: Received) -> None:
                try:
                    kind = type(decode(sample.payload, AnyMessage)).__name__
                except MessageError:
                    kind = "malformed"
                with lock:
                    seen[kind] += 1

            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            errors: list[str] = []
            page.on("pageerror", lambda err: errors.append(str(err)))
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("body[data-ready=true]", timeout=20_000)
            assert wait_until(lambda: page.evaluate("document.querySelector('#link').textContent") == "live")
            cdp = page.context.new_cdp_session(page)
            cdp.send("Performance.enable")
            bus.subscribe_raw(bus.keys.everything(), count)
            time.sleep(1.0)  # the subscription is in place; nothing else talks in this namespace
            base = page.evaluate("({...window.__console.live.stats})")
            heaps = [heap(cdp)]

            total = int(RATE * SECONDS)
            started = time.monotonic()
            for i in range(total):
                delay = started + i / RATE - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                intent = Intent(
                    origin=bus.origin, intent="instruct", robots=("misty", "nao"), conditions=CONDITIONS
                )
                bus.publish(bus.keys.intent(), intent)
                if i % (RATE * 10) == RATE * 10 - 1:
                    heaps.append(heap(cdp))
            sent_for = time.monotonic() - started
            # The robots have queued more scripts than they can play; clear them, so the bus goes quiet.
            for robot in ("misty", "nao"):
                bus.publish(
                    bus.keys.cancel(robot), Cancel(origin=bus.origin, robot=robot, reason="load done")
                )

            final: dict[str, object] = {}

            def caught_up() -> bool:
                """The page has every message the test's subscriber saw (both read at one moment)."""
                with lock:
                    final["seen"] = Counter(seen)
                final["stats"] = page.evaluate("window.__console.live.stats")
                return final["stats"]["received"] - base["received"] == sum(final["seen"].values())

            # The robots report the end of what they ran and had queued; wait for the bus to go quiet.
            quiet_since, last = time.monotonic(), -1
            while time.monotonic() - quiet_since < 5 and time.monotonic() - started < SECONDS + 60:
                with lock:
                    now = sum(seen.values())
                if now != last:
                    quiet_since, last = time.monotonic(), now
                time.sleep(0.2)
            assert wait_until(caught_up, timeout=60, interval=0.5), final
            stats, seen = final["stats"], final["seen"]
            heaps.append(heap(cdp))
            browser.close()
            assert not errors, errors
            console_log = console.output()

    assert sent_for < SECONDS * 1.1, f"the test could only send {total} intents in {sent_for:.1f} s"
    assert stats["gaps"] == 0
    assert seen["Intent"] == total and seen["Outcome"] == total
    events = seen["ActionEvent"] + seen["ScriptEvent"]
    assert stats["intents"] - base["intents"] == total
    assert stats["outcomes"] - base["outcomes"] == total
    assert stats["scripts"] - base["scripts"] == seen["ActionScript"]
    assert stats["events"] - base["events"] == events, (stats, seen)
    assert max(heaps) < HEAP_BOUND, [h // 2**20 for h in heaps]
    # Bounded, not growing with the messages: the heap at the end is not far above the one 10 s in.
    assert heaps[-1] < heaps[1] + 16 * 2**20, [h // 2**20 for h in heaps]
    assert "Traceback" not in console_log
    print(
        f"\n{total} intents in {sent_for:.1f} s, {sum(seen.values())} messages ({events} events); "
        f"page heap MB: {[round(h / 2**20, 1) for h in heaps]}"
    )

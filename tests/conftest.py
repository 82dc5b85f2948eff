"""Shared test fixtures: where the shared benchmark data lives, and a skip when it is absent; a start-up
cache of the run's own; the hypothesis profiles of the two tiers (docs/testing.md)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

from sar import robots

# `make test` runs hypothesis's defaults ("full"); `make test-fast` passes --hypothesis-profile=fast, a
# quarter of the examples (tests/fuzzing.py's SHORT runs scale with it). Both are derandomized where
# tests/fuzzing.py says so; neither changes what a test asserts.
# No deadline in either: an example's time is a benchmark's business, and on a busy 2-core machine a
# first example that waits for the CPU (448 ms for a 0.1 ms round trip, seen) is no defect.
settings.register_profile("full", deadline=None)
settings.register_profile("fast", max_examples=25, deadline=None)
settings.load_profile("full")  # --hypothesis-profile=fast overrides this

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
IPC2020 = SHARED / "benchmarks" / "ipc2020"
LEGACY = SHARED / "legacy" / "sarBehaviorGen" / "models"


def need(path: Path) -> Path:
    """Skip the calling test, naming what is missing, when the shared data is not beside the checkout."""
    if not path.exists():
        pytest.skip(f"needs {path} (the shared benchmark data beside the checkout), which is absent")
    return path


@pytest.fixture(autouse=True, scope="session")
def session_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """The start-up cache (shared/cache.py) and the id journals of this run, not the user's: every process the tests start
    inherits it, also those under `sar up`, which passes no SAR_* variable of ours on. Under
    pytest-xdist the workers share one (the cache is safe for processes starting together,
    tests/test_cache.py), so the models are compiled once per run, not once per worker."""
    saved = {k: os.environ.get(k) for k in ("XDG_CACHE_HOME", "SAR_CACHE_DIR", "SAR_STATE_DIR")}
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    cache = shared / "xdg-cache"
    cache.mkdir(mode=0o700, exist_ok=True)
    os.environ["XDG_CACHE_HOME"] = str(cache)
    os.environ.pop("SAR_CACHE_DIR", None)
    # The services' id journals (shared/delivery.py) of this run too, not left in the user's temporary folder.
    os.environ["SAR_STATE_DIR"] = str(base / "state")
    yield
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


@pytest.fixture
def ipc2020() -> Path:
    return need(IPC2020)


# Under `--dist loadfile` a worker takes a whole file at a time. The files that take longest start first, so
# that no worker is handed a long one when the others are nearly done (longest-first scheduling): each robot's
# own file (it drives its simulated robot in real time), then the others that took longest in the quick tier
# on a quiet 2-core machine (`--durations=0`, summed by file). A file not named keeps its place after these.
# Only the order of files changes, never a test.
LONGEST_FIRST = (
    *(f"test_{name}.py" for name in robots.names()),
    "test_reactive_stack.py",
    "test_introspection.py",
    "test_robot_bridge.py",
    "test_accounting.py",
    "test_robots.py",
    "test_entry_config.py",
    "test_tea.py",
    "test_security.py",
    "test_planner_service.py",
    "test_http_guard.py",
    "test_recorder.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: place for place, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file's own order kept

"""Shared test fixtures: where the shared benchmark data lives, and a skip when it is absent."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
IPC2020 = SHARED / "benchmarks" / "ipc2020"
LEGACY = SHARED / "legacy" / "sarBehaviorGen" / "models"


def need(path: Path) -> Path:
    """Skip the calling test, naming what is missing, when the shared data is not beside the checkout."""
    if not path.exists():
        pytest.skip(f"needs {path} (the shared benchmark data beside the checkout), which is absent")
    return path


@pytest.fixture
def ipc2020() -> Path:
    return need(IPC2020)

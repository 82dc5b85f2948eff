"""The limits and counters of one search: its deadline and depth bound, and what it cut and why."""

from __future__ import annotations

from time import perf_counter


class Run:
    """Limits and counters of one search."""

    __slots__ = ("deadline", "max_depth", "expansions", "cycles", "repeats", "bounded", "timed_out")

    def __init__(self, timeout: float | None, max_depth: int | None) -> None:
        self.deadline = perf_counter() + timeout if timeout is not None else None
        self.max_depth = max_depth or 0
        self.expansions = 0
        self.cycles = 0
        self.repeats = 0  # search nodes cut because the same node had already failed
        self.bounded = 0
        self.timed_out = False

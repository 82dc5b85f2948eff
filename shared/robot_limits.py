"""A robot's safe command ranges, and the one way to clamp a command into them before it is sent.

A driver declares its :class:`Limits` (joint or channel name → :class:`Range`); every numeric value it sends
goes through :meth:`Limits.clamp` first, so nothing out of range ever reaches a robot. A name without a
declared range is an error rather than a pass-through: an undeclared joint has no known safe range.

    LIMITS = Limits({"head.pitch": Range(-40, 26, "deg"), "arm.velocity": Range(0, 100, "%")})
    pitch = LIMITS.clamp("head.pitch", -55)      # -40, and a warning naming the clamp
    LIMITS.clamped                               # Counter({"head.pitch": 1}): every clamp, by name

Every clamp is counted (:attr:`Limits.clamped`, by name) and logged, but not every one on a line of its
own: a limit's 1st, 10th, 100th, 1000th … clamp is logged, each with ``times`` (its clamps so far). A
mapping or calibration that clamps every command of a kind still shows at once and keeps showing, in a
few lines rather than one a command; the counts have the rest.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

from shared import logs

log = logs.get_logger("robot_limits")


class LimitError(ValueError):
    """A value that cannot be clamped: an undeclared name, or not a finite number."""


@dataclass(frozen=True, slots=True)
class Range:
    """The closed interval ``low`` … ``high`` a value must lie in, in ``unit``."""

    low: float
    high: float
    unit: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise LimitError(f"bad range {self.low}..{self.high}")

    def __contains__(self, value: object) -> bool:
        return isinstance(value, int | float) and self.low <= value <= self.high

    def clamp(self, value: float) -> float:
        return min(self.high, max(self.low, value))

    def __str__(self) -> str:
        return f"{self.low:g}..{self.high:g}{(' ' + self.unit) if self.unit else ''}"


@dataclass(frozen=True, slots=True)
class Limits:
    """A robot's declared ranges by name (e.g. ``head.pitch``); see the module docstring."""

    ranges: Mapping[str, Range] = field(default_factory=dict)
    clamped: Counter[str] = field(default_factory=Counter, compare=False, repr=False)
    """How many values each name's range has clamped (changed) so far."""

    def __getitem__(self, name: str) -> Range:
        try:
            return self.ranges[name]
        except KeyError:
            raise LimitError(f"no declared limit for {name!r}; declared: {', '.join(self.ranges)}") from None

    def clamp(self, name: str, value: float) -> float:
        """``value`` clamped into the range of ``name``; a clamp that changes it is counted and logged (a
        mapping bug or an uncalibrated robot is worth seeing; see the module docstring for how often)."""
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise LimitError(f"{name}: {value!r} is not a finite number")
        limit = self[name]
        clamped = limit.clamp(value)
        if clamped != value:
            self.clamped[name] += 1
            times = self.clamped[name]
            if _is_power_of_ten(times):
                log.warning(
                    "command clamped", limit=name, asked=value, sent=clamped, range=str(limit), times=times
                )
        return clamped

    def clamp_all(self, values: Mapping[str, float]) -> dict[str, float]:
        """Each of ``values`` clamped by its own name."""
        return {name: self.clamp(name, value) for name, value in values.items()}


def _is_power_of_ten(n: int) -> bool:
    while n % 10 == 0:
        n //= 10
    return n == 1

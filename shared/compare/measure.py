"""What a comparison measured: per action and robot the calls, times, substitutions and skips, and the verdict.

Times are seconds since the script was submitted to every robot at once (wall clock, as measured). An
action is *lost* on a robot that reported neither that it started, nor that it was skipped or failed, by
the end of the script: that must never happen. :meth:`Comparison.to_builtins` is the JSON form that
``sar compare --json`` prints and ``benchmarks/compare_census.py`` keeps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Final

from shared.messages import Action, ActionScript

MAX_START_DIFF: Final = 0.050  # s: the most two robots' starts of one action may differ


@dataclass(slots=True)
class DriverCall:
    """One driver method the runner called, and the raw robot calls it made."""

    method: str
    args: tuple[Any, ...]
    raw: list[str] = field(default_factory=list)
    sent_at: list[float] = field(default_factory=list)  # loop time of each raw call, as it was sent

    def text(self) -> str:
        return f"{self.method}({', '.join(map(repr, self.args))})"


@dataclass(slots=True)
class Outcome:
    """What one robot did with one action (times in seconds since the script was submitted)."""

    statuses: list[str] = field(default_factory=list)
    started: float | None = None
    completed: float | None = None
    substitute: tuple[Action, ...] = ()
    skipped: str = ""
    error: str = ""
    interrupted: str = ""  # the robot's reason, when something outside the stack cut the action short
    calls: list[DriverCall] = field(default_factory=list)

    @property
    def lost(self) -> bool:
        """Neither started, skipped nor failed: nothing said what became of it."""
        return self.started is None and not self.skipped and not self.error


@dataclass(slots=True)
class ActionComparison:
    index: int
    action: Action
    robots: dict[str, Outcome]

    @property
    def start_diff(self) -> float | None:
        """The spread of the robots' start times, when every robot started the action."""
        starts = [o.started for o in self.robots.values()]
        if any(s is None for s in starts):
            return None
        return max(starts) - min(starts)  # type: ignore[type-var, operator]


@dataclass(slots=True)
class Comparison:
    """One script on every robot."""

    script: ActionScript
    actions: list[ActionComparison]
    script_status: dict[str, str]
    scale: float = 1.0
    clamps: dict[str, dict[str, int]] = field(default_factory=dict)
    """Per robot, the commands its driver clamped into the robot's limits during the script, by limit."""

    @property
    def max_start_diff(self) -> float:
        return max((d for a in self.actions if (d := a.start_diff) is not None), default=0.0)

    def lost(self) -> list[tuple[int, str]]:
        return [(a.index, r) for a in self.actions for r, o in a.robots.items() if o.lost]

    def failed(self) -> list[tuple[int, str, str]]:
        return [(a.index, r, o.error) for a in self.actions for r, o in a.robots.items() if o.error]

    def problems(self, max_diff: float = MAX_START_DIFF) -> list[str]:
        """Why this comparison fails: lost or failed actions, starts too far apart; empty if none."""
        found = [f"action {i} lost on {r}" for i, r in self.lost()]
        found += [f"action {i} failed on {r}: {e}" for i, r, e in self.failed()]
        found += [
            f"action {a.index} ({a.action.name}) starts {a.start_diff * 1000:.1f} ms apart"
            for a in self.actions
            if a.start_diff is not None and a.start_diff > max_diff
        ]
        return found

    def to_builtins(self) -> dict[str, Any]:
        return {
            "intent": self.script.intent,
            "scale": self.scale,
            "max_start_diff_ms": round(self.max_start_diff * 1000, 3),
            "script": self.script_status,
            "problems": self.problems(),
            "clamps": self.clamps,
            "actions": [
                {
                    "index": a.index,
                    "name": a.action.name,
                    "args": list(a.action.args),
                    "start_diff_ms": None if a.start_diff is None else round(a.start_diff * 1000, 3),
                    "robots": {r: _outcome_builtins(o) for r, o in a.robots.items()},
                }
                for a in self.actions
            ],
        }


def _outcome_builtins(o: Outcome) -> dict[str, Any]:
    def ms(t: float | None) -> float | None:
        return None if t is None else round(t * 1000, 3)

    return {
        "events": o.statuses,
        "started_ms": ms(o.started),
        "completed_ms": ms(o.completed),
        "substitute": [{"name": s.name, "args": list(s.args)} for s in o.substitute],
        "skipped": o.skipped,
        "error": o.error,
        "interrupted": o.interrupted,
        "calls": [{"driver": c.text(), "robot": c.raw} for c in o.calls],
        "lost": o.lost,
    }

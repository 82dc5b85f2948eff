"""The stand-in robot: runs scripts one at a time on the timeline of ``timeline.py`` and reports events.

A script is ``accepted`` when it arrives, ``started`` when it runs, and ``finished`` when its last action
is done (``failed`` if an action failed); each action reports ``started`` and ``completed`` (or ``skipped``,
``failed``). Every event carries the script's ``intent_id``. A script of higher priority than the running
one ``preempts`` it; others queue behind it, highest priority first, then in order of arrival. A cancel
stops the running script, or a queued one, or with no script id everything (``cancelled``).

Events go to ``emit`` from the robot's own thread, run in the context the script was submitted in, so
what it logs and sends continues the script's trace. No bus here: the service wires ``emit`` to it.
"""

from __future__ import annotations

import contextvars
import threading
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass

from services.simrobot.timeline import Step, schedule
from shared.messages import ActionEvent, ActionScript, Cancel, Event, Origin, ScriptEvent, ScriptStatus


@dataclass(slots=True)
class _Queued:
    script: ActionScript
    context: contextvars.Context
    arrival: int


class Robot:
    """One simulated robot; ``speed`` > 1 runs its timeline faster. Close it to stop its thread."""

    def __init__(
        self,
        name: str,
        origin: Origin,
        emit: Callable[[Event], object],
        supported: Collection[str],
        *,
        speed: float = 1.0,
    ) -> None:
        self.name, self.origin, self.emit, self.supported, self.speed = name, origin, emit, supported, speed
        self._queue: list[_Queued] = []
        self._arrivals = 0
        self._running: ActionScript | None = None
        self._interrupt: tuple[ScriptStatus, str] | None = None  # (status, by) for the running script
        self._closing = False
        self._wake = threading.Condition()
        self._thread = threading.Thread(target=self._work, name=f"simrobot {name}", daemon=True)
        self._thread.start()

    # ---- from the bus --------------------------------------------------------------------------------
    def submit(self, script: ActionScript) -> None:
        """Accept ``script``: run it now, after the running one, or instead of it (higher priority)."""
        self.emit(self._script_event(script, "accepted"))
        with self._wake:
            self._arrivals += 1
            self._queue.append(_Queued(script, contextvars.copy_context(), self._arrivals))
            self._queue.sort(key=lambda q: (-q.script.priority, q.arrival))
            running = self._running
            if running is not None and script.priority > running.priority and self._interrupt is None:
                self._interrupt = ("preempted", script.id)
            self._wake.notify_all()

    def cancel(self, cancel: Cancel) -> None:
        """Stop the script ``cancel`` names (running or queued), or every script when it names none."""
        with self._wake:
            dropped = [q for q in self._queue if cancel.script_id in (None, q.script.id)]
            self._queue = [q for q in self._queue if q not in dropped]
            running = self._running
            if running is not None and cancel.script_id in (None, running.id):
                self._interrupt = ("cancelled", cancel.id)
            self._wake.notify_all()
        for q in dropped:
            self.emit(self._script_event(q.script, "cancelled", by=cancel.id))

    def close(self) -> None:
        with self._wake:
            self._closing = True
            self._interrupt = self._interrupt or ("cancelled", "shutdown")
            self._wake.notify_all()
        self._thread.join(2.0)

    # ---- the robot's thread --------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._wake:
                while not self._queue and not self._closing:
                    self._wake.wait()
                if self._closing:
                    return
                queued = self._queue.pop(0)
                self._running, self._interrupt = queued.script, None
            queued.context.run(self._perform, queued.script)
            with self._wake:
                self._running = None

    def _perform(self, script: ActionScript) -> None:
        self.emit(self._script_event(script, "started"))
        start = time.monotonic()
        failures: list[str] = []
        for step in schedule(script.actionList, self.supported):
            stopped = self._wait_until(start + step.at_ms / 1000 / self.speed)
            if stopped is not None:
                self.emit(self._script_event(script, stopped[0], by=stopped[1]))
                return
            self.emit(self._action_event(script, step))
            if step.status == "failed":
                failures.append(f"action {step.index} ({step.action}): {step.detail}")
        error = "; ".join(failures)
        self.emit(self._script_event(script, "failed" if error else "finished", error=error))

    def _wait_until(self, deadline: float) -> tuple[ScriptStatus, str] | None:
        """Sleep until ``deadline``; the interruption (status, by) if one came first."""
        with self._wake:
            while self._interrupt is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._wake.wait(left)
            return self._interrupt

    # ---- messages ------------------------------------------------------------------------------------
    def _script_event(
        self, script: ActionScript, status: ScriptStatus, *, error: str = "", by: str = ""
    ) -> ScriptEvent:
        return ScriptEvent(
            origin=self.origin,
            intent_id=script.intent_id,
            script_id=script.id,
            robot=self.name,
            status=status,
            error=error,
            by=by,
        )

    def _action_event(self, script: ActionScript, step: Step) -> ActionEvent:
        return ActionEvent(
            origin=self.origin,
            intent_id=script.intent_id,
            script_id=script.id,
            robot=self.name,
            index=step.index,
            action=step.action,
            status=step.status,
            error=step.detail if step.status == "failed" else "",
            reason=step.detail if step.status == "skipped" else "",
        )

"""Reactive actions beside planned scripts on one robot: which gets a part of the robot, and when.

The bridge shell (``shared/robot_bridge.py``) gives every robot one :class:`Arbiter` beside its
:class:`~shared.script_runner.ScriptRunner`, on the same loop and driver, so the rule below is the same on
every robot. The runner tells it when a script starts and ends and when everything is cancelled (its
``parts`` hook: :class:`~shared.script_runner.PartsHook`); the bridge hands it every ``ReactiveAction``.

A *part* is an ontology action's ``channel`` (voice, head, arms, eyes). The parts of an action list are
the channels of its actions as this robot performs them (a substitute's own channels: a robot that
points with its head uses its head).

The policy
----------
- **A script owns every part of the robot from its start to its end** (``script_holds = "every-part"``,
  the default). When a script starts, it reserves the parts; a reaction running on one of them is
  stopped at once (``preempted``, ``by`` the script; if it was speaking, its speech is stopped before the
  script's first speech goes out, while the script's other parts go on at once) and sends nothing more.
  So no reactive command goes to the robot while a script runs, and none shares the robot's client or
  the bridge's loop with the script's commands. The other policy, ``"its-parts"``, reserves only the
  parts the script's ``actionList`` uses, and reactions on the others go on (a blink while the robot
  speaks); ``benchmarks/reactive.py`` measures both, and ``docs/reactive.md`` says why the default is
  the default.
- **A reaction that needs a reserved part** is dropped (``when_busy = "drop"``: ``dropped``, reason part
  busy) or held (``"hold"``: ``held``; the newest of its rule is kept, an older one ``dropped`` as
  superseded). When the script ends, the held reactions whose parts are free run (``started``), oldest
  first; one still held ``hold_ms`` after it arrived is ``dropped`` (held too long).
- **Between reactions**, a newer one on a busy part preempts the running one unless that one has a higher
  ``priority``, in which case the newer is dropped.
- **A Cancel of everything** (no script id) stops every reaction, running or held (``cancelled``, ``by`` the
  Cancel), and for ``quiet_s`` after it every new reaction is dropped: a stopped robot stays still.
- **The bound.** The runner never waits for a reaction: a script's commands go out at their due times
  whatever runs, and only its first speech may wait, for ``stop_speech``, when a reaction was speaking.
  What is left is the robot's own: a reaction's command still in flight when the script's goes out
  (one per part at most), and the second half of a blink a script stopped (``carried_through``: the
  eyes open again). ``benchmarks/reactive.py`` measures what reactions add, action by action,
  against the same scripts run alone (``docs/reactive.md`` states the bound from it).

Every reactive action the arbiter took gets exactly one final event: ``completed``, ``dropped``,
``preempted``, ``cancelled`` or ``failed``.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Final, Literal

from shared import logs
from shared import ontology as onto
from shared.messages import Action, ActionScript, Origin, ReactiveAction, ReactiveEvent, ReactiveStatus
from shared.script_runner import (
    VOICE,
    Clock,
    Driver,
    DriverError,
    LoopClock,
    action_problem,
    argument_specs,
    driven,
)

log = logs.get_logger("reactive_arbiter")

QUIET_AFTER_CANCEL_S: Final = 2.0
ScriptHolds = Literal["its-parts", "every-part"]
SCRIPT_HOLDS: Final[ScriptHolds] = "every-part"  # the default: measured in benchmarks/reactive.py
ACTION_TIMEOUT_S: Final = 10.0  # a reaction is a few short moves: this is far beyond any of them


@dataclass(eq=False, slots=True)
class _Reaction:
    action: ReactiveAction
    calls: tuple[Action, ...]  # as this robot performs them (substitutes in place), Pauses kept
    parts: frozenset[str]
    arrived: float
    task: asyncio.Task[None] | None = None
    speaking: bool = False  # its speech was sent and has not completed
    ended: bool = False  # its final event went out


@dataclass(slots=True)
class _Counts:
    """What the arbiter did, for logs and the benchmark."""

    received: int = 0
    started: int = 0
    completed: int = 0
    held: int = 0
    dropped: int = 0
    preempted: int = 0
    cancelled: int = 0
    failed: int = 0
    speech_stops: int = 0
    by_reason: dict[str, int] = field(default_factory=dict)


class Arbiter:
    """Runs ``robot``'s reactive actions through ``driver`` beside its scripts (see the module docstring)."""

    def __init__(
        self,
        driver: Driver,
        *,
        robot: str,
        origin: Origin,
        emit: Callable[[ReactiveEvent], None],
        clock: Clock | None = None,
        ontology: onto.Ontology | None = None,
        quiet_s: float = QUIET_AFTER_CANCEL_S,
        script_holds: ScriptHolds = SCRIPT_HOLDS,
    ) -> None:
        self.driver, self.robot, self.origin, self.emit = driver, robot, origin, emit
        self.clock: Clock = clock or LoopClock()
        self.quiet_s = quiet_s
        self.script_holds = script_holds
        ontology = ontology or onto.load()
        self._specs = argument_specs(ontology)
        self._driven = driven(ontology)
        self._every_part = frozenset(a.channel for a in self._driven.values())
        self._reserved: dict[str, str] = {}  # part → the id of the script that holds it
        self._running: dict[str, _Reaction] = {}  # part → the reaction using it
        self._held: dict[str, _Reaction] = {}  # rule → its newest held reaction
        self._quiet_until = float("-inf")
        self._quiet_by = ""
        self._tasks: set[asyncio.Task[None]] = set()
        self.counts = _Counts()

    # ---- what the bridge calls ---------------------------------------------------------------------
    def submit(self, action: ReactiveAction) -> None:
        """Take a reactive action: run it, hold it or drop it (by the policy above); events say which."""
        self.counts.received += 1
        now = self.clock.time()
        if now < self._quiet_until:
            self._final(action, "dropped", reason=f"quiet after cancel {self._quiet_by}")
            return
        calls, problem = self._realise(action.actionList)
        if problem:
            self._final(action, "dropped", reason=problem)
            return
        reaction = _Reaction(action, calls, self._parts_of(calls), now)
        busy = sorted(reaction.parts & self._reserved.keys())
        if busy:
            self._busy(reaction, busy)
            return
        self._start(reaction)

    def shed(self, action: ReactiveAction) -> None:
        """A reactive action that found the bridge's queue full: dropped, never run."""
        self._final(action, "dropped", reason="overloaded: the bridge's queue of reactive actions is full")

    # ---- the runner's parts hook (shared.script_runner.PartsHook) ----------------------------------
    def script_starts(self, script: ActionScript) -> dict[str, asyncio.Future[None]]:
        """``script`` takes its parts: stop the reactions on them now. If one was speaking, its speech is
        stopped, and the script's first voice command waits for that (the future answered for ``voice``)."""
        if self.script_holds == "every-part":
            parts = self._every_part
        else:
            calls, _ = self._realise(script.actionList, lenient=True)
            parts = self._parts_of(calls)
        for part in parts:
            self._reserved[part] = script.id
        stop_speech = False
        for reaction in {self._running[p] for p in parts if p in self._running}:
            stop_speech |= reaction.speaking
            self._interrupt(reaction, "preempted", by=script.id)
        if not stop_speech:
            return {}
        # The runner speaks only to a silent robot: its first speech waits for this, nothing else does.
        self.counts.speech_stops += 1
        return {VOICE: self._spawn(self._stop_speech())}

    async def _stop_speech(self) -> None:
        try:
            await self.driver.stop_speech()
        except Exception as err:
            log.error("stop speech failed", robot=self.robot, error=str(err))

    def script_ends(self, script: ActionScript) -> None:
        """``script`` frees its parts; the held reactions run once the runner has had its turn."""
        for part in [p for p, owner in self._reserved.items() if owner == script.id]:
            del self._reserved[part]
        # Not now: the runner may start its next script in this same turn of the loop, and a held
        # reaction started in between would only be preempted at once.
        asyncio.get_running_loop().call_soon(self._resume)

    def cancel_all(self, by: str) -> None:
        """A Cancel of everything (``by`` its id): stop every reaction and stay quiet a while."""
        self._quiet_until, self._quiet_by = self.clock.time() + self.quiet_s, by
        for reaction in list(self._held.values()):
            self._final(reaction.action, "cancelled", by=by, reaction=reaction)
        self._held.clear()
        for reaction in set(self._running.values()):
            self._interrupt(reaction, "cancelled", by=by)

    async def close(self) -> None:
        """Cancel what runs and what is held (``by`` shutdown) and wait for it to stop."""
        self.cancel_all("shutdown")
        if self._tasks:
            await asyncio.gather(*self._tasks, return_exceptions=True)

    # ---- inside ------------------------------------------------------------------------------------
    def _busy(self, reaction: _Reaction, busy: Sequence[str]) -> None:
        action = reaction.action
        owners = ", ".join(f"{p} ({self._reserved[p]})" for p in busy)
        if action.when_busy == "drop":
            self._final(action, "dropped", reason=f"part busy: {owners} used by a script")
            return
        older = self._held.pop(action.rule, None)
        if older is not None:
            self._final(older.action, "dropped", reason=f"superseded by {action.id}", reaction=older)
        self._held[action.rule] = reaction
        self._event(action, "held", reason=f"part busy: {owners} used by a script", parts=reaction.parts)
        self.counts.held += 1
        self._spawn(self._expire(reaction))

    async def _expire(self, reaction: _Reaction) -> None:
        await self.clock.sleep(reaction.action.hold_ms / 1000)
        if self._held.get(reaction.action.rule) is reaction:
            del self._held[reaction.action.rule]
            self._final(
                reaction.action,
                "dropped",
                reason=f"held longer than {reaction.action.hold_ms} ms",
                reaction=reaction,
            )

    def _resume(self) -> None:
        for rule, reaction in sorted(self._held.items(), key=lambda item: item[1].arrived):
            if reaction.parts & self._reserved.keys():
                continue  # the next script has the part: still held
            del self._held[rule]
            self._start(reaction)

    def _start(self, reaction: _Reaction) -> None:
        for other in {self._running[p] for p in reaction.parts if p in self._running}:
            if other.action.priority > reaction.action.priority:
                self._final(reaction.action, "dropped", reason=f"part busy with reaction {other.action.id}")
                return
        for other in {self._running[p] for p in reaction.parts if p in self._running}:
            self._interrupt(other, "preempted", by=reaction.action.id)
        for part in reaction.parts:
            self._running[part] = reaction
        reaction.task = self._spawn(self._perform(reaction))

    def _interrupt(self, reaction: _Reaction, status: ReactiveStatus, by: str) -> None:
        self._release(reaction)
        if reaction.task is not None:
            reaction.task.cancel()
        self._final(reaction.action, status, by=by, reaction=reaction)

    def _release(self, reaction: _Reaction) -> None:
        for part in reaction.parts:
            if self._running.get(part) is reaction:
                del self._running[part]

    async def _perform(self, reaction: _Reaction) -> None:
        action = reaction.action
        self.counts.started += 1
        self._event(action, "started", parts=reaction.parts)
        dones: list[asyncio.Future[None]] = []
        due = self.clock.time()
        try:
            for call in reaction.calls:
                if call.name == "Pause":
                    due += int(call.args[0]) / 1000
                    await self.clock.sleep(due - self.clock.time())
                    continue
                spec = self._driven[call.name]
                if spec.channel == VOICE and reaction.speaking:
                    await asyncio.wait([dones[-1]])  # one voice: the reaction's own speech in turn
                done = asyncio.ensure_future(await getattr(self.driver, spec.method)(*call.args))
                if spec.channel == VOICE:
                    reaction.speaking = True
                    done.add_done_callback(lambda _: setattr(reaction, "speaking", False))
                dones.append(done)
            if dones:
                finished, _ = await asyncio.wait(dones, timeout=ACTION_TIMEOUT_S)
                if len(finished) < len(dones):
                    raise DriverError(f"no completion reported within {ACTION_TIMEOUT_S:g} s")
                errors = [d.exception() for d in dones if d.exception() is not None]
                if errors:
                    raise DriverError(str(errors[0]))
            self._release(reaction)
            self._final(action, "completed", reaction=reaction)
        except asyncio.CancelledError:
            raise  # preempted or cancelled: whoever did it said so
        except Exception as err:
            self._release(reaction)
            self._final(action, "failed", error=str(err) or type(err).__name__, reaction=reaction)
        finally:
            for done in dones:
                done.cancel()

    def _realise(self, actions: Sequence[Action], *, lenient: bool = False) -> tuple[tuple[Action, ...], str]:
        """``actions`` as this robot performs them (substitutes in place), or a problem. ``lenient`` (a
        script's, which the runner checks and reports itself): keep what can be read, say nothing."""
        calls: list[Action] = []
        for action in actions:
            if action.name not in self._specs:
                if lenient:
                    continue
                return (), f"{action.name} is not an ontology action"
            problem = action_problem(action, self._specs[action.name])
            if problem and not lenient:
                return (), f"bad arguments: {problem}"
            if action.name == "Pause" or action.name in self.driver.actions:
                calls.append(action)
                continue
            substitution = self.driver.substitutions.get(action.name)
            if substitution is None:
                if lenient:
                    continue
                return (), f"unsupported: {self.robot} cannot {action.name}"
            try:
                replaced = tuple(substitution.replace(action))
            except Exception as err:
                if lenient:
                    calls.append(action)  # the part the action names, at least
                    continue
                return (), f"substitute for {action.name} raised {err!r}"
            calls.extend(c for c in replaced if c.name in self._driven)
        return tuple(calls), ""

    def _parts_of(self, calls: Sequence[Action]) -> frozenset[str]:
        return frozenset(self._driven[c.name].channel for c in calls if c.name in self._driven)

    def _spawn(self, coro: object) -> asyncio.Task[None]:
        task = asyncio.ensure_future(coro)  # type: ignore[arg-type]
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    def _final(
        self,
        action: ReactiveAction,
        status: ReactiveStatus,
        *,
        reason: str = "",
        by: str = "",
        error: str = "",
        reaction: _Reaction | None = None,
    ) -> None:
        if reaction is not None:
            if reaction.ended:
                return
            reaction.ended = True
        counts = self.counts
        setattr(counts, status, getattr(counts, status) + 1)
        if status == "dropped":
            kind = reason.split(":")[0].split(" by ")[0]
            counts.by_reason[kind] = counts.by_reason.get(kind, 0) + 1
        parts = reaction.parts if reaction is not None else frozenset()
        self._event(action, status, reason=reason, by=by, error=error, parts=parts)

    def _event(
        self,
        action: ReactiveAction,
        status: ReactiveStatus,
        *,
        reason: str = "",
        by: str = "",
        error: str = "",
        parts: frozenset[str] = frozenset(),
    ) -> None:
        event = ReactiveEvent(
            origin=self.origin,
            robot=self.robot,
            action_id=action.id,
            rule=action.rule,
            behaviour=action.behaviour,
            status=status,
            parts=tuple(sorted(parts)),
            reason=reason,
            by=by,
            error=error,
            trigger=action.trigger,
        )
        try:
            self.emit(event)
        except Exception:  # a failing publisher must not stop the robot
            log.exception("emit failed", robot=self.robot, status=status)

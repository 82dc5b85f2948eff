"""Runs action scripts on any robot with one timing semantics: the shared core of every robot bridge.

Pure asyncio, no bus: a bridge gives the runner a :class:`Driver` for its robot and an ``emit`` callback
(to publish events), calls :meth:`ScriptRunner.submit` / :meth:`ScriptRunner.cancel` from the loop the
runner's :meth:`ScriptRunner.run` task runs on (``loop.call_soon_threadsafe`` from bus threads), and
answers the capabilities query with :meth:`ScriptRunner.capabilities`.

Timing (``docs/architecture.md``, "Execution on robots"), the same on every robot
-----------------------------------------------------------------------------
- Actions are due on the script's own clock: an action is due when the script starts plus the ``Pause``
  milliseconds before it (0–10000 each, the ontology's range; the runner keeps them, the driver never
  sees a Pause). At its due time an action's command goes out without waiting for the one before to
  complete, or even to be taken: how fast a robot answers never delays what follows, so two robots
  given one script start each action at the same moments.
- Commands for one part of the robot go out in ``actionList`` order, each once the one before on that part
  was taken (the part is each action's ``channel`` in the ontology: voice, head, arms, eyes), so a robot
  never receives two head moves in the wrong order; different parts go out side by side. On a channel
  the driver keeps in order itself (its ``keeps_order``), each goes once the one before was handed to
  the driver, without waiting for the robot's answer.
- Speech queues: a ``SayText`` that is due while speech is playing waits until that speech ends, then
  speaks (the runner keeps this queue, so a driver is asked to speak only when the robot is silent).
  Actions after it do not wait. Its ``started`` event comes when it is really spoken.
- A script has ``finished`` when every action has completed as the robot reports it (speech on its TTS
  completion, motion after its duration); ``failed`` if any action failed (``error`` names each one);
  otherwise ``interrupted`` if the robot cut an action short that the stack did not stop (the driver's
  :class:`Interrupted` while the script was neither cancelled nor preempted: someone else stopped it).
- Readiness: a driver with ``ready()`` is asked before a script's first action is due; if it raises
  (or takes more than ``ready_timeout``), the script is ``failed`` up front with ``error`` "not started:
  …" and none of its actions is sent (a robot whose event stream is down would run half of it).
- Each action's completion is awaited for as long as the action may take (the driver's
  ``time_limit(call)``, derived from the action: speech at the robot's rate, a motion's duration) plus
  ``time_limit_grace`` (:data:`DRIVER_GRACE`, on the runner's clock), else for ``action_timeout``; an
  action without completion by then is stopped on the robot (``stop_speech`` for the voice,
  ``stop_motion`` for the rest) and ``failed``.

Events (``shared.messages``), all passed to ``emit``
----------------------------------------------------
- script: ``accepted`` on arrival, ``started``, then ``finished`` / ``failed``; or ``cancelled`` (``by`` the
  Cancel's id, or ``shutdown``) / ``preempted`` (``by`` the script that displaced it). A script dropped
  because the queue is full gets ``failed`` with ``error`` "overloaded: dropped, …"; a second script with
  the id of one accepted before (of the last ``IDS_REMEMBERED``) gets ``refused`` alone, not ``accepted``.
- action: ``started`` (the robot took the command), then ``completed`` (or ``interrupted``, with the
  robot's ``reason``, when something outside the stack cut it short); ``failed`` with the robot's error
  (or a bad argument, or no completion within its bound); ``skipped`` with a reason (an action
  the robot cannot do and has no substitute for); ``substituted`` with what is done instead, then
  ``started``/``completed`` of the substitute. Once a script is cancelled or preempted its actions report
  nothing more: the script event is the last word on it.

Priority
--------
A script of higher ``priority`` than the running one preempts it: the robot's speech and motion stop
(``stop_speech``, ``stop_motion``), the old script reports ``preempted``, the new one starts. Equal or lower
priority queues (highest first, then by arrival), at most ``queue_size`` scripts; one more drops the last
in that order. A Cancel with a ``script_id`` stops that script (running or queued); without one, the
running script and the whole queue, and it stops the robot's speech and motion even when idle.

The driver interface (what a bridge implements; see :class:`Driver`)
--------------------------------------------------------------------
One async method per ontology action that has a ``channel`` and that the driver performs (:func:`driven`: the
action's name in snake case; :class:`Driver` lists those every robot has), taking the action's wire arguments in the ontology's order, already checked against its
vocabularies, plus ``stop_speech`` and ``stop_motion``; for the ontology's actions today::

    async def say_text(self, text: str) -> Done
    async def point_at(self, direction: str, arm: str) -> Done        # direction: point-direction; arm: left/right/both
    async def look_in_direction(self, direction: str) -> Done         # look-direction
    async def set_eyes(self, emotion: str) -> Done                    # emotion
    async def tilt_head(self, side: str, amount: str) -> Done         # left/right, small/large
    async def blink(self) -> Done
    async def stop_speech(self) -> None
    async def stop_motion(self) -> None

- Awaiting the method *sends* the command and returns once the robot accepted it; it raises
  :class:`DriverError` (its text names the robot's error, e.g. ``POST head: HTTP 500 …``) if not.
- The returned :data:`Done` resolves when the robot reports the action complete, or raises
  :class:`DriverError` if the robot reports a failure. It may raise :class:`Interrupted` after a stop.
- ``left``/``right`` are the robot's own (its left arm, turning to its left), whatever the robot's API calls them.
- Optionally, ``async ready()``: returns once the robot can run a script as a whole (its event stream
  up, say), or raises :class:`DriverError` saying why not; the runner bounds it (see Readiness).
- Optionally, ``time_limit(action) -> float | None``: how long the robot may take to complete ``action``
  once started, derived from the action (speech length at the robot's rate, motion time; None: unknown).
  A driver may stop the action on the robot itself at its limit and fail it; the runner waits that long
  plus ``time_limit_grace`` (:data:`DRIVER_GRACE`) for the verdict, then stops it on the robot and
  fails it (a long phrase is not failed at a fixed 60 s while the robot keeps talking).
- A driver's calls are sent at most once once they may have reached the robot: one whose answer was
  lost raises :class:`DriverError` (never re-sent; ``shared/robot_http.py`` holds it for HTTP robots).
- Optionally, ``keeps_order``: the channels (not ``voice``) whose commands the driver itself keeps in
  the order it was called in, whatever the robot's answers (it composes them into one motion, say): the
  runner hands it the next command of such a channel without waiting for the robot to take the last.
- Optionally, ``prepare(actions)`` (not async; it must not block): the runner calls it with a script's
  ``actionList`` when it accepts the script, before it starts (it may wait in the queue), so a driver may ready in the
  background what takes the robot long to take (a sound to upload); the actions come when due as ever.
- Every numeric value sent to the robot goes through the driver's ``limits`` (:class:`shared.robot_limits.Limits`)
  first: nothing out of range reaches a robot.
- ``actions`` names the ontology actions the driver performs; ``substitutions`` maps others to a
  :class:`Substitution` (supported actions done instead, and a description for the capabilities);
  anything else is reported ``skipped``. A substitute may be the action itself, which the driver's
  method for it then performs by other means than the action names (emotions shown on a robot
  without eyes, say): it is reported ``substituted`` all the same. ``Pause`` is the runner's and need not be listed.
"""

from __future__ import annotations

import asyncio
import contextvars
import heapq
import itertools
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final, Protocol, runtime_checkable

from shared import logs
from shared import ontology as onto
from shared.delivery import RecentIds
from shared.messages import (
    Action,
    ActionEvent,
    ActionScript,
    ActionStatus,
    Cancel,
    Capabilities,
    Event,
    Origin,
    ScriptEvent,
    ScriptStatus,
)
from shared.robot_limits import Limits

log = logs.get_logger("script_runner")

Done = Awaitable[None]
"""Resolves when the robot reports an action complete; raises :class:`DriverError` if it failed."""

VOICE: Final = "voice"  # the channel whose turn is held until the speech has been heard


def driven(ontology: onto.Ontology | None = None) -> dict[str, onto.RobotAction]:
    """The ontology actions a driver performs, by name: each with its ``method`` (``say_text``), its wire
    arguments (the method's, in order) and its ``channel``. ``Pause`` is the runner's own."""
    return {a.name: a for a in (ontology or onto.load()).actions if a.channel}


SHUTDOWN: Final = "shutdown"
DRIVER_GRACE: Final = 5.0  # s the runner waits past a driver's time_limit for its verdict
READY_TIMEOUT: Final = 5.0
DUPLICATE: Final = "duplicate: a script with this id was accepted already; it is not run again"


# ---- the driver interface --------------------------------------------------------------------------
class DriverError(Exception):
    """The robot refused or failed a command; the text is the event's ``error`` (name the call and why)."""


class Interrupted(DriverError):
    """An action stopped before it completed (``stop_speech``, ``stop_motion`` or a newer command)."""


@dataclass(frozen=True, slots=True)
class Substitution:
    """What a robot does instead of an action it cannot do: ``replace`` turns the action into actions the
    driver supports; ``description`` is what the capabilities say (e.g. "eye LEDs for SetEyes")."""

    description: str
    replace: Callable[[Action], Sequence[Action]]


@runtime_checkable
class Driver(Protocol):
    """A robot as the runner drives it; see the module docstring for the contract."""

    @property
    def limits(self) -> Limits: ...

    @property
    def actions(self) -> frozenset[str]: ...

    @property
    def substitutions(self) -> Mapping[str, Substitution]: ...

    async def say_text(self, text: str) -> Done: ...

    async def point_at(self, direction: str, arm: str) -> Done: ...

    async def look_in_direction(self, direction: str) -> Done: ...

    async def set_eyes(self, emotion: str) -> Done: ...

    async def tilt_head(self, side: str, amount: str) -> Done: ...

    async def stop_speech(self) -> None: ...

    async def stop_motion(self) -> None: ...


async def done_now() -> None:
    """A :data:`Done` for an action that is complete once the robot took it (an eye image, say)."""


_carried_on: set[asyncio.Task[None]] = set()


def carried_through(work: Awaitable[None]) -> Done:
    """A :data:`Done` for ``work`` that goes on to its end when whoever waits stops waiting (a blink's
    second half: a blink stopped half way still opens the eyes). A failure nobody waits for is logged."""
    task = asyncio.ensure_future(work)
    _carried_on.add(task)

    def ended(task: asyncio.Task[None]) -> None:
        _carried_on.discard(task)
        if not task.cancelled() and not isinstance(task.exception(), Interrupted | type(None)):
            log.warning("an action's last step failed", error=str(task.exception()))

    task.add_done_callback(ended)
    return asyncio.shield(task)


# ---- clocks ----------------------------------------------------------------------------------------
class Clock(Protocol):
    """Where the runner's time comes from: the event loop's (default) or a test's :class:`ManualClock`."""

    def time(self) -> float: ...

    async def sleep(self, seconds: float) -> None: ...


class LoopClock:
    """The running event loop's monotonic time, and sleeps that end on time.

    The loop waits on epoll in whole milliseconds, rounded up, so a plain ``asyncio.sleep`` ends up to a
    millisecond late, and every action due after a Pause would start that much late. This sleep wakes
    ``SPIN`` seconds early and yields to the loop until the moment comes (the other tasks run meanwhile).
    """

    SPIN: Final = 0.0015

    def time(self) -> float:
        return asyncio.get_running_loop().time()

    async def sleep(self, seconds: float) -> None:
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        if seconds > self.SPIN:
            await asyncio.sleep(seconds - self.SPIN)
        await asyncio.sleep(0)
        while loop.time() < end:
            await asyncio.sleep(0)


class ManualClock:
    """Time that moves only when a test calls :meth:`advance`, waking sleepers in deadline order."""

    def __init__(self) -> None:
        self.now = 0.0
        self._sleepers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._order = itertools.count()

    def time(self) -> float:
        return self.now

    async def sleep(self, seconds: float) -> None:
        if seconds <= 0:
            await asyncio.sleep(0)
            return
        future = asyncio.get_running_loop().create_future()
        heapq.heappush(self._sleepers, (self.now + seconds, next(self._order), future))
        await future

    async def advance(self, seconds: float) -> None:
        """Move time on by ``seconds``, letting what each wake-up starts run before the next one."""
        target = self.now + seconds
        await settle()
        while self._sleepers and self._sleepers[0][0] <= target:
            deadline, _, future = heapq.heappop(self._sleepers)
            self.now = max(self.now, deadline)
            if not future.done():
                future.set_result(None)
                await settle()
        self.now = target
        await settle()


async def settle(rounds: int = 50) -> None:
    """Let every ready task run until it waits (a few loop turns)."""
    for _ in range(rounds):
        await asyncio.sleep(0)


# ---- argument checks -------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _ArgSpec:
    name: str
    allowed: frozenset[str] | None = None  # a vocabulary's wire values; None: any text
    minimum: int | None = None  # set for integer (duration) arguments
    maximum: int | None = None


def _arg_specs(o: onto.Ontology) -> dict[str, tuple[_ArgSpec, ...]]:
    """Each ontology action's wire arguments, with the values the ontology allows."""
    specs: dict[str, tuple[_ArgSpec, ...]] = {}
    for action in o.actions:
        params = {p.name: p for p in action.params}
        specs[action.name] = tuple(_arg_spec(o, w, params) for w in action.args)
    return specs


def _arg_spec(o: onto.Ontology, wire: onto.WireArg, params: Mapping[str, onto.Param]) -> _ArgSpec:
    if wire.source not in params:  # from the lexicon: free text
        return _ArgSpec(wire.name)
    vocabulary = o.vocabulary_by_name[params[wire.source].type]
    if vocabulary.kind == "duration":
        return _ArgSpec(wire.name, minimum=vocabulary.minimum or 0, maximum=vocabulary.maximum)
    values = frozenset(str(v.value) for v in o.symbols(vocabulary.name).values())
    return _ArgSpec(wire.name, allowed=values)


def _problem(action: Action, specs: Sequence[_ArgSpec]) -> str:
    """What is wrong with ``action``'s arguments, or ``""``."""
    if len(action.args) != len(specs):
        names = ", ".join(s.name for s in specs)
        return f"{action.name} takes {len(specs)} argument(s) ({names}), got {len(action.args)}"
    for spec, value in zip(specs, action.args, strict=True):
        if spec.minimum is not None:
            if not isinstance(value, int) or not spec.minimum <= value <= (spec.maximum or value):
                return f"{spec.name}={value!r} is not an integer in {spec.minimum}..{spec.maximum}"
        elif not isinstance(value, str) or not value.strip():
            return f"{spec.name}={value!r} is not a non-empty string"
        elif spec.allowed is not None and value not in spec.allowed:
            return f"{spec.name}={value!r} is not one of {', '.join(sorted(spec.allowed))}"
    return ""


argument_specs = _arg_specs
action_problem = _problem


class PartsHook(Protocol):
    """What else drives the robot beside scripts (the reactive arbiter, ``shared/reactive_arbiter.py``):
    told when a script starts (before its first action; it answers, per part, a future that is done when
    that part is free for the script, e.g. once a reaction's speech was stopped), when it ends, and when
    everything is cancelled (a Cancel without a script id, or the runner closing: ``shutdown``)."""

    def script_starts(self, script: ActionScript) -> Mapping[str, asyncio.Future[None]]: ...

    def script_ends(self, script: ActionScript) -> None: ...

    def cancel_all(self, by: str) -> None: ...


# ---- the runner ------------------------------------------------------------------------------------
@dataclass(slots=True)
class _Queued:
    script: ActionScript
    arrival: int
    context: contextvars.Context


@dataclass(eq=False, slots=True)
class _Run:
    """A script while it runs: its task, the tasks it spawned, its speech queue, what stopped it."""

    script: ActionScript
    context: contextvars.Context
    task: asyncio.Task[None] | None = None
    stop: tuple[ScriptStatus, str] | None = None
    tasks: list[asyncio.Task[None]] = field(default_factory=list)
    # per channel, the turn of its last command: done when the next may go (speech: once heard)
    turns: dict[str, asyncio.Future[None]] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    interrupted: bool = False  # an action was cut short on the robot by something outside the stack


class _Report:
    """Emits the events of one action (``started`` once) and records its failure on the run."""

    def __init__(self, runner: ScriptRunner, run: _Run, index: int, action: str) -> None:
        self.runner, self.run, self.index, self.action = runner, run, index, action
        self._started = False

    def started(self) -> None:
        if not self._started:
            self._started = True
            self.emit("started")

    def failed(self, error: str) -> None:
        self.run.failures.append(f"action {self.index} ({self.action}): {error}")
        self.emit("failed", error=error)

    def emit(self, status: ActionStatus, **detail: object) -> None:
        self.runner._emit_action(self.run, self.index, self.action, status, **detail)


class ScriptRunner:
    """Runs scripts on ``driver`` for robot ``robot``; events go to ``emit`` (see the module docstring).

    Start :meth:`run` as a task; call :meth:`submit`, :meth:`cancel` and :meth:`close` on its loop.
    """

    def __init__(
        self,
        driver: Driver,
        *,
        robot: str,
        origin: Origin,
        emit: Callable[[Event], object],
        ontology: onto.Ontology | None = None,
        queue_size: int = 8,
        action_timeout: float = 60.0,
        ready_timeout: float = READY_TIMEOUT,
        time_limit_grace: float = DRIVER_GRACE,
        clock: Clock | None = None,
        parts: PartsHook | None = None,
    ) -> None:
        if not isinstance(driver.limits, Limits):
            raise TypeError("a driver must declare its limits (shared.robot_limits.Limits)")
        if queue_size < 1:
            raise ValueError("queue_size must be at least 1")
        self.driver, self.robot, self.origin, self.emit = driver, robot, origin, emit
        self.queue_size, self.action_timeout = queue_size, action_timeout
        self.ready_timeout, self.time_limit_grace = ready_timeout, time_limit_grace
        self.clock: Clock = clock or LoopClock()
        self.parts = parts
        ontology = ontology or onto.load()
        self._specs = _arg_specs(ontology)
        self._driven = driven(ontology)
        self._keeps_order = frozenset(getattr(driver, "keeps_order", ())) - {VOICE}
        self._queue: list[_Queued] = []
        self._arrivals = itertools.count()
        self._current: _Run | None = None
        self._wake = asyncio.Event()
        self._closed = False
        self._halts: set[asyncio.Task[None]] = set()
        self._accepted = RecentIds()

    # ---- what a bridge calls -----------------------------------------------------------------------
    def capabilities(self) -> Capabilities:
        """The actions this robot performs (with ``Pause``) and what it does instead of others."""
        subs = {name: s.description for name, s in sorted(self.driver.substitutions.items())}
        actions = sorted(set(self.driver.actions) | {"Pause"})
        return Capabilities(origin=self.origin, robot=self.robot, actions=tuple(actions), substitutes=subs)

    def submit(self, script: ActionScript) -> None:
        """Accept ``script``: preempt the running one (higher priority) or queue behind it; refuse a
        second script with an id accepted before (its first copy's events stand)."""
        if not self._accepted.add(script.id):
            self._emit_script(script, "refused", error=DUPLICATE)
            return
        self._emit_script(script, "accepted")
        if self._closed:
            self._emit_script(script, "cancelled", by=SHUTDOWN)
            return
        self._prepare(script)
        run = self._current
        if run is not None and script.priority > run.script.priority:
            self._interrupt(run, "preempted", script.id)
        self._enqueue(script)
        self._wake.set()

    def _prepare(self, script: ActionScript) -> None:
        prepare = getattr(self.driver, "prepare", None)
        if prepare is not None:  # well before anything is due: what the robot may ready in advance
            try:
                prepare(script.actionList)
            except Exception as err:  # a driver's preparation is an optimisation, never the script's end
                log.error("prepare failed", robot=self.robot, error=_describe(err))

    def cancel(self, cancel: Cancel) -> None:
        """Stop the script ``cancel`` names, running or queued; without one, everything (see above)."""
        stopped = self._stop(cancel.script_id, cancel.id)
        if self.parts is not None and cancel.script_id is None:
            self.parts.cancel_all(cancel.id)
        if not stopped and cancel.script_id is None:  # an emergency stop stops the robot even when idle
            task = asyncio.get_running_loop().create_task(self._halt())
            self._halts.add(task)
            task.add_done_callback(self._halts.discard)

    def _stop(self, script_id: str | None, by: str) -> bool:
        """Cancel the queued scripts and the running one that ``script_id`` names (None: all); whether
        a running script was stopped."""
        for queued in [q for q in self._queue if script_id in (None, q.script.id)]:
            self._queue.remove(queued)
            self._emit_script(queued.script, "cancelled", by=by)
        run = self._current
        if run is not None and script_id in (None, run.script.id):
            self._interrupt(run, "cancelled", by)
            return True
        return False

    async def run(self) -> None:
        """Run scripts one after another until :meth:`close`."""
        while not self._closed:
            if not self._queue:
                self._wake.clear()
                await self._wake.wait()
                continue
            await self._perform(self._queue.pop(0))

    async def close(self) -> None:
        """Cancel what runs and what is queued (``by`` "shutdown"), and stop :meth:`run`."""
        self._closed = True
        self._stop(None, SHUTDOWN)
        if self.parts is not None:
            self.parts.cancel_all(SHUTDOWN)
        self._wake.set()
        while self._current is not None or self._halts:
            await asyncio.sleep(0.01)

    # ---- queue and interruption --------------------------------------------------------------------
    def _enqueue(self, script: ActionScript) -> None:
        queued = _Queued(script, next(self._arrivals), contextvars.copy_context())
        self._queue.append(queued)
        self._queue.sort(key=lambda q: (-q.script.priority, q.arrival))
        if len(self._queue) > self.queue_size:
            dropped = self._queue.pop()
            error = f"overloaded: dropped, the queue of {self.queue_size} scripts is full"
            self._emit_script(dropped.script, "failed", error=error)

    def _interrupt(self, run: _Run, status: ScriptStatus, by: str) -> None:
        # A task that already ended is not interrupted: its own outcome stands.
        if run.stop is None and run.task is not None and run.task.cancel():
            run.stop = (status, by)

    async def _perform(self, queued: _Queued) -> None:
        run = _Run(queued.script, queued.context)
        self._current = run
        try:
            self._emit_script(run.script, "started", run=run)
            run.task = asyncio.get_running_loop().create_task(self._execute(run), context=run.context.copy())
            await asyncio.wait([run.task])
            if run.stop is not None:
                await self._halt()  # the robot is silent and still before anyone hears "preempted"
                status, by = run.stop
                self._emit_script(run.script, status, by=by, run=run)
            elif run.task.exception() is not None:
                self._emit_script(run.script, "failed", error=f"internal: {run.task.exception()!r}", run=run)
            elif run.failures:
                self._emit_script(run.script, "failed", error="; ".join(run.failures), run=run)
            else:
                status = "interrupted" if run.interrupted else "finished"
                self._emit_script(run.script, status, run=run)
        finally:
            self._current = None
            if self.parts is not None:
                self.parts.script_ends(run.script)

    async def _halt(self) -> None:
        for stop in (self.driver.stop_speech, self.driver.stop_motion):
            try:
                await stop()
            except Exception as err:  # a robot that cannot stop is worth a loud log, not a dead runner
                log.error("stop failed", robot=self.robot, stop=stop.__name__, error=str(err))

    # ---- one script --------------------------------------------------------------------------------
    async def _execute(self, run: _Run) -> None:
        if self.parts is not None:  # parts still to be freed for this script: its first command there waits
            run.turns.update(self.parts.script_starts(run.script))
        not_ready = await self._not_ready()
        if not_ready:
            run.failures.append(f"not started: {not_ready}")
            return
        try:
            due = self.clock.time()  # when the next action is due, on the script's own clock
            for index, action in enumerate(run.script.actionList):
                pause = self._step(run, index, action)
                if pause is None:
                    continue
                await asyncio.sleep(0)  # the commands due before it go out (and report) first
                report = _Report(self, run, index, action.name)
                report.started()
                due += pause
                await self.clock.sleep(due - self.clock.time())
                report.emit("completed")
            await asyncio.gather(*run.tasks, return_exceptions=True)
        finally:
            for task in run.tasks:
                task.cancel()
            await asyncio.gather(*run.tasks, return_exceptions=True)

    async def _not_ready(self) -> str:
        """Why the robot cannot run a script now (the driver's ``ready``, bounded), or ``""``.

        ``ready`` is awaited in this task, not in one of its own: a robot that is ready costs the
        script's start no turn of the loop (which would shift its clock against the other robots')."""
        ready = getattr(self.driver, "ready", None)
        if ready is None:
            return ""
        task = asyncio.current_task()
        assert task is not None
        expired = False

        async def expire() -> None:
            nonlocal expired
            await self.clock.sleep(self.ready_timeout)
            expired = True
            task.cancel()

        timer = asyncio.ensure_future(expire())
        try:
            await ready()
        except asyncio.CancelledError:
            if not expired:
                raise
            task.uncancel()  # the bound's own cancel; a cancel of the script meanwhile is in run.stop
            return f"{self.robot} was not ready within {self.ready_timeout:g} s"
        except Exception as err:
            return _describe(err)
        finally:
            timer.cancel()
        return ""

    def _step(self, run: _Run, index: int, action: Action) -> float | None:
        """Check ``action`` and send its commands in a task of their own; a valid Pause's seconds, else None."""
        report = _Report(self, run, index, action.name)
        if action.name not in self._specs:
            report.emit("skipped", reason=f"{action.name} is not an ontology action")
            return None
        problem = _problem(action, self._specs[action.name])
        if problem:
            report.failed(f"bad arguments: {problem}")
            return None
        if action.name == "Pause":
            return int(action.args[0]) / 1000
        calls = self._calls(action, report)
        if calls:  # each call takes its turn on its channel now, so the channels keep actionList order
            turns = [self._take_turn(run, call) for call in calls]
            self._spawn(run, self._start(run, report, calls, turns))
        return None

    def _calls(self, action: Action, report: _Report) -> tuple[Action, ...]:
        """The supported actions that realise ``action`` (reporting a substitution or skip), or none."""
        if action.name in self.driver.actions:
            return (action,)
        substitution = self.driver.substitutions.get(action.name)
        if substitution is None:
            report.emit("skipped", reason=f"unsupported: {self.robot} cannot {action.name}")
            return ()
        try:
            calls = tuple(substitution.replace(action))
        except Exception as err:  # a driver's substitution bug fails this action, not the script
            report.failed(f"substitute for {action.name} raised {_describe(err)}")
            return ()
        bad = [c for c in calls if not self._performs(c, action.name)]
        if not calls or bad:
            report.failed(f"bad substitute for {action.name}: {bad or 'none'}")
            return ()
        report.emit("substituted", substitute=calls)
        return calls

    def _performs(self, call: Action, substituted: str) -> bool:
        """Whether the driver performs ``call`` itself, with arguments the ontology allows: one of its
        actions, or the ``substituted`` action itself, done by the robot's own means."""
        own = call.name in self.driver.actions or call.name == substituted
        supported = own and call.name in self._driven
        return supported and not _problem(call, self._specs[call.name])

    def _take_turn(self, run: _Run, call: Action) -> tuple[asyncio.Future[None] | None, asyncio.Future[None]]:
        """Queue ``call`` on its channel: (the turn it waits for, its own turn, to free when the next may go)."""
        channel = self._driven[call.name].channel
        previous = run.turns.get(channel)
        mine: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        run.turns[channel] = mine
        return previous, mine

    async def _start(
        self,
        run: _Run,
        report: _Report,
        calls: Sequence[Action],
        turns: Sequence[tuple[asyncio.Future[None] | None, asyncio.Future[None]]],
    ) -> None:
        """Send ``calls`` in order, each when its channel is free, and watch for their completion."""
        waits: list[asyncio.Task[None]] = []
        handed: set[int] = set()  # turns now freed by the call's completion, not by this function
        try:
            for k, (call, (previous, mine)) in enumerate(zip(calls, turns, strict=True)):
                if previous is not None and not previous.done():
                    await asyncio.wait([previous])  # (not `await previous`: a cancel here must not cancel it)
                try:
                    if self._driven[call.name].channel in self._keeps_order:
                        done = await self._hand_over(call, mine)
                    else:
                        done = await self._send(call)
                except DriverError as err:
                    report.failed(str(err))
                    return
                report.started()
                wait = self._spawn(run, self._bounded(done, call))
                if self._driven[call.name].channel == VOICE:  # free once this speech has been heard
                    wait.add_done_callback(lambda _, turn=mine: _free(turn))
                    handed.add(k)
                else:
                    _free(mine)
                waits.append(wait)
            await self._finish(report, waits)
        finally:
            for k, (_, mine) in enumerate(turns):
                if k not in handed:
                    _free(mine)

    async def _finish(self, report: _Report, waits: Sequence[asyncio.Task[None]]) -> None:
        results = await asyncio.gather(*waits, return_exceptions=True)
        errors = [r for r in results if isinstance(r, BaseException)]
        if errors and not all(isinstance(e, Interrupted) for e in errors):
            report.failed(_describe(next(e for e in errors if not isinstance(e, Interrupted))))
        elif errors:  # the stack's own stops cancel the script first, so this one came from elsewhere
            report.run.interrupted = True
            report.emit("interrupted", reason=_describe(errors[0]))
        else:
            report.emit("completed")

    async def _hand_over(self, call: Action, turn: asyncio.Future[None]) -> Done:
        """Send ``call`` on a channel whose order the driver keeps itself: the channel's next command may
        go as soon as this one is handed to the driver (its task has begun first), not once the robot
        took it."""
        sending = asyncio.ensure_future(self._send(call))
        _free(turn)
        try:
            return await asyncio.shield(sending)
        except asyncio.CancelledError:
            sending.cancel()
            raise

    async def _send(self, call: Action) -> Done:
        """Ask the driver to start ``call``; any driver exception becomes a :class:`DriverError`."""
        method = getattr(self.driver, self._driven[call.name].method)
        try:
            return await method(*call.args)
        except DriverError:
            raise
        except Exception as err:
            raise DriverError(_describe(err)) from err

    def completion_bound(self, call: Action) -> float:
        """Seconds ``call``'s completion is awaited once the robot took it: the driver's ``time_limit``
        plus the grace, else ``action_timeout`` (see the module docstring)."""
        own = getattr(self.driver, "time_limit", None)
        limit = own(call) if own is not None else None
        if limit is None:
            return self.action_timeout
        return max(0.0, float(limit)) + self.time_limit_grace

    async def _bounded(self, done: Done, call: Action) -> None:
        """Await ``done``; if the robot reports nothing within :meth:`completion_bound`, stop the
        action on the robot and fail."""
        bound = self.completion_bound(call)
        waiter = asyncio.ensure_future(done)
        timer = asyncio.ensure_future(self.clock.sleep(bound))
        try:
            finished, _ = await asyncio.wait({waiter, timer}, return_when=asyncio.FIRST_COMPLETED)
            if waiter not in finished:
                waiter.cancel()
                voice = self._driven[call.name].channel == VOICE
                stop = self.driver.stop_speech if voice else self.driver.stop_motion
                try:
                    await stop()
                    stopped = "stopped"
                except Exception as err:
                    stopped = f"stopping it failed: {_describe(err)}"
                raise DriverError(f"{call.name}: no completion reported within {bound:g} s; {stopped}")
            waiter.result()
        finally:
            waiter.cancel()
            timer.cancel()

    def _spawn(self, run: _Run, coro: Awaitable[None]) -> asyncio.Task[None]:
        task = asyncio.ensure_future(coro)
        run.tasks.append(task)
        return task

    # ---- events ------------------------------------------------------------------------------------
    def _emit_script(
        self,
        script: ActionScript,
        status: ScriptStatus,
        *,
        error: str = "",
        by: str = "",
        run: _Run | None = None,
    ) -> None:
        event = ScriptEvent(
            origin=self.origin,
            intent_id=script.intent_id,
            script_id=script.id,
            robot=self.robot,
            status=status,
            error=error,
            by=by,
        )
        if run is not None:  # in the script's context, so the event continues its trace
            run.context.run(self._safe_emit, event)
        else:
            self._safe_emit(event)

    def _emit_action(
        self, run: _Run, index: int, action: str, status: ActionStatus, **detail: object
    ) -> None:
        event = ActionEvent(
            origin=self.origin,
            intent_id=run.script.intent_id,
            script_id=run.script.id,
            robot=self.robot,
            index=index,
            action=action,
            status=status,
            **detail,  # type: ignore[arg-type]
        )
        self._safe_emit(event)

    def _safe_emit(self, event: Event) -> None:
        try:
            self.emit(event)
        except Exception:  # a failing publisher must not stop the robot mid-script
            log.exception("emit failed", robot=self.robot, status=event.status)


def _free(turn: asyncio.Future[None]) -> None:
    if not turn.done():
        turn.set_result(None)


def _describe(err: BaseException) -> str:
    text = str(err)
    if isinstance(err, DriverError) and text:
        return text
    return f"{type(err).__name__}: {text}" if text else type(err).__name__

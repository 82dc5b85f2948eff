"""What every simulated NAOqi service shares: the call record, the clock's time scale, argument checks.

Each qi service object keeps only its NAOqi methods (qi exposes every public method, and methods starting
with one underscore too); the logic lives in plain model classes beside it. A bound method goes through
:func:`serve`, which records the call (for ``SARSimulator.calls()``) and, when the call fails, the error.

qi advertises parameter types but does not enforce them on the Python side, so :func:`text`,
:func:`number`, :func:`flag` and :func:`numbers` check what a caller sent, as NAOqi's C++ would.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final, TypeVar

import qi

from services.nao_bridge.simulator.scheduler import Scheduler

T = TypeVar("T")
MAX_CALLS: Final = 1_000
"""Calls kept for ``SARSimulator.calls()``, the most recent: what a test reads back after a script or a
few. At the soak's pace these fill within its warm-up and then hold about 0.5 MiB (10,000 held 4.8 MiB
and were still filling after the soak's 30 minutes, ``benchmarks/results/soak.md``)."""
MAX_TASKS: Final = 1_000  # posted tasks remembered for wait / isRunning / stop: the most recent
_MAP: Final = "\x00map"  # marks a map among the frozen arguments (no NAOqi argument is this string)


class Recorder:
    """The calls the simulated NAO received, in order: service, method, args, when, and its error.

    ``t`` is seconds since the simulator started, ``at`` the wall-clock time (``time.time()``, so a test
    in another process on the same host can set it beside its own): when the call began to run, which
    for a call that waited for a free worker thread is when one freed, not when it arrived.

    It keeps the last :data:`MAX_CALLS`, so a simulator that serves for hours keeps its memory bounded;
    the arguments are kept as tuples, which the garbage collector stops tracking, so the record does
    not lengthen its full passes (a pause of the whole process) either.
    """

    def __init__(self) -> None:
        self._calls: deque[dict[str, Any]] = deque(maxlen=MAX_CALLS)
        self._lock = threading.Lock()
        self._start = time.monotonic()

    def record(self, service: str, method: str, args: tuple[Any, ...]) -> dict[str, Any]:
        entry = {"service": service, "method": method, "args": _frozen(args), "error": ""}
        entry["t"] = time.monotonic() - self._start
        entry["at"] = time.time()
        with self._lock:
            self._calls.append(entry)
        return entry

    def calls(self) -> list[dict[str, Any]]:
        with self._lock:
            return [c | {"args": _plain(c["args"])} for c in self._calls]

    def clear(self) -> None:
        with self._lock:
            self._calls.clear()


@dataclass
class Sim:
    """The simulated robot's shared parts; ``scale`` multiplies every simulated duration. ``blocking``:
    a method that takes time (``say``, ``angleInterpolation``, ``fadeRGB``, ``goToPosture``) holds its qi
    worker thread until it is done, as NAOqi's do; otherwise it answers with a future and holds none."""

    scale: float = 1.0
    blocking: bool = False
    recorder: Recorder = field(default_factory=Recorder)
    scheduler: Scheduler = field(default_factory=Scheduler)
    lock: threading.RLock = field(default_factory=threading.RLock)

    def later(self, seconds: float, value: object = None) -> qi.Future:
        """A future that gets ``value`` after ``seconds`` of robot time (no qi thread waits meanwhile)."""
        promise = qi.Promise()
        self.scheduler.after(seconds * self.scale, lambda: promise.setValue(value))
        return promise.future()


def serve(sim: Sim, service: str, method: str, args: tuple[Any, ...], run: Callable[[], T]) -> T:
    """Record the call, run it, and record its error (then raised to the caller, as NAOqi does)."""
    entry = sim.recorder.record(service, method, args)
    try:
        result = run()
        if sim.blocking and isinstance(result, qi.Future):
            return result.value()  # this worker thread waits, as a NAOqi method's does
        return result
    except Exception as err:
        entry["error"] = f"{type(err).__name__}: {err}"
        raise


Stop = Callable[[], None]


def finished(value: object = None) -> qi.Future:
    """A future that is already done."""
    promise = qi.Promise()
    promise.setValue(value)
    return promise.future()


class Tasks:
    """The calls a service started with ``pCall`` (NAOqi's ``post``): each task's id, the future of its
    end and how to stop it. A posted call runs on no qi worker thread (its work is scheduled, as every
    simulated duration is), so it never waits for a worker or holds one, however busy the pool."""

    def __init__(self, sim: Sim, service: str) -> None:
        self.sim, self.service = sim, service
        self._tasks: OrderedDict[int, tuple[qi.Future, Stop]] = OrderedDict()
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def start(self, method: str, args: tuple[Any, ...], run: Callable[[], tuple[qi.Future, Stop]]) -> int:
        """Record the call (marked ``posted``), start it, and return its task id at once."""
        entry = self.sim.recorder.record(self.service, method, args)
        entry["posted"] = True
        try:
            future, stop = run()
        except Exception as err:
            entry["error"] = f"{type(err).__name__}: {err}"
            raise
        with self._lock:
            number = next(self._ids)
            self._tasks[number] = (future, stop)
            while len(self._tasks) > MAX_TASKS:
                self._tasks.popitem(last=False)
        return number

    def wait(self, number: int) -> qi.Future:
        """The task's end (an unknown or forgotten task: done already), holding no worker meanwhile."""
        with self._lock:
            task = self._tasks.get(number)
        return finished() if task is None else task[0]

    def running(self, number: int) -> bool:
        with self._lock:
            task = self._tasks.get(number)
        return task is not None and not task[0].isFinished()

    def stop(self, number: int) -> None:
        self.sim.recorder.record(self.service, "stop", (number,))
        with self._lock:
            task = self._tasks.get(number)
        if task is not None and not task[0].isFinished():
            task[1]()


class Posting:
    """NAOqi's calls on every module (ALModule): ``pCall(method, args…)`` starts a method as a task and
    answers its id as soon as it started; ``wait(id)`` is that task's end (a future: no worker waits for
    it), ``wait(id, ms)`` waits at most ``ms`` (0: for ever) holding its worker and answers whether it
    timed out, ``isRunning(id)``, ``stop(id)``. A service says in :meth:`posted` what each method does."""

    def __init__(self, sim: Sim, service: str) -> None:
        self.tasks = Tasks(sim, service)

    @qi.nobind
    def posted(self, method: str, args: tuple[Any, ...]) -> tuple[qi.Future, Stop]:
        raise ValueError(f"pCall: {self.tasks.service} has no timed method {method!r}")

    @qi.bind(qi.Int32, qi.AnyArguments)
    def pCall(self, *call: Any) -> int:
        if not call or not isinstance(call[0], str):
            raise TypeError("pCall takes a method name, then its arguments")
        method, args = call[0], tuple(call[1:])
        return self.tasks.start(method, args, lambda: self.posted(method, args))

    @qi.bind(qi.Void, [qi.Int32])
    def wait(self, number: int) -> qi.Future:
        return self.tasks.wait(number)

    @qi.bind(qi.Bool, [qi.Int32, qi.Int32], methodName="wait")
    def waitFor(self, number: int, milliseconds: int) -> bool:
        future = self.tasks.wait(number)
        if milliseconds <= 0:
            future.wait()
            return False
        future.wait(milliseconds)
        return not future.isFinished()

    @qi.bind(qi.Bool, [qi.Int32])
    def isRunning(self, number: int) -> bool:
        return self.tasks.running(number)

    @qi.bind(qi.Void, [qi.Int32])
    def stop(self, number: int) -> None:
        self.tasks.stop(number)


def text(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{what} must be a string, not {type(value).__name__}")
    return value


def number(value: object, what: str, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise TypeError(f"{what} must be a finite number, not {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{what} {value!r} is outside {low:g}..{high:g}")
    return float(value)


def flag(value: object, what: str) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"{what} must be a bool, not {type(value).__name__}")
    return value


def numbers(value: object, what: str) -> list[float]:
    """A number or a list of numbers, as a list (NAOqi takes either where one joint is meant)."""
    items = value if isinstance(value, list | tuple) else [value]
    return [number(v, what) for v in items]


def _frozen(value: Any) -> Any:
    """``value`` with its lists as tuples and its maps as tuples of pairs (see :class:`Recorder`)."""
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, dict):
        return (_MAP, tuple((str(k), _frozen(v)) for k, v in value.items()))
    return value


def _plain(value: Any) -> Any:
    """What :func:`_frozen` made of a call's arguments, back as lists and dicts."""
    if isinstance(value, tuple):
        if len(value) == 2 and value[0] is _MAP:
            return {k: _plain(v) for k, v in value[1]}
        return [_plain(v) for v in value]
    return value

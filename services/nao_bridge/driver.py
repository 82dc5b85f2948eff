"""NAO as the shared script runner drives it: the :class:`~shared.script_runner.Driver` for NAOqi.

Each action method maps the action (``mapping.py``) and starts its NAOqi call as a task of the robot's
own (``NaoClient.post``: NAOqi's ``pCall``, then ``wait(id)``), so no call of the bridge holds one of the
robot's worker threads while it runs, and a busy robot's pool never delays what follows or a stop. The
method returns (and the runner reports the action ``started``) when the robot started it: a motion or an
LED fade once NAO answered the ``pCall`` with its task's id; speech once NAO also raised
``ALTextToSpeech/TextStarted`` (the text may wait behind other speech), or when it ended if that comes
first. The returned completion is the task's end (``say`` spoken, ``angleInterpolation`` at its last
keyframe, ``fadeRGB`` done). No session: :class:`DriverError` at once, naming the reconnect. A call
NAOqi answers with an error, or that the session loss cuts off, fails the action; nothing is sent twice.

Timeouts, from the action itself: NAO has :data:`START_TIMEOUT` to start it (answer its ``pCall``); a
started action has its own duration (``mapping``'s ``seconds``: the motion's or the fade's time, the
speech's length at the rate the bridge assumes) times :data:`TIME_MARGIN` plus :data:`TIME_SLACK` to end.
Past either, the action fails naming the limit, and it is stopped on the robot: at once if it is running,
or as soon as NAO starts it if it had not yet (a robot that froze and resumes does not then act on it).
The stop of a timed-out action is its channel's: ``stopAll`` for speech, ``killTasksUsingResources``
on the command's joints for a motion, the task's ``stop`` for a fade.

``stop_speech`` is ``ALTextToSpeech.stopAll()``; ``stop_motion`` kills the motion tasks on the head and
arms (``ALMotion.killTasksUsingResources``), leaving walking and balance alone; both go through the
client's stop session. An action cut short by either completes with :class:`Interrupted`, and so does
speech that someone else stopped (NAO raised ``ALTextToSpeech/TextInterrupted`` rather than ``TextDone``
and the bridge had not stopped it). ``TiltHead`` is substituted (``mapping.TILT_DESCRIPTION``).
``Blink`` is two fades of the face LEDs, off and back to the colour of the last ``SetEyes``; a blink
stopped half way (a script preempting it) still lights them again at its time, unless a ``SetEyes``
came since.

:func:`prepare` readies a freshly connected robot: stiff joints (``wakeUp``), BasicAwareness off where
autonomous life exists (it turns the head toward people and would fight every gaze command), and an
optional posture.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from concurrent.futures import Future
from typing import Any, Final, Protocol

from services.nao_bridge import mapping
from services.nao_bridge.client import Calls, NaoCallError, NaoUnavailable, Posted
from services.nao_bridge.joints import CHAINS, LIMITS
from shared import logs
from shared.messages import Action
from shared.robot_limits import Limits
from shared.script_runner import Done, DriverError, Interrupted, Substitution, carried_through, done_now

log = logs.get_logger("nao_bridge.driver")

ACTIONS: Final = frozenset({"SayText", "PointAt", "LookInDirection", "SetEyes", "Blink"})
SUBSTITUTIONS: Final = {"TiltHead": Substitution(mapping.TILT_DESCRIPTION, mapping.tilt_substitute)}
MOVING: Final = [*CHAINS["Head"], *CHAINS["LArm"], *CHAINS["RArm"]]  # what stop_motion stops
PREPARE_TIMEOUT: Final = 30.0
SPEECH_STARTED: Final = "ALTextToSpeech/TextStarted"
SPEECH_DONE: Final = "ALTextToSpeech/TextDone"
SPEECH_INTERRUPTED: Final = "ALTextToSpeech/TextInterrupted"
START_TIMEOUT: Final = 2.0  # s for NAO to answer an action's pCall (to start it)
SPEAK_WAIT: Final = 10.0  # s from the pCall's answer to TextStarted before speech counts as started anyway
TIME_MARGIN: Final = 2.0  # a started action may take this many times its own duration ...
TIME_SLACK: Final = 1.0  # ... plus this many seconds, before it is stopped and failed
STOP_TIMEOUT: Final = 2.0  # s for NAO to answer a stop
END_EVENT_WAIT: Final = 0.5  # s after speech ended for its TextDone / TextInterrupted to arrive


class Robot(Calls, Protocol):
    """What the driver drives: NAO's calls and tasks, its stop session and ALMemory events."""

    def post(self, service: str, method: str, *args: Any) -> Posted: ...

    def stop(self, service: str, method: str, *args: Any) -> Future[Any]: ...

    def next_event(self, name: str) -> Future[Any]: ...


class NaoDriver:
    """Drives the NAO behind ``client`` (a :class:`~services.nao_bridge.client.NaoClient`)."""

    def __init__(self, client: Robot) -> None:
        self.client = client
        self._stops = {"speech": 0, "motion": 0, "leds": 0}  # how often each was stopped
        self._eyes = mapping.EYES["default"]  # the face LEDs' colour, which a blink comes back to
        self._eyes_set = 0  # how many SetEyes so far: a blink does not undo one sent meanwhile

    @property
    def limits(self) -> Limits:
        return LIMITS

    @property
    def actions(self) -> frozenset[str]:
        return ACTIONS

    @property
    def substitutions(self) -> Mapping[str, Substitution]:
        return SUBSTITUTIONS

    def time_limit(self, action: Action) -> float | None:
        """How long a started ``action`` may take before the driver stops and fails it (the runner's
        optional hook): its own duration times :data:`TIME_MARGIN` plus :data:`TIME_SLACK`, and the
        stop's own answer."""
        if action.name == "Blink":
            return sum(_limit(fade) for fade in mapping.blink(self._eyes)) + STOP_TIMEOUT
        command = _command(action)
        return None if command is None else _limit(command) + STOP_TIMEOUT

    # ---- actions -----------------------------------------------------------------------------------
    async def say_text(self, text: str) -> Done:
        commands = mapping.say(text)
        if not commands:
            return done_now()
        (command,) = commands
        # asked before the call that raises them
        spoken, ended, cut = (
            self.client.next_event(e) for e in (SPEECH_STARTED, SPEECH_DONE, SPEECH_INTERRUPTED)
        )
        stops = self._stops["speech"]
        task = self._post(command)
        await self._started(task, command)
        heard, over = asyncio.wrap_future(spoken), asyncio.shield(asyncio.wrap_future(task.done))
        await asyncio.wait([heard, over], timeout=SPEAK_WAIT, return_when=asyncio.FIRST_COMPLETED)
        spoken.cancel()  # (when it did not come: a say that failed, or a lost session)
        return self._speech_end(task, command, stops, ended, cut)

    async def point_at(self, direction: str, arm: str) -> Done:
        return await self._act(_mapped(mapping.point, direction, arm), "motion")

    async def look_in_direction(self, direction: str) -> Done:
        return await self._act(_mapped(mapping.look, direction), "motion")

    async def set_eyes(self, emotion: str) -> Done:
        fade = _mapped(mapping.eyes, emotion)
        self._eyes, self._eyes_set = fade.rgb, self._eyes_set + 1
        return await self._act(fade, "leds")

    async def blink(self) -> Done:
        shut, reopen = mapping.blink(self._eyes)
        closing = await self._act(shut, "leds")
        return carried_through(self._reopen(closing, reopen, self._eyes_set))  # stopped or not

    async def _reopen(self, closing: Done, reopen: mapping.Fade, eyes_set: int) -> None:
        """The blink's second half once the LEDs are off, unless a SetEyes since has lit them."""
        await closing
        if self._eyes_set == eyes_set:
            await (await self._act(reopen, "leds"))

    async def tilt_head(self, side: str, amount: str) -> Done:
        raise DriverError("NAO has no head roll: TiltHead is substituted, never sent")

    # ---- stops -------------------------------------------------------------------------------------
    async def stop_speech(self) -> None:
        self._stops["speech"] += 1
        await self._stop("ALTextToSpeech", "stopAll")

    async def stop_motion(self) -> None:
        self._stops["motion"] += 1
        await self._stop("ALMotion", "killTasksUsingResources", MOVING)

    # ---- inside ------------------------------------------------------------------------------------
    async def _act(self, command: mapping.Move | mapping.Fade, channel: str) -> Done:
        stops = self._stops[channel]
        task = self._post(command)
        await self._started(task, command)
        return self._end(task, command, channel, stops)

    def _post(self, command: mapping.Command) -> Posted:
        call = command.call()
        try:
            return self.client.post(call.service, call.method, *call.args)
        except (NaoUnavailable, NaoCallError) as err:
            raise DriverError(str(err)) from None

    async def _started(self, task: Posted, command: mapping.Command) -> None:
        """Return once NAO started ``task``; past :data:`START_TIMEOUT`, fail, and stop it when it starts."""
        try:
            await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(task.started)), START_TIMEOUT)
        except TimeoutError:
            task.started.add_done_callback(lambda started: self._stop_late(started, task, command))
            raise DriverError(
                f"{task.what}: NAO did not start it within {START_TIMEOUT:g} s; it is stopped if it starts later"
            ) from None
        except NaoCallError as err:
            raise DriverError(str(err)) from None

    async def _end(self, task: Posted, command: mapping.Command, channel: str, stops: int) -> None:
        """The task's end, within its time limit (past it: stopped on the robot, and failed)."""
        limit = _limit(command)
        try:
            await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(task.done)), limit)
        except TimeoutError:
            await self._stop_command(task, command)
            raise DriverError(
                f"{task.what}: no end within {limit:.1f} s (it takes {command.seconds:.1f} s); stopped on NAO"
            ) from None
        except NaoCallError as err:
            raise DriverError(str(err)) from None
        if self._stops[channel] != stops:
            raise Interrupted(f"{task.what}: stopped")

    async def _speech_end(
        self, task: Posted, command: mapping.Say, stops: int, ended: Future[Any], cut: Future[Any]
    ) -> None:
        try:
            await self._end(task, command, "speech", stops)
            # the say returns the same whether spoken to the end or stopped: the events tell which
            waits = [asyncio.wrap_future(ended), asyncio.wrap_future(cut)]
            await asyncio.wait(waits, timeout=END_EVENT_WAIT, return_when=asyncio.FIRST_COMPLETED)
            if cut.done() and not ended.done():
                raise Interrupted(f"{task.what}: stopped on NAO by someone else ({SPEECH_INTERRUPTED})")
        finally:
            for event in (ended, cut):  # the one that did not come is not waited for any longer
                event.cancel()

    async def _stop(self, service: str, method: str, *args: Any) -> None:
        try:
            stopping = asyncio.wrap_future(self.client.stop(service, method, *args))
            await asyncio.wait_for(stopping, STOP_TIMEOUT)
        except (NaoUnavailable, NaoCallError) as err:
            raise DriverError(str(err)) from None
        except TimeoutError:
            raise DriverError(f"{service}.{method}: NAO did not answer within {STOP_TIMEOUT:g} s") from None

    async def _stop_command(self, task: Posted, command: mapping.Command) -> None:
        """Stop one command on the robot (a timed-out one); a stop that fails is logged, not raised."""
        try:
            await self._stop(*_stop_of(task, command))
        except DriverError as err:
            log.error("cannot stop a timed-out action on NAO", call=task.what, error=str(err))

    def _stop_late(self, started: Future[int], task: Posted, command: mapping.Command) -> None:
        """On a qi thread: NAO started a task the driver gave up on; stop it now (no waiting here)."""
        if started.exception() is not None:
            return  # it never ran
        try:
            self.client.stop(*_stop_of(task, command))
        except (NaoUnavailable, NaoCallError) as err:
            log.error("cannot stop a late action on NAO", call=task.what, error=str(err))
        else:
            log.warning("stopped an action NAO started after its start timeout", call=task.what)


def _limit(command: mapping.Command) -> float:
    return command.seconds * TIME_MARGIN + TIME_SLACK


def _command(action: Action) -> mapping.Command | None:
    """The command an action becomes (None: none, or an action the driver does not perform)."""
    try:
        if action.name == "SayText":
            said = mapping.say(str(action.args[0]))
            return said[0] if said else None
        if action.name == "LookInDirection":
            return mapping.look(str(action.args[0]))
        if action.name == "PointAt":
            return mapping.point(str(action.args[0]), str(action.args[1]))
        if action.name == "SetEyes":
            return mapping.eyes(str(action.args[0]))
    except (mapping.MappingError, IndexError):
        return None
    return None


def _stop_of(task: Posted, command: mapping.Command) -> tuple[Any, ...]:
    """The stop call (service, method, args…) for ``command``'s task, whose id ``task.started`` holds."""
    if isinstance(command, mapping.Say):
        return ("ALTextToSpeech", "stopAll")
    if isinstance(command, mapping.Move):
        return ("ALMotion", "killTasksUsingResources", list(command.names))
    return ("ALLeds", "stop", task.started.result())


def prepare(calls: Calls, posture: str | None = None) -> None:
    """Ready a robot just connected (see the module docstring); raises if NAO refuses."""
    calls.call("ALMotion", "wakeUp").result(PREPARE_TIMEOUT)
    if calls.has("ALAutonomousLife"):
        calls.call("ALAutonomousLife", "setAutonomousAbilityEnabled", "BasicAwareness", False).result(
            PREPARE_TIMEOUT
        )
    if posture:
        reached = calls.call("ALRobotPosture", "goToPosture", posture, 0.5).result(PREPARE_TIMEOUT)
        if not reached:
            log.warning("NAO did not reach its posture", posture=posture)


def _mapped(build: Any, *args: str) -> mapping.Command:
    try:
        return build(*args)
    except mapping.MappingError as err:
        raise DriverError(str(err)) from None

"""Reachy Mini as the shared script runner drives it: the :class:`~shared.script_runner.Driver` for its daemon.

Motion. Every motion action becomes one pose (``mapping.py``) sent as a goto; the method returns once
the daemon reports the move started (``move_started``), and its completion is the move's
``move_completed``. Moves asked for while one is being sent go out together, as one goto (the actions
due at one moment start at one moment). The daemon runs one move at a time and silently drops a goto sent while another
runs, so the driver sends its moves one at a time: a move that comes while another still runs takes
over (``POST /api/move/stop`` for the running one, then a goto to the new pose, which carries what the
other was going to do, every move being a whole pose); the actions of the move taken over complete
when the new one does, since their targets are part of its pose. So the head, the body and the
antennas, on the runner's head, arms and eyes parts, may be commanded side by side as on the other
robots.

Speech. ``SayText`` is synthesised on the host (``speech.py``) once per distinct text (in the background
as soon as a script arrives: :meth:`ReachyDriver.prepare`) and played with ``play_sound``: by its path
when the daemon runs on this computer (its URL is loopback; ``play_sound`` takes an absolute path on
the daemon's file system), else uploaded first (``sounds/upload``, which takes the daemon 0.06–2 s); it has started when the daemon took ``play_sound`` and completes
after the sound's length (the daemon reports no end of sound).

``stop_speech`` is ``POST /api/media/stop_sound``; ``stop_motion`` stops every move the daemon runs.
Actions cut short by either complete with :class:`~shared.script_runner.Interrupted`; so does a move
that someone else stopped (the daemon reports ``move_cancelled``: the runner says ``interrupted``).
Speech stopped by someone else cannot be told: the daemon reports nothing about a sound once it plays.

A script starts only once the move-event stream is up (:meth:`ReachyDriver.ready`); each action's
time limit (:meth:`ReachyDriver.time_limit`, which the runner waits plus its grace before it stops the
action on the robot) is its move's duration, or its sound's length (before the sound is made, the
text's length at ``speech.WORDS_PER_MINUTE`` times ``ESTIMATE_SLACK``).

``PointAt``, ``SetEyes`` and ``Blink`` are done by the robot's own means, not by its arms or eyes (it has
neither): they are reported as substitutions (``mapping.POINT_DESCRIPTION``, ``mapping.EYES_DESCRIPTION``,
``mapping.BLINK_DESCRIPTION``) whose substitute is the action itself, performed as the table in
``mapping.py`` says. A blink is an antenna twitch of two moves; one stopped half way (a script
preempting it) still brings the antennas back, unless the robot's motion was stopped (a Cancel) or
something since has set them.
"""

from __future__ import annotations

import asyncio
import tempfile
from collections import OrderedDict
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final
from urllib.parse import urlsplit

from services.reachy_bridge import mapping, speech
from services.reachy_bridge.client import Move, ReachyClient, ReachyError
from services.reachy_bridge.mapping import Pose, Timing
from shared import logs
from shared.messages import Action
from shared.robot_limits import Limits
from shared.script_runner import Done, DriverError, Interrupted, Substitution, carried_through

log = logs.get_logger("reachy_bridge.driver")

LOCAL_HOSTS: Final = frozenset({"127.0.0.1", "localhost", "::1"})
ACTIONS: Final = frozenset({"SayText", "LookInDirection", "TiltHead"})
SUBSTITUTIONS: Final = {
    "PointAt": Substitution(mapping.POINT_DESCRIPTION, mapping.by_own_means),
    "SetEyes": Substitution(mapping.EYES_DESCRIPTION, mapping.by_own_means),
    "Blink": Substitution(mapping.BLINK_DESCRIPTION, mapping.by_own_means),
}
START_TIMEOUT: Final = 5.0  # for the daemon's move_started after it took the goto
READY_TIMEOUT: Final = 3.0  # for the move-event stream before a script starts
ESTIMATE_SLACK: Final = 1.5  # a speech's time limit before its sound is made: the estimate times this
SOUNDS_KEPT: Final = 256  # uploaded sounds remembered (text → the daemon's file), least recent dropped

Sleep = Callable[[float], Awaitable[None]]


@dataclass(eq=False, slots=True)
class _Request:
    """A move asked for: the pose it makes of the last one, its duration, and (once sent) its completion."""

    target: Callable[[Pose], Pose]
    seconds: float
    accepted: asyncio.Future[asyncio.Future[None]]


@dataclass(eq=False, slots=True)
class _Motion:
    """The move the daemon runs for us and the actions waiting for it to complete."""

    move: Move
    waiting: list[asyncio.Future[None]] = field(default_factory=list)


class ReachyDriver:
    """Drives the Reachy Mini behind ``client`` (see the module docstring).

    ``timing``: each move's duration; ``sleep`` waits out a sound's length (a simulation that runs
    faster than real time gives a scaled one)."""

    def __init__(
        self,
        client: ReachyClient,
        timing: Timing | None = None,
        sleep: Sleep = asyncio.sleep,
        *,
        upload: bool | None = None,
        speech_scale: float = 1.0,
    ) -> None:
        self.client, self.timing, self.sleep = client, timing or Timing(), sleep
        self.speech_scale = speech_scale  # what ``sleep`` times a sound's length by (a faster simulation)
        if upload is None:  # a daemon on this computer can play a file by its path: no upload to wait for
            upload = urlsplit(client.url).hostname not in LOCAL_HOSTS
        # The folder goes with the driver (or at exit at the latest): a test run makes hundreds of drivers.
        self._sounds_dir = None if upload else tempfile.TemporaryDirectory(prefix="sar-reachy-sounds-")
        self.sounds_here = None if self._sounds_dir is None else Path(self._sounds_dir.name)
        self.pose = Pose()  # the last pose commanded
        self._lock = asyncio.Lock()  # one move sent at a time
        self._motion: _Motion | None = None
        self._requests: list[_Request] = []  # moves asked for, not sent yet
        self._sender: asyncio.Task[None] | None = None
        self._sounds: OrderedDict[str, asyncio.Future[speech.Speech]] = OrderedDict()  # text → its upload
        self._speaking: asyncio.Future[None] | None = None
        self._arrivals: set[asyncio.Task[None]] = set()

    @property
    def limits(self) -> Limits:
        return self.client.limits

    @property
    def actions(self) -> frozenset[str]:
        return ACTIONS

    @property
    def substitutions(self) -> Mapping[str, Substitution]:
        return SUBSTITUTIONS

    async def ready(self) -> None:
        """Return once the move-event stream is up (reconnecting it now if need be); ReachyError if not
        within ``READY_TIMEOUT``."""
        await self.client.wait_stream(READY_TIMEOUT)

    def time_limit(self, call: Action) -> float | None:
        """How long ``call`` may take once the daemon took it: its move's duration, or its sound's length."""
        if call.name == "SayText":
            text = str(call.args[0])
            sound = self._sounds.get(text)
            if sound is not None and sound.done() and sound.exception() is None:
                return self._scaled_seconds(sound.result().seconds)
            return self._scaled_seconds(speech.estimated_seconds(text) * ESTIMATE_SLACK)
        return {
            "LookInDirection": self.timing.look,
            "TiltHead": self.timing.tilt,
            "PointAt": self.timing.point,
            "SetEyes": self.timing.eyes,
            "Blink": 2 * self.timing.twitch,
        }.get(call.name, 0.0)

    def _scaled_seconds(self, seconds: float) -> float:
        return seconds * self.speech_scale

    # ---- actions -----------------------------------------------------------------------------------
    async def look_in_direction(self, direction: str) -> Done:
        return await self._move(lambda pose: mapping.look(pose, direction), self.timing.look)

    async def tilt_head(self, side: str, amount: str) -> Done:
        return await self._move(lambda pose: mapping.tilt(pose, side, amount), self.timing.tilt)

    async def point_at(self, direction: str, arm: str) -> Done:
        return await self._move(lambda pose: mapping.point(pose, direction, arm), self.timing.point)

    async def set_eyes(self, emotion: str) -> Done:
        return await self._move(lambda pose: mapping.eyes(pose, emotion), self.timing.eyes)

    async def blink(self) -> Done:
        before: list[Pose] = []

        def out(pose: Pose) -> Pose:
            before.append(pose)
            return mapping.twitch(pose)

        twitched = await self._move(out, self.timing.twitch)
        return carried_through(self._twitch_back(twitched, before))  # stopped or not, unless interrupted

    async def _twitch_back(self, twitched: Done, before: list[Pose]) -> None:
        """The twitch's second half, once the antennas are out; not after a stop of the robot's motion
        (a Cancel: a stopped robot stays still)."""
        await twitched
        (start,) = before
        out = mapping.twitch(start)
        await (await self._move(lambda pose: mapping.untwitch(pose, start, out), self.timing.twitch))

    async def say_text(self, text: str) -> Done:
        sound = await self._sound(text)
        if self._speaking is not None:
            _settle(self._speaking, Interrupted("newer speech"))
        stopped: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        stopped.add_done_callback(_retrieve)
        self._speaking = stopped
        await self.client.play_sound(sound.name)
        return self._spoken(sound.seconds, stopped)

    # ---- stops -------------------------------------------------------------------------------------
    async def stop_speech(self) -> None:
        if self._speaking is not None:
            _settle(self._speaking, Interrupted("speech stopped"))
        await self.client.stop_sound()

    async def stop_motion(self) -> None:
        async with self._lock:
            if self._motion is not None:
                waiting, self._motion.waiting = self._motion.waiting, []
                self._motion = None
                for done in waiting:
                    _settle(done, Interrupted("the move was stopped"))
            for uuid in await self.client.running():
                await self.client.stop_move(uuid)

    # ---- inside ------------------------------------------------------------------------------------
    async def _move(self, target: Callable[[Pose], Pose], seconds: float) -> Done:
        """Send the pose ``target`` makes of the last one (with the other moves asked for meanwhile);
        the future of its completion, once the move has started."""
        request = _Request(target, seconds, asyncio.get_running_loop().create_future())
        self._requests.append(request)
        if self._sender is None or self._sender.done():
            self._sender = asyncio.ensure_future(self._send_requests())
        return await asyncio.shield(request.accepted)

    async def _send_requests(self) -> None:
        """Send the moves asked for, one goto at a time: the requests that came while one was being
        sent go out together, as one pose (applied in order) over the longest of their durations."""
        while self._requests:
            for _ in range(3):  # the runner's other commands of this moment come first, to go along
                await asyncio.sleep(0)
            batch, self._requests = self._requests, []
            async with self._lock:
                pose, taken = self.pose, []
                for request in batch:
                    try:
                        pose = request.target(pose)
                    except mapping.MappingError as err:
                        _settle(request.accepted, DriverError(str(err)))
                    else:
                        taken.append(request)
                if not taken:
                    continue
                try:
                    done = await self._send(pose, max(r.seconds for r in taken), len(taken))
                except DriverError as err:
                    for request in taken:
                        _settle(request.accepted, err)
                    continue
                for request, mine in zip(taken, done, strict=True):
                    request.accepted.set_result(mine)

    async def _send(self, pose: Pose, seconds: float, actions: int) -> list[asyncio.Future[None]]:
        """Take over from the running move (if any) with a goto to ``pose``; once it has started, the
        completions of ``actions`` actions (those of the move taken over complete with it too)."""
        carried: list[asyncio.Future[None]] = []
        previous = self._motion
        if previous is not None and not previous.move.done.done():
            carried, previous.waiting = previous.waiting, []  # they complete with the new move
            try:
                await self.client.stop_move(previous.move.uuid)
            except ReachyError as err:
                self._fail(carried, err)
                raise
        try:
            move = await self.client.goto(pose, seconds)
            await asyncio.wait_for(asyncio.shield(move.started), START_TIMEOUT)
        except TimeoutError:
            err = ReachyError(f"POST /api/move/goto: no move_started within {START_TIMEOUT:g} s")
            self._fail(carried, err)
            raise err from None
        except DriverError as err:
            self._fail(carried, err)
            raise
        mine = [asyncio.get_running_loop().create_future() for _ in range(actions)]
        for future in mine:
            future.add_done_callback(_retrieve)
        motion = _Motion(move, [*carried, *mine])
        self._motion = motion
        self.pose = pose
        move.done.add_done_callback(lambda done: self._finished(motion, done))
        return mine

    def _finished(self, motion: _Motion, done: asyncio.Future[None]) -> None:
        if done.exception() is None and self._motion is motion:
            task = asyncio.ensure_future(self._arrive(motion))
            self._arrivals.add(task)
            task.add_done_callback(self._arrivals.discard)
            return
        self._settle_waiting(motion, done.exception())

    async def _arrive(self, motion: _Motion) -> None:
        """The move completed: set its pose exactly, then complete its actions. The daemon's goto plays
        its trajectory at 100 Hz and stops at the last sample *before* the end, which on a busy computer
        is short of the target (2.3° of a 30° turn in 0.12 s, measured); ``set_target`` puts the robot
        on it, and is ignored if a newer move has started meanwhile."""
        try:
            await self.client.set_target(motion.move.sent)
        except DriverError as err:
            log.warning("could not set the final pose", error=str(err))
        self._settle_waiting(motion, None)

    def _settle_waiting(self, motion: _Motion, error: BaseException | None) -> None:
        waiting, motion.waiting = motion.waiting, []
        if self._motion is motion:
            self._motion = None
        for future in waiting:
            _settle(future, error)

    @staticmethod
    def _fail(waiting: list[asyncio.Future[None]], err: BaseException) -> None:
        for future in waiting:
            _settle(future, DriverError(f"the move that took over failed: {err}"))

    async def load(self) -> None:
        """Load the speech synthesiser before the first speech (a failure is logged: speech then fails
        naming why, and the rest works)."""
        try:
            await speech.load()
        except speech.SpeechError as err:
            log.error("no speech", error=str(err))

    def prepare(self, actions: Sequence[Action]) -> None:
        """Synthesise and upload, in the background, the sounds of a script's ``SayText`` actions (the
        runner calls this when the script starts), so each is ready by the time it is due."""
        for action in actions:
            if action.name == "SayText" and action.args and isinstance(action.args[0], str):
                self._sound_of(action.args[0])

    async def _sound(self, text: str) -> speech.Speech:
        """The daemon's sound file for ``text``: synthesised and uploaded the first time."""
        return await asyncio.shield(self._sound_of(text))

    def _sound_of(self, text: str) -> asyncio.Future[speech.Speech]:
        """The sound of ``text``, ready or on its way; a failed one is tried again next time."""
        sound = self._sounds.get(text)
        if sound is not None and not (sound.done() and sound.exception() is not None):
            self._sounds.move_to_end(text)
            return sound
        sound = asyncio.ensure_future(self._make_sound(text))
        sound.add_done_callback(_retrieve)
        self._sounds[text] = sound
        while len(self._sounds) > SOUNDS_KEPT:
            self._sounds.popitem(last=False)
        return sound

    async def _make_sound(self, text: str) -> speech.Speech:
        if self.sounds_here is not None:  # a daemon on this computer plays the file where it is
            sound = await speech.synthesize(text, keep_in=self.sounds_here)
            return replace(sound, name=str(self.sounds_here / sound.name))
        sound = await speech.synthesize(text)
        await self.client.upload_sound(sound.name, sound.wav)
        return sound

    async def _spoken(self, seconds: float, stopped: asyncio.Future[None]) -> None:
        waiting = asyncio.ensure_future(self.sleep(seconds))
        try:
            await asyncio.wait({waiting, stopped}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            waiting.cancel()
        if stopped.done():
            stopped.result()  # raises Interrupted
        _settle(stopped)


def _settle(future: asyncio.Future[None], error: BaseException | None = None) -> None:
    if future.done():
        return
    if error is None:
        future.set_result(None)
    else:
        future.set_exception(error)


def _retrieve(future: asyncio.Future[Any]) -> None:
    if not future.cancelled():
        future.exception()

"""Reachy Mini as the shared script runner drives it: the :class:`~shared.script_runner.Driver` for its daemon.

Motion. Every motion action becomes one pose (``mapping.py``), which the driver moves the robot to over
the move's duration by streaming targets, as the daemon's own moves do inside it (``play_move`` sets a
target at each period), but from here: the first target, one tick (:data:`TICK`) along a minimum-jerk
path from where the robot was being taken, goes as ``POST /api/move/set_target``, and the action has
started when the daemon answers that it took it (one round trip); the targets between go on the
WebSocket ``/api/move/ws/set_target`` every tick; the last, the pose itself, goes on the WebSocket and
then again as ``POST /api/move/set_target``, and the action completes when the daemon answers that it
holds it (the same pose twice, so in whatever order the daemon reads the two, it ends there).

So a move needs no ``POST /api/move/stop`` of the one before and waits for no ``move_started``: the
daemon runs one of its own moves at a time and ignores a goto sent while another runs, so moving with
gotos cost a stop and a goto, two round trips in a row, at every takeover (``docs/robots/reachy.md``,
"Start times"). A move that comes while another is being streamed takes over from where that one has
taken the robot, toward a pose that carries what the other was going to do (every move being a whole
pose); the actions of the move taken over complete when the new one does. Moves asked for while one is
being sent go out together, as one pose (the actions due at one moment start at one moment). So the
head, the body and the antennas, on the runner's head, arms and eyes parts, may be commanded side by
side as on the other robots.

The daemon ignores targets while a move of its own runs (someone else's goto, a wake-up): a first or
last target it ignores fails or interrupts the action, and any ``move_started`` on the daemon's
move-event stream interrupts the move being streamed (the runner says ``interrupted``: someone else
took the robot over). A target the daemon refuses (an error answer on the WebSocket) fails the move
being streamed with the daemon's own ``detail``; nothing is sent again.

Speech. ``SayText`` is synthesised on the host (``speech.py``) once per distinct text (in the background
as soon as a script is accepted: :meth:`ReachyDriver.prepare`) and played with ``play_sound``: by its path
when the daemon runs on this computer (its URL is loopback; ``play_sound`` takes an absolute path on
the daemon's file system), else uploaded first (``sounds/upload``, which takes the daemon 0.06–2 s); it has started when the daemon took ``play_sound`` and completes
after the sound's length (the daemon reports no end of sound).

``stop_speech`` is ``POST /api/media/stop_sound``; ``stop_motion`` stops the move being streamed (the
robot stays where its last target put it) and every move the daemon runs (``POST /api/move/stop``).
Actions cut short by either complete with :class:`~shared.script_runner.Interrupted`.
Speech stopped by someone else cannot be told: the daemon reports nothing about a sound once it plays.

A script starts only once the move-event stream and the target stream are up
(:meth:`ReachyDriver.ready`); each action's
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
from services.reachy_bridge.client import ReachyClient, ReachyError
from services.reachy_bridge.mapping import Pose, Timing
from shared import logs
from shared.messages import Action
from shared.robot_limits import Limits
from shared.script_runner import Done, DriverError, Interrupted, Substitution, carried_through

log = logs.get_logger("reachy_bridge.driver")

LOCAL_HOSTS: Final = frozenset({"127.0.0.1", "localhost", "::1"})
ACTIONS: Final = frozenset({"SayText", "LookInDirection", "TiltHead"})
KEEPS_ORDER: Final = frozenset({"head", "arms", "eyes"})
SUBSTITUTIONS: Final = {
    "PointAt": Substitution(mapping.POINT_DESCRIPTION, mapping.by_own_means),
    "SetEyes": Substitution(mapping.EYES_DESCRIPTION, mapping.by_own_means),
    "Blink": Substitution(mapping.BLINK_DESCRIPTION, mapping.by_own_means),
}
# s between two targets of a streamed move: the daemon's control loop runs at 50 Hz in its mockup
# simulation (daemon/backend/mockup_sim/backend.py, control_frequency), its own moves set one every 10 ms
TICK: Final = 0.02
IGNORED: Final = "the daemon ignored the target: a move of its own runs (someone else's, or a recorded one)"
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
    """The move being streamed: from ``start`` to ``target`` (both clamped) over ``seconds`` from
    ``began`` (loop time), the actions waiting for it to complete, and the task streaming it."""

    start: Pose
    target: Pose
    seconds: float
    began: float
    waiting: list[asyncio.Future[None]] = field(default_factory=list)
    task: asyncio.Task[None] | None = None

    def at(self, now: float) -> Pose:
        """The pose the move has the robot at ``now``: minimum jerk (as the daemon's own ``minjerk``)."""
        if self.seconds <= 0:
            return self.target
        t = min(1.0, max(0.0, (now - self.began) / self.seconds))
        return _between(self.start, self.target, t**3 * (10 - 15 * t + 6 * t**2))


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
        self._sent = Pose()  # the last target sent (clamped), where a move starts from
        self._located = False  # whether _sent is where the robot is (not before we moved it first)
        self._locating = asyncio.Lock()
        self._motion: _Motion | None = None
        self._requests: list[_Request] = []  # moves asked for, not sent yet
        self._batcher: asyncio.Task[None] | None = None  # gathers the moves asked for at one moment
        self._starting: set[asyncio.Task[None]] = set()  # moves waiting for the daemon to take them
        self._sounds: OrderedDict[str, asyncio.Future[speech.Speech]] = OrderedDict()  # text → its upload
        self._speaking: asyncio.Future[None] | None = None
        client.on_target_error = self._target_refused
        client.on_move_started = self._daemon_move_started

    @property
    def limits(self) -> Limits:
        return self.client.limits

    @property
    def actions(self) -> frozenset[str]:
        return ACTIONS

    @property
    def substitutions(self) -> Mapping[str, Substitution]:
        return SUBSTITUTIONS

    @property
    def keeps_order(self) -> frozenset[str]:
        """The motion channels: each move is composed on the pose of the one asked for before, whatever
        the daemon's answers, so the runner need not wait for one to start before it asks the next."""
        return KEEPS_ORDER

    async def ready(self) -> None:
        """Return once the move-event stream is up (reconnecting it now if need be) and the target stream
        is connected; ReachyError if not within ``READY_TIMEOUT``."""
        await self.client.wait_stream(READY_TIMEOUT)
        await self.client.open_target_stream()
        await self._locate()

    async def _locate(self) -> None:
        """Where the robot is, if we do not know (before our first move, after another program's):
        a move starts from there."""
        async with self._locating:  # in turn: the moves that wait for it start in the order asked
            if not self._located:
                self._sent = self.client.clamp(await self.client.state())
                self._located = True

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
        if self._motion is not None:
            self._end(self._motion, Interrupted("the move was stopped"))
        for uuid in await self.client.running():
            await self.client.stop_move(uuid)

    # ---- inside ------------------------------------------------------------------------------------
    async def _move(self, target: Callable[[Pose], Pose], seconds: float) -> Done:
        """Move to the pose ``target`` makes of the last one (with the other moves asked for at the same
        moment); the future of its completion, once the move has started."""
        request = _Request(target, seconds, asyncio.get_running_loop().create_future())
        self._requests.append(request)
        if self._batcher is None or self._batcher.done():
            self._batcher = asyncio.ensure_future(self._start_requests())
        return await asyncio.shield(request.accepted)

    async def _start_requests(self) -> None:
        """Start the moves asked for at one moment as one pose (applied in order) over the longest of
        their durations. The start of one move does not wait for the daemon's answer to another's."""
        for _ in range(3):  # the runner's other commands of this moment come first, to go along
            await asyncio.sleep(0)
        batch, self._requests = self._requests, []
        pose, taken = self.pose, []
        for request in batch:
            try:
                pose = request.target(pose)
            except mapping.MappingError as err:
                _settle(request.accepted, DriverError(str(err)))
            else:
                taken.append(request)
        if not taken:
            return
        self.pose = pose  # what the next moves are composed on, whether or not the daemon takes this one
        task = asyncio.ensure_future(self._start(taken, pose))
        self._starting.add(task)
        task.add_done_callback(self._starting.discard)

    async def _start(self, taken: list[_Request], pose: Pose) -> None:
        try:
            done = await self._send(pose, max(r.seconds for r in taken), len(taken))
        except DriverError as err:
            for request in taken:
                _settle(request.accepted, err)
            return
        for request, mine in zip(taken, done, strict=True):
            _settle_with(request.accepted, mine)

    async def _send(self, pose: Pose, seconds: float, actions: int) -> list[asyncio.Future[None]]:
        """Start a move to ``pose`` from where the robot is being taken (taking over from the move being
        streamed, if any); once the daemon took its first target, the completions of ``actions`` actions
        (those of the move taken over complete with it too, or with the one that takes over from it)."""
        loop = asyncio.get_running_loop()
        if self._motion is None:
            await self._locate()
        now = loop.time()
        previous = self._motion
        start = self._sent if previous is None else previous.at(now)
        motion = _Motion(start, self.client.clamp(pose), seconds, now)
        mine = [loop.create_future() for _ in range(actions)]
        for future in mine:
            future.add_done_callback(_retrieve)
        if previous is not None:
            motion.waiting, previous.waiting = previous.waiting, []  # they complete with the new move
            self._end(previous, None)
        motion.waiting += mine
        self._motion = motion  # taken over from here on, even before the daemon answers
        first = motion.at(now + TICK)
        try:
            if not await self.client.set_target(first):
                raise ReachyError(IGNORED)
        except DriverError as err:
            self._end(motion, DriverError(f"the move that took over failed: {err}"))
            raise
        if self._motion is motion:  # else a later move took over meanwhile, from where this one was
            self._sent = first
            motion.task = asyncio.ensure_future(self._stream(motion))
        return mine

    async def _stream(self, motion: _Motion) -> None:
        """Stream ``motion``'s targets every tick to its end, then set its pose and complete its actions."""
        loop = asyncio.get_running_loop()
        end = motion.began + motion.seconds
        try:
            while (left := end - loop.time()) > 0:
                await asyncio.sleep(min(TICK, left))
                if loop.time() < end:
                    self._sent = motion.at(loop.time())
                    await self.client.stream_target(self._sent)
            self._sent = motion.target
            await self.client.stream_target(motion.target)
            held = await self.client.set_target(motion.target)
        except DriverError as err:
            self._end(motion, DriverError(f"the move failed: {err}"))
            return
        self._end(motion, None if held else Interrupted(IGNORED))

    def _end(self, motion: _Motion, error: BaseException | None) -> None:
        """``motion`` is over: no more of its targets, and its waiting actions complete (with ``error``)."""
        if self._motion is motion:
            self._motion = None
        if motion.task is not None and motion.task is not asyncio.current_task():
            motion.task.cancel()
        waiting, motion.waiting = motion.waiting, []
        for future in waiting:
            _settle(future, error)

    def _target_refused(self, detail: str) -> None:
        if self._motion is not None:
            self._end(self._motion, ReachyError(f"the daemon refused a target: {detail}"))

    def _daemon_move_started(self, uuid: str) -> None:
        self._located = False
        if self._motion is not None:
            self._end(self._motion, Interrupted(f"a move of the daemon's own ({uuid}) took the robot over"))

    async def load(self) -> None:
        """Load the speech synthesiser before the first speech (a failure is logged: speech then fails
        naming why, and the rest works)."""
        try:
            await speech.load()
        except speech.SpeechError as err:
            log.error("no speech", error=str(err))

    def prepare(self, actions: Sequence[Action]) -> None:
        """Synthesise and upload, in the background, the sounds of a script's ``SayText`` actions (the
        runner calls this when it accepts the script), so each is ready by the time it is due."""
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


def _between(a: Pose, b: Pose, s: float) -> Pose:
    """The pose ``s`` (0 … 1) of the way from ``a`` to ``b``, axis by axis."""

    def at(x: float, y: float) -> float:
        return x + (y - x) * s

    return Pose(
        roll=at(a.roll, b.roll),
        pitch=at(a.pitch, b.pitch),
        yaw=at(a.yaw, b.yaw),
        body_yaw=at(a.body_yaw, b.body_yaw),
        antennas=(at(a.antennas[0], b.antennas[0]), at(a.antennas[1], b.antennas[1])),
    )


def _settle_with(future: asyncio.Future[Any], result: Any) -> None:
    if not future.done():
        future.set_result(result)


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

"""Simulated ``ALTextToSpeech``: ``say`` returns when the text has been spoken, and says queue.

How long speech takes: :data:`CHAR_S` a character of the text without its tags (15 characters a second,
about 150 words a minute), divided by ``speed``/100 (``setParameter("speed", 50..400)``), plus each
``\\pau=ms\\`` pause, all times the simulator's scale. That is the simulated Misty's rate too, so speech
queued behind speech starts at the same moment on both simulated robots and ``sar compare`` measures the
bridges rather than two voices' tempos (at 0.065 s a character, a sentence queued behind a typical one
started 83 ms before Misty's). A ``say`` that arrives while the robot speaks waits its turn. ``stopAll``
ends the current speech and empties the queue: every pending ``say`` returns (as on NAO, without an
error). Cancelling a ``say`` future does not stop speech (the reference says so of NAO): only ``stopAll``
does.

Events raised in ALMemory: ``ALTextToSpeech/TextStarted`` (True), ``ALTextToSpeech/TextDone`` (True),
``ALTextToSpeech/TextInterrupted`` (True) and ``ALTextToSpeech/Status`` (``[id, "enqueued"|"started"|
"done"|"interrupted"]``). ``CurrentBookMark`` is not simulated.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from typing import Final

import qi

from services.nao_bridge.simulator.base import Posting, Sim, Stop, number, serve, text
from services.nao_bridge.simulator.memory import Store

NAME = "ALTextToSpeech"
CHAR_S: Final = 1 / 15  # = 1 / services.misty_bridge.simulator.server.CHARS_PER_SECOND
LANGUAGES: Final = ("English", "French", "German", "Japanese")
PARAMETERS: Final = {
    "speed": (50.0, 400.0, 100.0),
    "pitchShift": (1.0, 4.0, 1.0),
    "doubleVoice": (0.0, 4.0, 0.0),
}
_TAG = re.compile(r"\\(\w+)=([^\\]*)\\")


def speech_seconds(say: str, speed: float = 100.0) -> float:
    """How long ``say`` takes to speak at ``speed`` percent, before the simulator's scale."""
    pauses = sum(float(v) for k, v in _TAG.findall(say) if k == "pau" and _is_number(v)) / 1000
    spoken = len(_TAG.sub("", say).strip())
    return spoken * CHAR_S * 100.0 / speed + pauses


@dataclass(slots=True)
class _Utterance:
    id: int
    text: str
    promise: qi.Promise


class Voice:
    """The speech queue and TTS settings; every method takes the simulator's lock."""

    def __init__(self, sim: Sim, memory: Store) -> None:
        self.sim, self.memory = sim, memory
        self.volume, self.language = 1.0, "English"
        self.parameters = {name: default for name, (_, _, default) in PARAMETERS.items()}
        self.speaking: _Utterance | None = None
        self.queue: list[_Utterance] = []
        self._ids = itertools.count(1)

    def say(self, say: str) -> qi.Future:
        return self.task(say)[0]

    def task(self, say: str) -> tuple[qi.Future, Stop]:
        """Queue ``say``: the future of its end, and how to stop it alone (a posted ``say``'s ``stop``)."""
        with self.sim.lock:
            utterance = _Utterance(next(self._ids), say, qi.Promise())
            self.queue.append(utterance)
            self._status(utterance, "enqueued")
            if self.speaking is None:
                self._next()
            return utterance.promise.future(), lambda: self.stop(utterance)

    def stop(self, utterance: _Utterance) -> None:
        """End one utterance: cut short if it is being spoken (the next one starts), dropped if queued."""
        with self.sim.lock:
            speaking = self.speaking is utterance
            if speaking:
                self.speaking = None
            elif utterance in self.queue:
                self.queue.remove(utterance)
            else:
                return
        if speaking:
            self.memory.raise_event(f"{NAME}/TextInterrupted", True)
        self._status(utterance, "interrupted")
        utterance.promise.setValue(None)
        with self.sim.lock:
            if self.speaking is None:
                self._next()

    def stop_all(self) -> None:
        with self.sim.lock:
            stopped = ([self.speaking] if self.speaking else []) + self.queue
            self.speaking, self.queue = None, []
        if stopped:
            self.memory.raise_event(f"{NAME}/TextInterrupted", True)
        for utterance in stopped:
            self._status(utterance, "interrupted")
            utterance.promise.setValue(None)

    def _next(self) -> None:
        """Start the next queued utterance (the lock is held)."""
        if not self.queue:
            self.speaking = None
            return
        utterance = self.speaking = self.queue.pop(0)
        seconds = speech_seconds(utterance.text, self.parameters["speed"])
        self.memory.raise_event(f"{NAME}/TextStarted", True)
        self._status(utterance, "started")
        self.sim.scheduler.after(seconds * self.sim.scale, lambda: self._done(utterance))

    def _done(self, utterance: _Utterance) -> None:
        with self.sim.lock:
            if self.speaking is not utterance:  # stopped before it ended
                return
            self.speaking = None
        self.memory.raise_event(f"{NAME}/TextDone", True)  # before the next text starts, as on NAO
        self._status(utterance, "done")
        utterance.promise.setValue(None)
        with self.sim.lock:
            if self.speaking is None:  # (a say that came meanwhile may have started already)
                self._next()

    def _status(self, utterance: _Utterance, status: str) -> None:
        self.memory.raise_event(f"{NAME}/Status", [utterance.id, status])


@qi.multiThreaded()
class ALTextToSpeech(Posting):
    """The qi service object; see the module docstring. ``pCall("say", text)`` queues the text as a task."""

    def __init__(self, sim: Sim, voice: Voice) -> None:
        super().__init__(sim, NAME)
        self.__sim, self.__voice = sim, voice

    @qi.nobind
    def posted(self, method: str, args: tuple[object, ...]) -> tuple[qi.Future, Stop]:
        if method == "say" and len(args) in (1, 2):
            if len(args) == 2 and text(args[1], "language") not in LANGUAGES:
                raise ValueError(f"language {args[1]!r} is not one of {', '.join(LANGUAGES)}")
            return self.__voice.task(text(args[0], "text"))
        return super().posted(method, args)

    @qi.bind(qi.Void, [qi.String])
    def say(self, say: str) -> qi.Future:
        return serve(self.__sim, NAME, "say", (say,), lambda: self.__voice.say(text(say, "text")))

    @qi.bind(qi.Void, [qi.String, qi.String], methodName="say")
    def sayIn(self, say: str, language: str) -> qi.Future:
        def run() -> qi.Future:
            if text(language, "language") not in LANGUAGES:
                raise ValueError(f"language {language!r} is not one of {', '.join(LANGUAGES)}")
            return self.__voice.say(text(say, "text"))

        return serve(self.__sim, NAME, "say", (say, language), run)

    @qi.bind(qi.Void, [])
    def stopAll(self) -> None:
        serve(self.__sim, NAME, "stopAll", (), self.__voice.stop_all)

    @qi.bind(qi.Void, [qi.Float])
    def setVolume(self, volume: float) -> None:
        def run() -> None:
            self.__voice.volume = number(volume, "volume", 0.0, 1.0)

        serve(self.__sim, NAME, "setVolume", (volume,), run)

    @qi.bind(qi.Float, [])
    def getVolume(self) -> float:
        return serve(self.__sim, NAME, "getVolume", (), lambda: self.__voice.volume)

    @qi.bind(qi.Void, [qi.String, qi.Float])
    def setParameter(self, name: str, value: float) -> None:
        def run() -> None:
            if text(name, "parameter") not in PARAMETERS:
                raise ValueError(f"parameter {name!r} is not one of {', '.join(PARAMETERS)}")
            low, high, _ = PARAMETERS[name]
            self.__voice.parameters[name] = number(value, name, low, high)

        serve(self.__sim, NAME, "setParameter", (name, value), run)

    @qi.bind(qi.Float, [qi.String])
    def getParameter(self, name: str) -> float:
        return serve(
            self.__sim,
            NAME,
            "getParameter",
            (name,),
            lambda: self.__voice.parameters[text(name, "parameter")],
        )

    @qi.bind(qi.Void, [qi.String])
    def setLanguage(self, language: str) -> None:
        def run() -> None:
            if text(language, "language") not in LANGUAGES:
                raise ValueError(f"language {language!r} is not one of {', '.join(LANGUAGES)}")
            self.__voice.language = language

        serve(self.__sim, NAME, "setLanguage", (language,), run)

    @qi.bind(qi.String, [])
    def getLanguage(self) -> str:
        return serve(self.__sim, NAME, "getLanguage", (), lambda: self.__voice.language)

    @qi.bind(qi.List(qi.String), [])
    def getAvailableLanguages(self) -> list[str]:
        return serve(self.__sim, NAME, "getAvailableLanguages", (), lambda: list(LANGUAGES))


def _is_number(value: str) -> bool:
    try:
        float(value)
    except ValueError:
        return False
    return True

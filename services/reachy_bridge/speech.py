"""Speech for Reachy Mini, made on the host: the daemon plays sound files and has no text-to-speech.

:func:`synthesize` runs eSpeak NG's library (``libespeak-ng.so.1``, from Debian's ``espeak-ng``
package; offline) in this process, through ``ctypes``, into a WAV with its length (samples / rate),
which is how the driver knows when the speech ends. In-process it takes 1–14 ms for a sentence,
against 40–90 ms for the ``espeak-ng`` program, whose start-up (loading its voice) is most of it
(measured on the busy two-core machine). The library is not thread-safe: one synthesis at a time, in a
worker thread (the event loop goes on meanwhile).

The file's name is its content's hash, so one text is uploaded once, and two bridges sharing a daemon
never overwrite each other's sounds with different ones.
"""

from __future__ import annotations

import asyncio
import ctypes
import hashlib
import io
import threading
import wave
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from shared.script_runner import DriverError

LIBRARY: Final = "libespeak-ng.so.1"
VOICE: Final = "en"
WORDS_PER_MINUTE: Final = 160
# from espeak-ng's speak_lib.h
_SYNCHRONOUS: Final = 2  # AUDIO_OUTPUT_SYNCHRONOUS: samples go to the callback, nothing is played
_RATE: Final = 1  # espeakRATE
_UTF8: Final = 1  # espeakCHARS_UTF8
_Callback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.c_void_p)


class SpeechError(DriverError):
    """Speech could not be synthesised (no eSpeak NG, or it failed); the text says which."""


@dataclass(frozen=True, slots=True)
class Speech:
    """A synthesised utterance: the WAV's bytes, its length (s), and the file name it goes by."""

    wav: bytes
    seconds: float
    name: str


def estimated_seconds(text: str) -> float:
    """How long ``text`` takes to say at ``WORDS_PER_MINUTE``, before it is synthesised (a bound's
    estimate: eSpeak NG's own length comes with the sound)."""
    return len(clean(text).split()) * 60 / WORDS_PER_MINUTE


def clean(text: str) -> str:
    """``text`` as plain words on one line."""
    return " ".join(text.split())


class _Synthesizer:
    """The library, loaded and set up once (voice, rate), its samples collected by a callback."""

    def __init__(self, voice: str, rate: int) -> None:
        try:
            self.lib = ctypes.CDLL(LIBRARY)
        except OSError as err:
            why = f"SayText: eSpeak NG is not installed ({err}; Debian: apt-get install espeak-ng)"
            raise SpeechError(why) from None
        self.sample_rate = self.lib.espeak_Initialize(_SYNCHRONOUS, 0, None, 0)
        if self.sample_rate <= 0:
            raise SpeechError("SayText: eSpeak NG did not initialise")
        self.lib.espeak_Synth.argtypes = [
            ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int, ctypes.c_uint, ctypes.c_uint,
            ctypes.c_void_p, ctypes.c_void_p,
        ]  # fmt: skip
        self._chunks: list[bytes] = []
        self._callback = _Callback(self._collect)  # kept: the library holds only the pointer
        self.lib.espeak_SetSynthCallback(self._callback)
        if self.lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise SpeechError(f"SayText: eSpeak NG has no voice {voice!r}")
        self.lib.espeak_SetParameter(_RATE, rate, 0)

    def _collect(self, samples: ctypes._Pointer, count: int, _: object) -> int:  # type: ignore[type-arg]
        if samples and count > 0:
            self._chunks.append(ctypes.string_at(samples, count * 2))
        return 0  # go on

    def wav(self, text: str) -> tuple[bytes, float]:
        self._chunks = []
        data = text.encode()
        status = self.lib.espeak_Synth(data, len(data) + 1, 0, 0, 0, _UTF8, None, None)
        self.lib.espeak_Synchronize()
        if status != 0:
            raise SpeechError(f"SayText: eSpeak NG failed (status {status})")
        pcm = b"".join(self._chunks)
        out = io.BytesIO()
        with wave.open(out, "wb") as audio:
            audio.setnchannels(1)
            audio.setsampwidth(2)
            audio.setframerate(self.sample_rate)
            audio.writeframes(pcm)
        return out.getvalue(), len(pcm) / 2 / self.sample_rate


_lock = threading.Lock()
_synthesizer: _Synthesizer | None = None


def _loaded() -> _Synthesizer:
    global _synthesizer
    if _synthesizer is None:
        _synthesizer = _Synthesizer(VOICE, WORDS_PER_MINUTE)
    return _synthesizer


def _speak(text: str) -> tuple[bytes, float]:
    with _lock:
        return _loaded().wav(text)


def _load() -> None:
    with _lock:
        _loaded()


async def load() -> None:
    """Load the library and its voice now (about 30 ms), rather than at the first speech; a
    :class:`SpeechError` if it cannot be."""
    await asyncio.to_thread(_load)


async def synthesize(text: str, *, keep_in: Path | None = None) -> Speech:
    """``text`` spoken by eSpeak NG into a WAV; :class:`SpeechError` if it cannot be. With ``keep_in``,
    the file is also written to that folder under its :attr:`Speech.name` (for a daemon on this
    computer to play by path)."""
    wav, seconds = await asyncio.to_thread(_speak, clean(text) or " ")
    name = f"sar-{hashlib.sha256(wav).hexdigest()[:20]}.wav"
    if keep_in is not None:
        (keep_in / name).write_bytes(wav)
    return Speech(wav, seconds, name)

"""Seeded draws for the ``random`` strategy: which method to try first, which wording to say.

``Draws(seed)`` costs a fraction of a microsecond to make, where seeding ``random.Random`` costs about
9 µs (it fills a 624-word Mersenne Twister state), which is most of a behaviour's planning time. The
sequence is ours, so a seed picks the same plan on every Python version.

The state is a 64-bit linear congruential generator (Knuth's MMIX constants) whose seed is first
scrambled by SplitMix64's finaliser, so that neighbouring seeds start far apart; each draw uses the
state's high 32 bits, its best. That is plenty for shuffling a few alternatives; it is not for
statistics or secrets.
"""

from __future__ import annotations

import os
from typing import Protocol, TypeVar

_MASK = (1 << 64) - 1
_MUL, _INC = 6364136223846793005, 1442695040888963407

T = TypeVar("T")


class Rng(Protocol):
    """What the planner draws from: ``random.Random`` has it too."""

    def shuffle(self, x: list) -> None: ...

    def randrange(self, n: int) -> int: ...


class Draws:
    """A small seeded generator with the two draws the planner makes."""

    __slots__ = ("_state",)

    def __init__(self, seed: int | None = None) -> None:
        """``seed=None``: a fresh seed from the operating system."""
        if seed is None:
            seed = int.from_bytes(os.urandom(8), "little")
        z = (seed + 0x9E3779B97F4A7C15) & _MASK
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        self._state = z ^ (z >> 31)

    def randrange(self, n: int) -> int:
        """A number in ``0 .. n - 1`` (``n`` ≥ 1; the bias for small ``n`` is below 1 in 10⁸)."""
        self._state = s = (self._state * _MUL + _INC) & _MASK
        return ((s >> 32) * n) >> 32

    def shuffle(self, x: list[T]) -> None:
        """Shuffle ``x`` in place (Fisher-Yates)."""
        s = self._state
        for i in range(len(x) - 1, 0, -1):
            s = (s * _MUL + _INC) & _MASK
            j = ((s >> 32) * (i + 1)) >> 32
            x[i], x[j] = x[j], x[i]
        self._state = s

"""Simulated ``ALLeds``: groups of LEDs fading to colours; ``fadeRGB`` returns when the fade is done.

``fadeRGB`` has NAOqi's three overloads, dispatched by signature: ``(group, r, g, b, seconds)`` with
0..1 floats, ``(group, "red"|…, seconds)`` and ``(group, 0x00RRGGBB, seconds)``. A group name is one of
:data:`GROUPS`; ``AllLeds`` sets every group. ``EarLeds`` are blue only: their red and green are dropped.
"""

from __future__ import annotations

from typing import Final

import qi

from services.nao_bridge.simulator.base import Posting, Sim, Stop, number, serve, text

NAME = "ALLeds"
GROUPS: Final = ("FaceLeds", "LeftFaceLeds", "RightFaceLeds", "ChestLeds", "EarLeds", "BrainLeds")
FACE_HALVES: Final = {"FaceLeds": ("LeftFaceLeds", "RightFaceLeds")}
COLOURS: Final = {
    "white": (1.0, 1.0, 1.0),
    "red": (1.0, 0.0, 0.0),
    "green": (0.0, 1.0, 0.0),
    "blue": (0.0, 0.0, 1.0),
    "yellow": (1.0, 1.0, 0.0),
    "magenta": (1.0, 0.0, 1.0),
    "cyan": (0.0, 1.0, 1.0),
}
DEFAULT: Final = COLOURS["white"]


class Lights:
    """The colour each group shows, and the timing of fades."""

    def __init__(self, sim: Sim) -> None:
        self.sim = sim
        self.colours = dict.fromkeys(GROUPS, DEFAULT)

    def fade(self, group: str, rgb: tuple[float, float, float], seconds: float) -> qi.Future:
        groups = self._groups(group)
        seconds = number(seconds, "duration", 0.0)
        with self.sim.lock:  # the target colour is set at once; the future says when it is reached
            for name in groups:
                self.colours[name] = (0.0, 0.0, rgb[2]) if name == "EarLeds" else rgb
        return self.sim.later(seconds)

    def reset(self, group: str) -> None:
        groups = self._groups(group)
        with self.sim.lock:
            for name in groups:
                self.colours[name] = DEFAULT

    def _groups(self, group: str) -> list[str]:
        if text(group, "group") == "AllLeds":
            return list(GROUPS)
        if group not in GROUPS:
            raise ValueError(f"LED group {group!r} is not one of AllLeds, {', '.join(GROUPS)}")
        return [group, *FACE_HALVES.get(group, ())]


def rgb_of(value: int) -> tuple[float, float, float]:
    """``0x00RRGGBB`` as 0..1 floats."""
    number(value, "rgb", 0, 0xFFFFFF)
    return ((value >> 16) / 255.0, ((value >> 8) & 0xFF) / 255.0, (value & 0xFF) / 255.0)


@qi.multiThreaded()
class ALLeds(Posting):
    """The qi service object; see the module docstring. ``pCall("fadeRGB", …)`` starts a fade as a task
    (either overload); ``stop`` changes nothing: the colour is set at once, the fade only takes its time."""

    def __init__(self, sim: Sim, lights: Lights) -> None:
        super().__init__(sim, NAME)
        self.__sim, self.__lights = sim, lights

    @qi.nobind
    def posted(self, method: str, args: tuple[object, ...]) -> tuple[qi.Future, Stop]:
        if method == "fadeRGB" and len(args) == 5:
            group, *rgb, seconds = args
            colour = tuple(
                number(v, name, 0.0, 1.0) for v, name in zip(rgb, ("red", "green", "blue"), strict=True)
            )
            return self.__lights.fade(text(group, "group"), colour, seconds), _unstoppable  # type: ignore[arg-type]
        if method == "fadeRGB" and len(args) == 3:
            group, value, seconds = args
            if isinstance(value, str):
                if value not in COLOURS:
                    raise ValueError(f"colour {value!r} is not one of {', '.join(COLOURS)}")
                return self.__lights.fade(text(group, "group"), COLOURS[value], seconds), _unstoppable
            return self.__lights.fade(text(group, "group"), rgb_of(value), seconds), _unstoppable  # type: ignore[arg-type]
        return super().posted(method, args)

    @qi.bind(qi.Void, [qi.String, qi.Float, qi.Float, qi.Float, qi.Float], methodName="fadeRGB")
    def fadeFloats(self, group: str, red: float, green: float, blue: float, seconds: float) -> qi.Future:
        def run() -> qi.Future:
            rgb = tuple(
                number(v, name, 0.0, 1.0) for v, name in ((red, "red"), (green, "green"), (blue, "blue"))
            )
            return self.__lights.fade(group, rgb, seconds)  # type: ignore[arg-type]

        return serve(self.__sim, NAME, "fadeRGB", (group, red, green, blue, seconds), run)

    @qi.bind(qi.Void, [qi.String, qi.String, qi.Float], methodName="fadeRGB")
    def fadeNamed(self, group: str, colour: str, seconds: float) -> qi.Future:
        def run() -> qi.Future:
            if text(colour, "colour") not in COLOURS:
                raise ValueError(f"colour {colour!r} is not one of {', '.join(COLOURS)}")
            return self.__lights.fade(group, COLOURS[colour], seconds)

        return serve(self.__sim, NAME, "fadeRGB", (group, colour, seconds), run)

    @qi.bind(qi.Void, [qi.String, qi.Int32, qi.Float], methodName="fadeRGB")
    def fadeHex(self, group: str, rgb: int, seconds: float) -> qi.Future:
        return serve(
            self.__sim,
            NAME,
            "fadeRGB",
            (group, rgb, seconds),
            lambda: self.__lights.fade(group, rgb_of(rgb), seconds),
        )

    @qi.bind(qi.Void, [qi.String])
    def reset(self, group: str) -> None:
        serve(self.__sim, NAME, "reset", (group,), lambda: self.__lights.reset(group))

    @qi.bind(qi.List(qi.String), [])
    def listGroups(self) -> list[str]:
        return serve(self.__sim, NAME, "listGroups", (), lambda: ["AllLeds", *GROUPS])


def _unstoppable() -> None:
    """A fade's stop: the simulated LEDs take their colour at once, so there is nothing to cut short."""

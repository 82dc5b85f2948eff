"""The legacy records: the original's methods, actions and calls as it meant them, and term helpers."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeGuard

import msgspec

from services.planner.io.legacy.report import Repair
from services.planner.model import NOWHERE, Pos


class Words(msgspec.Struct, frozen=True):
    """A quoted string of the original (what the robot says, or a piece such as "small blue triangle")."""

    text: str


# A legacy argument: a symbol or ?variable (str), an integer, or quoted words.
Term = str | int | Words


class Call(msgspec.Struct, frozen=True):
    """``(name args…)``: a subtask, a task head or a precondition atom."""

    name: str
    args: tuple[Term, ...] = ()
    pos: Pos = NOWHERE


class LegacyMethod(msgspec.Struct, frozen=True):
    """A method as the original wrote it; its ``params`` are only those it declared."""

    name: str
    params: tuple[str, ...]
    task: Call
    precondition: tuple[Call, ...] = ()
    subtasks: tuple[Call, ...] = ()
    pos: Pos = NOWHERE


class LegacyAction(msgspec.Struct, frozen=True):
    """A declared action: its name and untyped parameters (the dialect gives actions no body)."""

    name: str
    params: tuple[str, ...] = ()
    pos: Pos = NOWHERE


class LegacyModel(msgspec.Struct, frozen=True):
    """What :func:`read_legacy` read: methods in file order, declared actions, syntax repairs."""

    methods: tuple[LegacyMethod, ...] = ()
    actions: tuple[LegacyAction, ...] = ()
    repairs: tuple[Repair, ...] = ()


def is_var(arg: Term) -> TypeGuard[str]:
    """Whether a legacy argument is a ``?variable`` (integers and quoted words never are)."""
    return isinstance(arg, str) and arg.startswith("?")


def variables(args: Iterable[Term]) -> list[str]:
    """The ``?variables`` among ``args``, in order, repeats kept."""
    return [a for a in args if is_var(a)]


def method_vars(m: LegacyMethod) -> list[str]:
    """Every variable a method uses, in order of first use: head, then conditions, then subtasks."""
    calls = (m.task, *m.precondition, *m.subtasks)
    return list(dict.fromkeys(v for c in calls for v in variables(c.args)))


def show(arg: Term) -> str:
    """An argument as the original wrote it, for messages."""
    return f'"{arg.text}"' if isinstance(arg, Words) else str(arg)


def extra_arguments(name: str, want: int, call: Call) -> Repair:
    """The repair for a call to ``name`` given more than its ``want`` arguments (the rest are dropped)."""
    extra = " ".join(show(a) for a in call.args[want:])
    return Repair(
        "extra-arguments",
        f"{name} takes {want} argument(s); extra '{extra}' dropped (the original ignored them)",
        call.pos,
    )

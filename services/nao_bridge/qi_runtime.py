"""qi's process-wide rules, and the one helper that keeps them: qi must hold no Python object of ours
when the interpreter finalises.

qi (libqi-python 3.1.5) lets go of Python objects on its own event-loop threads: a service when it is
unregistered (not when its session closes), a callback when its future is done with it. If that happens
while Python finalises, the thread cannot take the GIL, is ended from under C++ and the process aborts
("terminate called without an active exception", exit 134: about one test run in ten under load, the
gdb backtrace through ``qi::BoundObject::~BoundObject``). A ``qi.Application``, whose ``atexit`` hook
stops qi's threads, is no cure: its destructor joins those threads while holding the GIL they wait for,
and the process hangs. So whoever hands qi a Python object (the client its callbacks, the simulator its
services) keeps a weak reference to it and, on close, waits with :func:`wait_released` until qi has
dropped it. (An object qi never lets go of, such as an ALMemory subscriber served to a client, is safe.)
"""

from __future__ import annotations

import threading
import time
import weakref
from collections.abc import Iterable
from typing import Any, Final

import qi

from shared import logs

log = logs.get_logger("nao_bridge.qi")
RELEASE_TIMEOUT: Final = 2.0
_lock = threading.Lock()
_ready = False


def ensure() -> None:
    """qi's set-up for this process, once: its own log lines (plain text on stderr) only from errors up."""
    global _ready
    with _lock:
        if not _ready:
            qi.logging.setLevel(qi.logging.ERROR)  # it warns that no qi.Application exists: see above
            _ready = True


def wait_released(held: Iterable[weakref.ref[Any]], timeout: float = RELEASE_TIMEOUT) -> bool:
    """Wait until qi has let go of every object ``held`` refers to; whether it did within ``timeout``."""
    refs = list(held)
    deadline = time.monotonic() + timeout
    while any(ref() is not None for ref in refs):
        if time.monotonic() > deadline:
            alive = sorted({type(obj).__name__ for ref in refs if (obj := ref()) is not None})
            log.warning("qi still holds objects after closing", objects=alive)
            return False
        time.sleep(0.005)
    return True

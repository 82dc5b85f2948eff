"""The accounting contract's small pieces: which outcomes and script events are final, how much is
queued, and the bounded memory of recent ids that finds a message sent twice.

The contract itself is written in ``docs/architecture.md`` ("Delivery"): every intent gets exactly one
final :class:`~shared.messages.Outcome`; every script that reaches a bridge gets exactly one final
:class:`~shared.messages.ScriptEvent`; what a full queue sheds is answered with its id; cancels are never
shed.

Across restarts (``docs/architecture.md``, "Restarts"): intents and scripts go out through Zenoh's advanced
publishers, which keep the last :data:`REPLAY_SAMPLES` of each key; a planner or bridge that comes back
asks them for what was sent in the last :data:`REPLAY_WINDOW` seconds, and one that was cut off (stopped,
its session lost) recovers the samples it missed. What it took before it went is in its
:class:`IdJournal`, so a replayed intent or script is not planned or run a second time.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import suppress
from pathlib import Path
from typing import BinaryIO, Final

INTENT_QUEUE: Final = 256
"""Intents that may wait to be planned; one more is answered ``overloaded`` instead. At the rate the
planner plans at 1,000 intents/s (about 900/s, ``benchmarks/results/overload.md``) that is under half a
second of waiting; under a flood of 5,000/s, whose answers take the same cores, planned outcomes came
up to 1.5 s after publishing. An intent planned much later would come too late for the person it was
for."""

IDS_REMEMBERED: Final = 16_384
"""Recent intent ids a planner, and script ids a bridge, remember to refuse a second copy (about 2 MB
each; minutes of traffic at the stack's usual tens of messages a second)."""

IDS_SETTLED: Final = IDS_REMEMBERED * 3 // 2
"""Ids after which a :class:`RecentIds` of ``IDS_REMEMBERED`` holds all the memory it ever will. Full at
``IDS_REMEMBERED``, its set still grows once more: the ids it forgets leave their slots marked in the
table, and the next rebuild makes the table twice as big (its set and order, without the ids' own
strings: 0.6 MiB when full, 2.1 MiB from about 22,000 ids on, then flat: ``tests/test_delivery.py``). ``benchmarks/soak.py`` reads the memory it calls the start after this many
intents."""

FINAL_OUTCOMES: Final = frozenset({"planned", "no-behaviour", "rejected", "overloaded", "undeliverable"})
"""Every Outcome is final: an intent gets one of these, once."""

FINAL_SCRIPT_EVENTS: Final = frozenset(
    {"finished", "failed", "cancelled", "preempted", "interrupted", "refused"}
)
"""The script events after which nothing more is said of a script on that robot."""


REPLAY_WINDOW: Final = 15.0
"""Seconds of intents (to a planner) and scripts (to a bridge) that a service starting again is sent: what
was sent while it was away, if it came back within this. ``sar up`` restarts a killed service within about
3 s (a 0.5 s backoff and its start); a stop longer than Zenoh's lease (10 s) loses the session, which the
service recovers from once it runs again. Older than this, a script would come too late for its moment."""

REPLAY_SAMPLES: Final = 1024
"""Samples an advanced publisher keeps of each key for replay: 15 s of intents at 50 a second, 1,024
scripts for one robot (far more than a robot runs in :data:`REPLAY_WINDOW`)."""

HEARTBEAT: Final = 1.0
"""Seconds between an advanced publisher's heartbeats (its last sequence number), by which a subscriber
finds it missed the last samples sent, and asks for them."""


class RecentIds:
    """The last ``capacity`` ids seen: :meth:`add` says whether an id is new (and remembers it)."""

    def __init__(self, capacity: int = IDS_REMEMBERED) -> None:
        if capacity < 1:
            raise ValueError("capacity must be at least 1")
        self.capacity = capacity
        self._order: deque[str] = deque()
        self._ids: set[str] = set()

    def add(self, id_: str) -> bool:
        """Remember ``id_``; False if it was remembered already (a duplicate), forgetting the oldest
        once over ``capacity``."""
        if id_ in self._ids:
            return False
        self._ids.add(id_)
        self._order.append(id_)
        if len(self._order) > self.capacity:
            self._ids.discard(self._order.popleft())
        return True

    def __contains__(self, id_: object) -> bool:
        return id_ in self._ids

    def __len__(self) -> int:
        return len(self._ids)


class IdJournal:
    """The ids a service took, in a file that outlives the process: the next process of the same service
    (a restart) reads them back, so what is replayed to it is not taken twice.

    :meth:`take` says whether an id is new in this process (a :class:`RecentIds` of ``capacity``) and writes
    it down; :attr:`earlier` holds the ids the earlier processes took. :meth:`mark` writes a later word
    about an id (a bridge's ``final``), read back by :meth:`unfinished`. One write per line, no fsync: a
    killed process loses nothing the kernel was given; a machine that loses power may lose the last lines.
    """

    def __init__(self, path: Path, capacity: int = IDS_REMEMBERED) -> None:
        self.path = path
        self.capacity = capacity
        self._recent = RecentIds(capacity)
        lines = _tail_lines(path, capacity)
        self._last: dict[str, tuple[str, float, str]] = {}  # id -> (its last word, when, its detail)
        for word, when, id_, detail in lines:
            self._last[id_] = (word, when, detail)
        self.earlier: frozenset[str] = frozenset(self._last)
        path.parent.mkdir(parents=True, exist_ok=True)
        if len(lines) >= capacity:  # keep the file to what is read back: rewrite it with the last lines
            tmp = path.with_suffix(".tmp")
            tmp.write_text("".join(_line(*line) for line in lines))
            tmp.replace(path)
        self._fd: int | None = _append(path)
        if path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            os.write(self._fd, b"\n")  # a line cut short by a kill: the next one starts on a line of its own
        self._written = len(lines)
        self._lock = threading.Lock()  # one line at a time, from whichever worker writes it

    def take(self, id_: str, detail: str = "") -> bool:
        """Remember ``id_`` as taken now; False if this process took it already (a duplicate)."""
        if not self._recent.add(id_):
            return False
        self._write("taken", id_, detail)
        return True

    def mark(self, word: str, id_: str) -> None:
        """Write ``word`` about ``id_`` (a bridge's ``final``: nothing more is owed on it; a planner's
        ``overloaded``: answered, but not taken, so it may come again in this process)."""
        self._write(word, id_, "")

    def last_word(self, id_: str) -> str | None:
        """What the earlier processes last wrote about ``id_`` (``taken``, ``answered``, ``final`` ...)."""
        found = self._last.get(id_)
        return None if found is None else found[0]

    def unfinished(self, since: float) -> Iterator[tuple[str, str]]:
        """(id, detail) of each id an earlier process took at or after ``since`` (epoch seconds) and never
        marked: what it was doing when it went."""
        for id_, (word, when, detail) in self._last.items():
            if word == "taken" and when >= since:
                yield id_, detail

    def close(self) -> None:
        with self._lock:
            fd, self._fd = self._fd, None
        if fd is not None:
            with suppress(OSError):
                os.close(fd)

    def _write(self, word: str, id_: str, detail: str) -> None:
        line = _line(word, time.time(), id_, detail).encode()
        with self._lock:
            if self._fd is None:  # a late answer from a worker of a bridge closing down
                return
            # One write straight into the kernel (no buffer to flush): a kill -9 right after loses
            # nothing, and the planner's path to an intent's script is a system call shorter.
            os.write(self._fd, line)
            self._written += 1
            if self._written >= 2 * self.capacity:
                self._compact()

    def _compact(self) -> None:
        """Keep the file to its last ``capacity`` lines, copied from where they start: read whole and
        parsed, the 2 x ``capacity`` lines made a heap peak (6 MB at 16,384) that a service's RSS kept."""
        assert self._fd is not None
        os.close(self._fd)
        tmp = self.path.with_suffix(".tmp")
        with open(self.path, "rb") as old, open(tmp, "wb") as new:
            old.seek(_start_of_last_lines(old, self.capacity))
            shutil.copyfileobj(old, new, _BLOCK)
        tmp.replace(self.path)
        self._fd = _append(self.path)
        self._written = self.capacity


_BLOCK: Final = 64 * 1024  # bytes read or copied at a time when a journal is compacted


def journal_path(namespace: str, service: str, instance: str) -> Path:
    """Where service ``service``'s instance ``instance`` of namespace ``namespace`` keeps its journal: the
    same for every process of it on this machine (``sar up`` restarts one with its instance name), under
    ``$SAR_STATE_DIR`` if set, else the temporary folder."""
    root = os.environ.get("SAR_STATE_DIR") or Path(tempfile.gettempdir()) / f"sar-{os.getuid()}"
    return Path(root) / namespace / f"{service}-{instance}.journal"


def _append(path: Path) -> int:
    """A descriptor writing at the end of ``path`` (created if missing): each write one whole line."""
    return os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)


def _line(word: str, when: float, id_: str, detail: str) -> str:
    return f"{word} {when:.3f} {id_} {detail}\n"


def _start_of_last_lines(file: BinaryIO, count: int) -> int:
    """Where the last ``count`` lines of ``file`` (each ending in a newline) start, read block by block
    from the end."""
    end = file.seek(0, os.SEEK_END)
    seen = 0
    while end > 0:
        start = max(0, end - _BLOCK)
        file.seek(start)
        block = file.read(end - start)
        cut = len(block)
        while (cut := block.rfind(b"\n", 0, cut)) >= 0:
            seen += 1
            if seen > count:  # the newline ending the line before the first one kept
                return start + cut + 1
        end = start
    return 0


def _tail_lines(path: Path, count: int) -> list[tuple[str, float, str, str]]:
    """The last ``count`` well-formed lines of a journal (a half-written last line is left out)."""
    try:
        with open(path, "rb") as file:
            file.seek(_start_of_last_lines(file, 2 * count))  # the last ``count`` good ones are among these
            text = file.read().decode("utf-8", errors="replace")
    except FileNotFoundError:
        return []
    lines = []
    for raw in text.splitlines():
        parts = raw.split(" ", 3)
        if len(parts) != 4:
            continue
        word, when, id_, detail = parts
        try:
            lines.append((word, float(when), id_, detail))
        except ValueError:
            continue
    return lines[-count:]

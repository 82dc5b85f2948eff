"""The robots present on the bus and what each can do: the planner's default addressees.

Kept from liveliness events, never asked per intent: when any service instance arrives (``alive/…``),
one query of ``robot/*/capabilities`` (in a thread of its own, so no bus callback waits) learns which
robots it serves and their :class:`~shared.messages.Capabilities`; when an instance goes, the robots it
served go with it. Arrivals during a query are covered by one more query after it. So an intent reads a
snapshot (:attr:`LiveRobots.names`) and pays nothing for it.

A bridge answers its capabilities before it announces itself (``shared/robot_bridge.py``), so the query
an arrival triggers finds it.
"""

from __future__ import annotations

import threading
from typing import Final

from shared import logs
from shared.bus import Bus, BusError, Presence
from shared.keys import ANY
from shared.messages import Capabilities

QUERY_TIMEOUT: Final = 1.0
GONE_GRACE: Final = 0.5
"""Seconds an instance whose token went stays counted, in case it comes straight back: when the
planner's own session is cut off and joins again, every token goes and returns within milliseconds, and
the intents recovered meanwhile must not find no robot alive."""
CONFIRM_WITHIN: Final = 3.0
"""Seconds a bridge found by the first query has for the watch to report its token; one that never
shows up (it went between the query and the watch) is forgotten then."""
log = logs.get_logger("planner.robots")

Instance = tuple[str, str]  # (service, instance)


class LiveRobots:
    """The robots served by instances alive on ``bus``; :meth:`start` begins watching."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self._lock = threading.Lock()
        self._present: set[Instance] = set()
        self._served: dict[str, tuple[Instance, Capabilities]] = {}
        self._names: tuple[str, ...] = ()
        self._unconfirmed: set[Instance] = set()  # found by the first query, not yet by the watch
        self._wanted = threading.Event()
        self._closed = False
        self._worker = threading.Thread(target=self._refresh_when_wanted, name="live robots", daemon=True)

    @property
    def names(self) -> tuple[str, ...]:
        """The robots alive now, sorted (a snapshot: one attribute read)."""
        return self._names

    def capabilities(self, robot: str) -> Capabilities | None:
        """What ``robot`` said it can do, if it is alive."""
        with self._lock:
            served = self._served.get(robot)
        return served[1] if served else None

    def start(self) -> None:
        """Watch arrivals and departures, after one query answered now: intents replayed to a planner
        that restarts arrive at once, before any arrival is reported, and must find the robots there."""
        self._refresh(settling=True)
        self._worker.start()
        self.bus.watch(self._on_presence)
        timer = threading.Timer(CONFIRM_WITHIN, self._drop_unconfirmed)
        timer.daemon = True
        timer.start()

    def _drop_unconfirmed(self) -> None:
        with self._lock:
            missing, self._unconfirmed = self._unconfirmed, set()
            self._present -= missing
        for instance in missing:
            self._gone(instance)

    def close(self) -> None:
        self._closed = True
        self._wanted.set()

    def _on_presence(self, presence: Presence) -> None:
        instance = (presence.service, presence.instance)
        with self._lock:
            self._unconfirmed.discard(instance)
            if presence.alive:
                self._present.add(instance)
            else:
                self._present.discard(instance)
        if presence.alive:
            self._wanted.set()
        else:
            timer = threading.Timer(GONE_GRACE, self._gone, (instance,))
            timer.daemon = True
            timer.start()

    def _gone(self, instance: Instance) -> None:
        """Forget the robots ``instance`` served, unless it came back within :data:`GONE_GRACE`."""
        with self._lock:
            if instance in self._present:
                return
            gone = [robot for robot, (by, _) in self._served.items() if by == instance]
            for robot in gone:
                del self._served[robot]
            if gone:
                self._publish()
        if gone:
            log.info("robots gone", robots=gone, instance=instance[1])

    def _refresh_when_wanted(self) -> None:
        while True:
            self._wanted.wait()
            if self._closed:
                return
            self._wanted.clear()
            self._refresh()

    def _refresh(self, settling: bool = False) -> None:
        """Ask every bridge what it serves. While ``settling`` (before the watch reports anyone), an
        answer counts as presence: a bridge answers only while it runs, and its token's departure, which
        the watch reports later, takes its robots away as for any other."""
        try:
            replies = self.bus.query(
                self.bus.keys.capabilities(ANY), None, Capabilities, timeout=QUERY_TIMEOUT
            )
        except BusError as err:
            log.warning("cannot ask for robots' capabilities", problem=str(err))
            return
        found = [r for r in replies if isinstance(r, Capabilities)]
        with self._lock:
            before = self._names
            for caps in found:
                by = (caps.origin.service, caps.origin.instance)
                if settling:
                    self._present.add(by)
                    self._unconfirmed.add(by)
                if by in self._present:  # an answer from one that has gone since is not kept
                    self._served[caps.robot] = (by, caps)
            self._publish()
        if self._names != before:
            log.info("robots alive", robots=list(self._names))

    def _publish(self) -> None:
        self._names = tuple(sorted(self._served))

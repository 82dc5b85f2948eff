"""Simulated ``ALMemory``: data keys, and events other services raise (``ALTextToSpeech/TextDone``, …).

As on NAO, ``subscriber(event)`` hands back an object whose ``signal`` fires with each value raised, and a
raised event is also stored as data (``getData(event)`` gives its last value).
"""

from __future__ import annotations

import threading
from typing import Any

import qi

from services.nao_bridge.simulator.base import Sim, serve, text

NAME = "ALMemory"


class Subscriber:
    """What ``ALMemory.subscriber`` returns: ``signal`` fires with each value of the event."""

    def __init__(self) -> None:
        self.signal = qi.Signal("(m)")


class Store:
    """The data and event subscribers, shared by the simulated services."""

    def __init__(self) -> None:
        self._data: dict[str, Any] = {}
        self._subscribers: dict[str, Subscriber] = {}
        self._events: set[str] = set()
        self._lock = threading.Lock()

    def get(self, key: str) -> Any:
        with self._lock:
            if key not in self._data:
                raise KeyError(f"ALMemory::getData: there is no data at {key!r}")
            return self._data[key]

    def put(self, key: str, value: Any) -> None:
        with self._lock:
            self._data[key] = value

    def keys(self, contains: str = "") -> list[str]:
        with self._lock:
            return sorted(k for k in self._data if contains in k)

    def events(self) -> list[str]:
        with self._lock:
            return sorted(self._events | set(self._subscribers))

    def raise_event(self, name: str, value: Any) -> None:
        with self._lock:
            self._data[name] = value
            self._events.add(name)
            subscriber = self._subscribers.get(name)
        if subscriber is not None:  # outside the lock: a subscriber's callback may read memory
            subscriber.signal(value)

    def subscriber(self, name: str) -> Subscriber:
        with self._lock:
            return self._subscribers.setdefault(name, Subscriber())

    def drop_subscribers(self) -> list[Subscriber]:
        """Forget the subscribers (the simulator is closing): the ones qi may still hold."""
        with self._lock:
            dropped, self._subscribers = list(self._subscribers.values()), {}
        return dropped


@qi.multiThreaded()
class ALMemory:
    """The qi service object; see the module docstring."""

    def __init__(self, sim: Sim, store: Store) -> None:
        self.__sim, self.__store = sim, store

    @qi.bind(qi.Dynamic, [qi.String])
    def getData(self, key: str) -> Any:
        return serve(self.__sim, NAME, "getData", (key,), lambda: self.__store.get(text(key, "key")))

    @qi.bind(qi.Void, [qi.String, qi.Dynamic])
    def insertData(self, key: str, value: Any) -> None:
        serve(self.__sim, NAME, "insertData", (key, value), lambda: self.__store.put(text(key, "key"), value))

    @qi.bind(qi.Void, [qi.String, qi.Dynamic])
    def raiseEvent(self, name: str, value: Any) -> None:
        serve(
            self.__sim,
            NAME,
            "raiseEvent",
            (name, value),
            lambda: self.__store.raise_event(text(name, "name"), value),
        )

    @qi.bind(qi.Object, [qi.String])
    def subscriber(self, name: str) -> Subscriber:
        return serve(
            self.__sim, NAME, "subscriber", (name,), lambda: self.__store.subscriber(text(name, "name"))
        )

    @qi.bind(qi.List(qi.String), [qi.String])
    def getDataList(self, contains: str) -> list[str]:
        return serve(
            self.__sim, NAME, "getDataList", (contains,), lambda: self.__store.keys(text(contains, "filter"))
        )

    @qi.bind(qi.List(qi.String), [])
    def getEventList(self) -> list[str]:
        return serve(self.__sim, NAME, "getEventList", (), self.__store.events)

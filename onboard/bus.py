"""The message bus: topic -> latest message, and subscribers.

The bus keeps the latest message of every topic and calls subscribers
synchronously, in the order they subscribed, on the publisher's thread; one lock
serialises publishing, so subscribers (the logger, the API's fan-out) never see
two messages at once. A topic carries one message type (:mod:`onboard.topics`):
anything else is refused. Publishers that would build a message only for
listeners ask :meth:`Bus.wanted` first, so that a lockstep run with nobody
listening pays nothing for messages; a bus made with ``retain=True`` (the
real-time runner's, whose status reads the latest of each topic) wants everything.
"""

from __future__ import annotations

import threading
from collections import defaultdict
from typing import Any, Callable

from onboard.topics import check

Subscriber = Callable[[str, Any], None]


class Bus:
    """Topic -> latest message, plus subscribers per topic and for every topic."""

    def __init__(self, retain: bool = False) -> None:
        self.retain = retain
        self._latest: dict[str, Any] = {}
        self._subs: dict[str, list[Subscriber]] = defaultdict(list)
        self._all: list[Subscriber] = []
        self._lock = threading.RLock()
        self._checked: set[tuple[str, type]] = set()

    def publish(self, topic: str, msg: Any) -> None:
        key = (topic, type(msg))
        if key not in self._checked:
            check(topic, msg)
            self._checked.add(key)
        with self._lock:
            self._latest[topic] = msg
            for cb in self._subs.get(topic, ()):
                cb(topic, msg)
            for cb in self._all:
                cb(topic, msg)

    def subscribe(self, topic: str, callback: Subscriber) -> None:
        with self._lock:
            self._subs[topic] = [*self._subs[topic], callback]

    def subscribe_all(self, callback: Subscriber) -> None:
        with self._lock:
            self._all = [*self._all, callback]

    def unsubscribe(self, callback: Subscriber) -> None:
        """Remove ``callback`` wherever it was subscribed."""
        with self._lock:
            self._all = [cb for cb in self._all if cb is not callback]
            for topic, cbs in list(self._subs.items()):
                self._subs[topic] = [cb for cb in cbs if cb is not callback]

    def topics(self) -> list[str]:
        """Topics that have carried a message."""
        with self._lock:
            return list(self._latest)

    def wanted(self, topic: str) -> bool:
        """Whether publishing on ``topic`` reaches anyone (or is kept: a retaining bus)."""
        return self.retain or bool(self._all) or bool(self._subs.get(topic))

    def latest(self, topic: str, default: Any = None) -> Any:
        return self._latest.get(topic, default)

"""Scheduling and wiring: the message bus (and, in later releases, the real-time runner).

The bus keeps the latest message of every topic and calls subscribers
synchronously, in the order they subscribed. Publishers that would build a
message only for listeners ask :meth:`Bus.wanted` first, so that a lockstep run
with nobody listening pays nothing for messages.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any, Callable

Subscriber = Callable[[str, Any], None]


class Bus:
    """Topic -> latest message, plus subscribers per topic and for every topic."""

    def __init__(self) -> None:
        self._latest: dict[str, Any] = {}
        self._subs: dict[str, list[Subscriber]] = defaultdict(list)
        self._all: list[Subscriber] = []

    def publish(self, topic: str, msg: Any) -> None:
        self._latest[topic] = msg
        for cb in self._subs.get(topic, ()):
            cb(topic, msg)
        for cb in self._all:
            cb(topic, msg)

    def subscribe(self, topic: str, callback: Subscriber) -> None:
        self._subs[topic].append(callback)

    def subscribe_all(self, callback: Subscriber) -> None:
        self._all.append(callback)

    def wanted(self, topic: str) -> bool:
        """Whether publishing on ``topic`` reaches anyone (the latest value alone does not count)."""
        return bool(self._all) or bool(self._subs.get(topic))

    def latest(self, topic: str, default: Any = None) -> Any:
        return self._latest.get(topic, default)

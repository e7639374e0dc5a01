"""Hint messages kept by stamp until the stereo set they belong to is processed.

Hints (``hints/depth``, ``hints/points``) are paired with a stereo set the way the images are
paired with each other: the same stamp, or the nearest within the sync tolerance when the node
pairs approximately. A hint that arrives a little after its images is still found, because the set
waits in the inference mailbox; one that never comes leaves the set unguided.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

__all__ = ['HintBuffer']


class HintBuffer:
    """Thread-safe: the executor adds, the inference worker looks up."""

    def __init__(self, *, capacity: int = 10, tolerance_ns: int = 0):
        self._items: deque[tuple[int, Any]] = deque(maxlen=capacity)
        self._tolerance = int(tolerance_ns)
        self._lock = threading.Lock()
        self.last_arrival: float | None = None      # time.monotonic() of the newest message

    def add(self, stamp_ns: int, message: Any, *, now: float | None = None) -> None:
        with self._lock:
            self._items.append((stamp_ns, message))
            self.last_arrival = time.monotonic() if now is None else now

    def find(self, stamp_ns: int) -> Any | None:
        """The message with the nearest stamp within the tolerance of ``stamp_ns`` (newest on a tie)."""
        with self._lock:
            best: tuple[int, Any] | None = None
            for stamp, message in self._items:
                gap = abs(stamp - stamp_ns)
                if gap <= self._tolerance and (best is None or gap <= best[0]):
                    best = (gap, message)
            return None if best is None else best[1]

    def age(self, now: float | None = None) -> float | None:
        """Seconds since the newest message arrived (None: none yet)."""
        with self._lock:
            if self.last_arrival is None:
                return None
            return (time.monotonic() if now is None else now) - self.last_arrival

"""Hint messages kept by stamp until the stereo set they belong to is processed.

Hints (``hints/depth``, ``hints/points``) are paired with a stereo set by the nearest stamp within
a tolerance (the node's ``hint_max_age_sec``: a LiDAR is rarely triggered with the cameras); the
nearest one beyond it is stale (``nearest`` tells the node how far off it was). A LiDAR's sweep
ends up to half a period from the image stamp, so its cloud often comes after the images: the node
waits for it a bounded time (``wait_for``, ``hint_wait_sec``); one that never comes leaves the set
unguided.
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
        self._arrived = threading.Condition(self._lock)
        self.last_arrival: float | None = None      # time.monotonic() of the newest message

    def add(self, stamp_ns: int, message: Any, *, now: float | None = None) -> None:
        with self._lock:
            self._items.append((stamp_ns, message))
            self.last_arrival = time.monotonic() if now is None else now
            self._arrived.notify_all()

    def newest_stamp(self) -> int | None:
        with self._lock:
            return max((stamp for stamp, _ in self._items), default=None)

    def wait_for(self, stamp_ns: int, timeout: float) -> bool:
        """Wait up to ``timeout`` s for a message within the tolerance of ``stamp_ns``; whether one is there."""
        deadline = time.monotonic() + max(timeout, 0.0)
        with self._lock:
            while True:
                if any(abs(stamp - stamp_ns) <= self._tolerance for stamp, _ in self._items):
                    return True
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._arrived.wait(remaining)

    @property
    def tolerance_ns(self) -> int:
        return self._tolerance

    @tolerance_ns.setter
    def tolerance_ns(self, value: int) -> None:      # a parameter change, from the next lookup on
        self._tolerance = int(value)

    def nearest(self, stamp_ns: int) -> tuple[int, Any] | None:
        """(|stamp difference| in ns, message) of the message nearest ``stamp_ns`` (newest on a tie),
        however far; None when the buffer is empty."""
        with self._lock:
            best: tuple[int, Any] | None = None
            for stamp, message in self._items:
                gap = abs(stamp - stamp_ns)
                if best is None or gap <= best[0]:
                    best = (gap, message)
            return best

    def find(self, stamp_ns: int) -> Any | None:
        """The message with the nearest stamp within the tolerance of ``stamp_ns`` (newest on a tie)."""
        best = self.nearest(stamp_ns)
        return None if best is None or best[0] > self._tolerance else best[1]

    def age(self, now: float | None = None) -> float | None:
        """Seconds since the newest message arrived (None: none yet)."""
        with self._lock:
            if self.last_arrival is None:
                return None
            return (time.monotonic() if now is None else now) - self.last_arrival

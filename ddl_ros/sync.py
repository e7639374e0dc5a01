"""Synchronisation of the four stereo topics (left/right image, left/right CameraInfo), pure Python.

message_filters is not available from pip, and its policies hide what they drop. This one pairs
all four topics by stamp, exactly (default) or approximately (every stamp within ``tolerance`` of
the left image's), keeps at most ``queue_size`` messages per topic, and counts every message it
discards, by reason.
"""
from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass
from typing import Any

__all__ = ['SLOTS', 'StereoSet', 'StereoSynchronizer']

SLOTS = ('left', 'right', 'left_info', 'right_info')


@dataclass(frozen=True)
class StereoSet:
    """One synchronised set; ``stamp`` is the left image's (nanoseconds)."""

    stamp: int
    left: Any
    right: Any
    left_info: Any
    right_info: Any


class StereoSynchronizer:
    """Thread-safe. ``add`` returns a complete StereoSet as soon as one exists, else None.

    Drop reasons (``dropped`` counter): ``queue_overflow`` (oldest evicted from a full queue),
    ``unmatched`` (older than a set that was emitted, so never pairable), ``stale`` (arrived with a
    stamp at or before the last emitted set), ``duplicate_stamp`` (a second message with a stamp
    already queued on that topic; the newer one is kept).

    Time jumps: a stamp more than ``jump_tolerance_sec`` older than the last emitted set (a bag
    replayed again or looped, a restarted camera, a reset sim clock) is not stale but a new
    timeline: the queues are cleared, ``time_jumps`` counts it, and pairing starts afresh. A
    message of the old timeline that arrives after the jump (a looped bag's last right image, late
    behind the next pass's first left one) is dropped as ``before_time_jump``: its stamp lies more
    than the jump tolerance ahead of everything the new timeline has sent, and no later than where
    the old one ended. Queued, it would pair with the new pass's message of the same stamp.
    """

    def __init__(self, *, queue_size: int = 5, approximate: bool = False, tolerance_sec: float = 0.01,
                 jump_tolerance_sec: float = 1.0):
        if queue_size < 1:
            raise ValueError(f'queue_size must be >= 1, got {queue_size}')
        if tolerance_sec < 0:
            raise ValueError(f'sync tolerance must be >= 0, got {tolerance_sec}')
        self.queue_size = queue_size
        self.approximate = approximate
        self.tolerance_ns = int(round(tolerance_sec * 1e9))
        if jump_tolerance_sec <= 0:
            raise ValueError(f'jump tolerance must be > 0, got {jump_tolerance_sec}')
        self.jump_tolerance_ns = int(round(jump_tolerance_sec * 1e9))
        self.time_jumps = 0
        self._queues: dict[str, dict[int, Any]] = {slot: {} for slot in SLOTS}
        self._last_emitted: int | None = None
        # After a jump: (where the old timeline ended, the newest stamp of the new one) until the
        # new timeline catches up with the old.
        self._jumped: tuple[int, int] | None = None
        self._lock = threading.Lock()
        self.dropped: Counter[str] = Counter()
        self.emitted = 0

    def add(self, slot: str, stamp_ns: int, message: Any) -> StereoSet | None:
        if slot not in self._queues:
            raise ValueError(f'unknown slot {slot!r}; expected one of {SLOTS}')
        with self._lock:
            if self._jumped is not None:
                old_end, newest = self._jumped
                if newest + self.jump_tolerance_ns < stamp_ns <= old_end + self.jump_tolerance_ns:
                    self.dropped['before_time_jump'] += 1
                    return None
                newest = max(newest, stamp_ns)
                self._jumped = None if newest >= old_end else (old_end, newest)
            if self._last_emitted is not None and stamp_ns <= self._last_emitted:
                if self._last_emitted - stamp_ns <= self.jump_tolerance_ns:
                    self.dropped['stale'] += 1
                    return None
                self.time_jumps += 1
                self.dropped['time_jump_reset'] += sum(len(queue) for queue in self._queues.values())
                # Where the old timeline ended: its newest stamp, emitted or queued.
                old_end = max([self._last_emitted] + [max(queue) for queue in self._queues.values() if queue])
                for queue in self._queues.values():
                    queue.clear()
                self._last_emitted = None
                self._jumped = (old_end, stamp_ns)
            queue = self._queues[slot]
            if stamp_ns in queue:
                self.dropped['duplicate_stamp'] += 1
            queue[stamp_ns] = message
            while len(queue) > self.queue_size:
                del queue[min(queue)]
                self.dropped['queue_overflow'] += 1
            return self._match()

    def _match(self) -> StereoSet | None:
        best: tuple[int, dict[str, int]] | None = None
        for stamp in sorted(self._queues['left'], reverse=True):   # newest complete set wins
            chosen = {'left': stamp}
            for slot in SLOTS[1:]:
                candidates = self._queues[slot]
                if not self.approximate:
                    if stamp not in candidates:
                        break
                    chosen[slot] = stamp
                    continue
                nearest = min(candidates, key=lambda s: abs(s - stamp), default=None)
                if nearest is None or abs(nearest - stamp) > self.tolerance_ns:
                    break
                chosen[slot] = nearest
            else:
                best = (stamp, chosen)
                break
        if best is None:
            return None
        stamp, chosen = best
        messages = {slot: self._queues[slot].pop(chosen[slot]) for slot in SLOTS}
        for slot in SLOTS:
            # Everything at or before the emitted set can never complete a later set.
            limit = max(stamp, chosen[slot]) if self.approximate else stamp
            old = [s for s in self._queues[slot] if s <= limit]
            for s in old:
                del self._queues[slot][s]
            self.dropped['unmatched'] += len(old)
        self._last_emitted = min(chosen.values())
        self.emitted += 1
        return StereoSet(stamp=stamp, **messages)

    def pending(self) -> dict[str, int]:
        with self._lock:
            return {slot: len(queue) for slot, queue in self._queues.items()}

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

    Time going back on *every* input topic is a restart of time too, however little it goes back
    (a looped bag shorter than the jump tolerance): once each topic's own time has gone back to or
    before the last emitted set and then gone on from there (a second message, later than the
    first, still no later than that set), the queues restart with those messages, which then
    pair. A late message, a late whole set, or a second publisher on one topic is followed by
    messages newer than the last set: those stay ``stale``, as before.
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
        # Each topic's last stamp, and the topics whose own time went back to or before the last
        # emitted set (with that message: kept for the restart should every topic go back).
        self._previous: dict[str, int] = {}
        self._went_back: dict[str, list[tuple[int, Any]]] = {}
        self._lock = threading.Lock()
        self.dropped: Counter[str] = Counter()
        self.emitted = 0
        self.last_stale_gap_ns = 0        # how far the last stale message was behind the last set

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
            previous, self._previous[slot] = self._previous.get(slot), stamp_ns
            restored: list[tuple[str, int, Any]] = []
            if self._last_emitted is not None and stamp_ns <= self._last_emitted:
                if self._last_emitted - stamp_ns <= self.jump_tolerance_ns:
                    held = self._went_back.get(slot)
                    if held and stamp_ns > held[-1][0]:
                        held.append((stamp_ns, message))           # the new timeline goes on
                        del held[:-self.queue_size]
                    elif previous is not None and stamp_ns < previous:
                        self._went_back[slot] = [(stamp_ns, message)]
                    if len(self._went_back) < len(SLOTS) or min(map(len, self._went_back.values())) < 2:
                        self.dropped['stale'] += 1
                        self.last_stale_gap_ns = self._last_emitted - stamp_ns
                        return None
                    # Every topic went back and went on: time restarted (by less than the tolerance).
                    restored = [(other, held_stamp, held_message) for other, messages in self._went_back.items()
                                for held_stamp, held_message in messages if (other, held_stamp) != (slot, stamp_ns)]
                    self.dropped['stale'] -= len(restored)      # not stale after all: they pair now
                self._restart_time(max([stamp_ns] + [held_stamp for _, held_stamp, _ in restored]))
            elif self._last_emitted is not None:
                self._went_back.pop(slot, None)        # this topic goes forward: what went back was late
            for other, held_stamp, held_message in restored:
                self._queues[other][held_stamp] = held_message
            queue = self._queues[slot]
            if stamp_ns in queue:
                self.dropped['duplicate_stamp'] += 1
            queue[stamp_ns] = message
            while len(queue) > self.queue_size:
                del queue[min(queue)]
                self.dropped['queue_overflow'] += 1
            return self._match()

    def _restart_time(self, newest: int) -> None:
        """A new timeline from here (caller holds the lock): the queues and the last set forgotten."""
        assert self._last_emitted is not None
        self.time_jumps += 1
        self.dropped['time_jump_reset'] += sum(len(queue) for queue in self._queues.values())
        # Where the old timeline ended: its newest stamp, emitted or queued.
        old_end = max([self._last_emitted] + [max(queue) for queue in self._queues.values() if queue])
        for queue in self._queues.values():
            queue.clear()
        self._last_emitted = None
        self._went_back.clear()
        self._jumped = (old_end, newest)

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

"""How many CPU threads the estimator runs with, chosen by measurement and checked again when frame
times jump.

A robot's computer runs other processes. With one thread per core, each of torch's parallel
regions waits for its slowest thread, and a thread whose core another process holds (at a higher
priority: a driver, a planner, a build) is the slowest for the whole of its time slice: on a
2-core machine with one core busy at a higher priority, the default ``balanced`` took 2309 ms a
frame against 130 ms idle, and 196 ms with one thread (docs/benchmarks.md, "Under load"). Fewer
threads than cores cost little when idle and nothing of that when loaded.

``ThreadChooser`` (``num_threads: auto``) runs real frames (nothing is spent on trials) with each
candidate count in turn, keeps the fastest median, and measures again when the chosen count's
frames take ``jump`` times what they took when chosen (load arrived), or now and then (load that
went away leaves a slow choice no slower than it was). OpenCV's pool (the hints' SGBM,
the post-processing) is set to the same count: two pools of one thread per core fight for cores
the same way. The compiled loops (``ddl_core.compiled``, numba) are single-threaded: no pool.
"""
from __future__ import annotations

import math
import os
import statistics
from pathlib import Path

__all__ = ['ThreadChooser', 'available_cores', 'candidate_threads']


def _cgroup_quota(root: Path = Path('/sys/fs/cgroup')) -> float | None:
    """The CPU quota of this process's cgroup in cores (cgroup v2 ``cpu.max`` or v1 CFS), None
    without one."""
    try:
        quota, period = (root / 'cpu.max').read_text().split()[:2]
        if quota != 'max':
            return int(quota) / int(period)
        return None
    except (OSError, ValueError):
        pass
    try:
        quota_us = int((root / 'cpu' / 'cpu.cfs_quota_us').read_text())
        period_us = int((root / 'cpu' / 'cpu.cfs_period_us').read_text())
        return quota_us / period_us if quota_us > 0 and period_us > 0 else None
    except (OSError, ValueError):
        return None


def available_cores(*, cgroup_root: Path = Path('/sys/fs/cgroup')) -> int:
    """The cores this process may run on: its affinity mask (``taskset``, a container's cpuset),
    capped by its cgroup's CPU quota (``docker --cpus``), at least 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):      # not Linux
        cores = os.cpu_count() or 1
    quota = _cgroup_quota(cgroup_root)
    if quota is not None:
        cores = min(cores, max(1, math.ceil(quota)))
    return max(1, cores)


def candidate_threads(cores: int) -> tuple[int, ...]:
    """The counts ``auto`` measures: all the cores, halved down to one (16: 16, 8, 4, 2, 1)."""
    if cores < 1:
        raise ValueError(f'cores must be >= 1, got {cores}')
    counts = [cores]
    while counts[-1] > 1:
        counts.append(counts[-1] // 2)
    return tuple(counts)


class ThreadChooser:
    """``next()`` says the thread count of the next frame, ``record()`` its duration.

    A fixed ``threads`` (>= 1) is always that. ``None`` (``auto``) measures: each of
    ``candidates`` runs ``trials`` frames in turn (each count's very first frame is left out: a
    warm-up), and the fastest median is ``chosen``. A count is dropped from a measurement as soon
    as its median is ``jump`` times another's there (the count chosen before stands in with its
    last frames: a check under a load that persists costs one slow frame). Once chosen, it
    measures again when the last ``window`` frames' median exceeds ``jump`` times the chosen's
    median (load arrived), and every ``recheck`` frames (load that went away leaves a slow choice
    no slower than it was); a check that keeps the choice doubles the interval, up to
    ``max_recheck``. ``reset()`` measures again from the next frame (a change of the work per
    frame, e.g. a depth mode)."""

    def __init__(self, threads: int | None = None, *, candidates: tuple[int, ...] | None = None,
                 trials: int = 2, jump: float = 1.5, window: int = 3, recheck: int = 100,
                 max_recheck: int = 1600):
        if threads is not None and threads < 1:
            raise ValueError(f'threads must be >= 1 (or None: auto), got {threads}')
        if trials < 1 or jump <= 1.0 or window < 1 or recheck < 1 or max_recheck < recheck:
            raise ValueError('need trials >= 1, jump > 1, window >= 1, 1 <= recheck <= max_recheck')
        self.fixed = threads
        self.candidates = tuple(candidates) if candidates is not None else candidate_threads(available_cores())
        if not self.candidates or min(self.candidates) < 1:
            raise ValueError(f'candidates must be counts >= 1, got {self.candidates}')
        self.trials, self.jump, self.window = trials, jump, window
        self.base_recheck, self.max_recheck, self.recheck = recheck, max_recheck, recheck
        self.chosen: int | None = threads
        self.chosen_seconds = math.nan
        #: Why the last measurement started ('start', 'frame time x2.3', 'periodic', 'reset').
        self.reason = 'start' if threads is None else ''
        self.measurements = 0
        self.durations: dict[int, list[float]] = {}
        self._dropped: set[int] = set()
        self._warm: set[int] = set()
        self._recent: list[float] = []
        self._since_choice = 0
        self._previous: int | None = None
        if threads is None:
            self._measure('start')

    def _measure(self, reason: str) -> None:
        self._previous = self.chosen
        # The chosen count's recent frames stand in for its trials: only the others run slower.
        reference = statistics.median(self._recent) if self.chosen is not None and self._recent else None
        self.durations = {count: [] for count in self.candidates}
        if reference is not None and self.chosen is not None:
            self.durations[self.chosen] = [reference] * self.trials
        self.chosen = None
        self._dropped = set()
        self._recent = []
        self.reason = reason
        self.measurements += 1

    def reset(self, reason: str = 'reset') -> None:
        """Measure again from the next frame, from scratch (auto only)."""
        if self.fixed is None:
            self.chosen = None
            self._recent = []
            self.recheck = self.base_recheck
            self._measure(reason)

    def next(self) -> int:
        if self.chosen is not None:
            return self.chosen
        # The count with the fewest runs first (all see the same load), the fewest threads first on
        # a tie: under load a thread starved of its core costs a frame many times over, one thread
        # costs an idle machine little; so the first frames, the first depth among them, are cheap.
        left = [count for count in self.candidates if count not in self._dropped]
        return min(left, key=lambda count: (len(self.durations[count]), count))

    def record(self, threads: int, seconds: float) -> None:
        if self.fixed is not None:
            return
        if self.chosen is None:
            self._record_trial(threads, seconds)
            return
        if threads != self.chosen:
            return
        self._since_choice += 1
        self._recent = (self._recent + [seconds])[-self.window:]
        if len(self._recent) == self.window and statistics.median(self._recent) > self.jump * self.chosen_seconds:
            self._measure(f'frame time x{statistics.median(self._recent) / self.chosen_seconds:.1f}')
        elif self._since_choice >= self.recheck:
            self._measure('periodic')

    def _record_trial(self, threads: int, seconds: float) -> None:
        if threads not in self.durations or threads in self._dropped:
            return
        if threads not in self._warm:
            self._warm.add(threads)       # its first frame ever: thread start-up, caches
            # Not timed, but a warm-up ``jump`` times another count's median is out already: thread
            # start-up costs milliseconds, a starved thread the frame over again.
            timed = [statistics.median(runs) for count, runs in self.durations.items()
                     if runs and count not in self._dropped and count != threads]
            if timed and seconds > self.jump * min(timed):
                self._dropped.add(threads)
                self._choose_if_done()
            return
        self.durations[threads].append(seconds)
        # A count whose frames take ``jump`` times another's is out at once: under a load that
        # persists, its trials would each cost that much.
        medians = {count: statistics.median(runs) for count, runs in self.durations.items()
                   if runs and count not in self._dropped}
        for count in sorted(medians, key=medians.__getitem__, reverse=True):
            others = [value for other, value in medians.items() if other != count and other not in self._dropped]
            if others and medians[count] > self.jump * min(others):
                self._dropped.add(count)
        self._choose_if_done()

    def _choose_if_done(self) -> None:
        left = [count for count in self.candidates if count not in self._dropped]
        if all(len(self.durations[count]) >= self.trials for count in left):
            medians = self.medians()
            self.chosen = min(left, key=medians.__getitem__)
            self.chosen_seconds = medians[self.chosen]
            self._since_choice = 0
            self._recent = []
            # A periodic check that kept the choice: the next one later.
            kept = self.reason == 'periodic' and self.chosen == self._previous
            self.recheck = min(self.recheck * 2, self.max_recheck) if kept else self.base_recheck

    def medians(self) -> dict[int, float]:
        """Each count's median frame (s) in the last measurement; NaN without one."""
        return {count: statistics.median(runs) if runs else math.nan for count, runs in self.durations.items()}

    @property
    def in_use(self) -> str:
        """'2' (fixed), 'auto: 2' once chosen, or 'auto (measuring)'."""
        if self.fixed is not None:
            return str(self.fixed)
        return f'auto: {self.chosen}' if self.chosen is not None else 'auto (measuring)'

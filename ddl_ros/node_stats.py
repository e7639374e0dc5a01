"""The arithmetic behind the node's /diagnostics, without ROS: counts, rates, inference latency."""
from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Mapping

__all__ = ['NodeStats']


class NodeStats:
    """Sets in and depth published (totals), their rates since the last report, and latency
    percentiles over the last ``window`` published sets (the whole set's time, and the predict's
    within it: their difference is what the node adds). Thread-safe: the subscription callbacks,
    the inference worker and the diagnostics timer all touch it."""

    def __init__(self, *, now: float, window: int = 200):
        self.sets_in = 0
        self.published = 0
        self._latencies: deque[float] = deque(maxlen=window)
        self._predicts: deque[float] = deque(maxlen=window)
        self._mark = (0, 0, now)              # (sets_in, published, time) at the last report
        self._lock = threading.Lock()

    def count_set_in(self) -> None:
        with self._lock:
            self.sets_in += 1

    def count_published(self, seconds: float, *, predict_seconds: float | None = None) -> None:
        """One depth image out, ``seconds`` after its set was taken up, ``predict_seconds`` of them
        in the estimator's predict."""
        with self._lock:
            self.published += 1
            self._latencies.append(seconds)
            if predict_seconds is not None:
                self._predicts.append(predict_seconds)

    def restart_rates(self, now: float) -> None:
        """Rates count from ``now`` (e.g. on activation after a pause)."""
        with self._lock:
            self._mark = (self.sets_in, self.published, now)

    def report(self, now: float, *, dropped: Mapping[str, int]) -> list[tuple[str, str]]:
        """(key, value) pairs: rates since the last report, latency p50/p95 (ms), totals and
        ``dropped_<reason>`` counts sorted by reason; restarts the rates."""
        with self._lock:
            sets_in, published, since = self._mark
            span = max(now - since, 1e-6)
            rate_in, rate_out = (self.sets_in - sets_in) / span, (self.published - published) / span
            self._mark = (self.sets_in, self.published, now)
            latencies = sorted(self._latencies)
            predicts = sorted(self._predicts)
            totals = (self.sets_in, self.published)
        p50 = latencies[len(latencies) // 2] * 1000 if latencies else math.nan
        p95 = latencies[int(len(latencies) * 0.95)] * 1000 if latencies else math.nan
        predict_p50 = predicts[len(predicts) // 2] * 1000 if predicts else math.nan
        pairs = [('rate_in_hz', f'{rate_in:.2f}'), ('rate_out_hz', f'{rate_out:.2f}'),
                 ('inference_ms_p50', f'{p50:.1f}'), ('inference_ms_p95', f'{p95:.1f}'),
                 ('predict_ms_p50', f'{predict_p50:.1f}'),
                 ('sets_in', str(totals[0])), ('published', str(totals[1]))]
        return pairs + [(f'dropped_{reason}', str(count)) for reason, count in sorted(dropped.items())]

"""A process's resident memory over a run, and whether it grows: shared by the node and recorder benches."""
from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from pathlib import Path

__all__ = ['MIN_SLOPE_SAMPLES', 'MIN_SLOPE_SECONDS', 'rss_mib', 'rss_trend']

#: A slope from fewer samples, or over a shorter span, is noise (two samples 10 s apart once
#: read +11527 MiB/hour): below these only the range is reported.
MIN_SLOPE_SAMPLES = 6
MIN_SLOPE_SECONDS = 50.0


def rss_mib(pid: int) -> float:
    """The resident set size of process ``pid`` now, MiB (Linux /proc); NaN once it has ended."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except FileNotFoundError:
        return float('nan')
    for line in status.splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    return float('nan')


def rss_trend(samples: Sequence[tuple[float, float]], *, warm_up: float = 0.0, label: str = 'RSS') -> str:
    """One line on ``samples`` ((seconds, MiB), in time order) after ``warm_up`` seconds: the range,
    and the least-squares slope in MiB/hour where there are enough samples over a long enough span."""
    samples = [(t, m) for t, m in samples if math.isfinite(m)]
    steady = [(t, m) for t, m in samples if t >= warm_up] or samples
    if not steady:
        return f'{label}: no samples'
    memory = [m for _, m in steady]
    span = steady[-1][0] - steady[0][0]
    text = f'{label} {min(memory):.0f}-{max(memory):.0f} MiB over {span:.0f} s ({len(steady)} samples)'
    if len(steady) < MIN_SLOPE_SAMPLES or span < MIN_SLOPE_SECONDS:
        return f'{text}; no slope (needs >= {MIN_SLOPE_SAMPLES} samples over >= {MIN_SLOPE_SECONDS:g} s)'
    times = [t for t, _ in steady]
    mean_t, mean_m = statistics.fmean(times), statistics.fmean(memory)
    slope = sum((t - mean_t) * (m - mean_m) for t, m in steady) / sum((t - mean_t) ** 2 for t in times)
    return f'{text}; slope {slope * 3600:+.1f} MiB/hour'

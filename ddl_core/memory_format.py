"""Which memory format the network runs in, chosen by measurement on the frames themselves.

oneDNN's convolutions are faster channels-last on some CPUs and in plain NCHW on others: on an
Intel Xeon (2 threads, the guided network at 881x400) channels-last took 407 ms against 460 ms
NCHW, on an AMD Zen NCHW 186 ms against 221 ms (``python -m bench.memory_format``). ``auto``
runs the first frames alternately in both (real frames, so nothing is spent on trials; the two
agree to 3e-4 m), drops each format's first run (warm-up), and keeps the faster median.
"""
from __future__ import annotations

import statistics
from typing import Literal

__all__ = ['FORMATS', 'MEMORY_FORMATS', 'FormatChooser']

Format = Literal['channels_last', 'contiguous']

#: The formats a network can run in.
FORMATS: tuple[Format, Format] = ('channels_last', 'contiguous')
#: What a user may ask for: a format, or ``auto``.
MEMORY_FORMATS = (*FORMATS, 'auto')


class FormatChooser:
    """``next()`` says the format of the next run, ``record()`` its duration; with ``auto``, after
    ``1 + trials`` runs of each format it settles on the faster (``chosen``) and stays."""

    def __init__(self, mode: str = 'channels_last', *, trials: int = 2):
        if mode not in MEMORY_FORMATS:
            raise ValueError(f'memory_format must be one of {MEMORY_FORMATS}, got {mode!r}')
        if trials < 1:
            raise ValueError(f'trials must be >= 1, got {trials}')
        self.trials = trials
        self.chosen: Format | None = next((name for name in FORMATS if name == mode), None)
        self.durations: dict[Format, list[float]] = {name: [] for name in FORMATS}

    def next(self) -> Format:
        if self.chosen is not None:
            return self.chosen
        # Alternate, the one with fewer runs first: both see the same warm machine.
        first, second = FORMATS
        return first if len(self.durations[first]) <= len(self.durations[second]) else second

    def held(self) -> Format:
        """The format to run untimed while something else is measured: the chosen one, else the first."""
        return self.chosen if self.chosen is not None else FORMATS[0]

    def record(self, memory_format: Format, seconds: float) -> None:
        if self.chosen is not None:
            return
        self.durations[memory_format].append(seconds)
        if all(len(runs) > self.trials for runs in self.durations.values()):
            medians = self.medians()
            faster: Format = min(FORMATS, key=medians.__getitem__)
            self.chosen = faster

    def medians(self) -> dict[Format, float]:
        """Each format's median run in seconds, its first run (the warm-up: primitive creation,
        caches) left out; NaN without a timed run."""
        return {name: statistics.median(runs[1:]) if len(runs) > 1 else float('nan')
                for name, runs in self.durations.items()}

    @property
    def in_use(self) -> str:
        """What runs now: a format, or ``auto (measuring)`` until it has settled."""
        return self.chosen if self.chosen is not None else 'auto (measuring)'

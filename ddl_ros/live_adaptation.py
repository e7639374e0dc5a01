"""Live adaptation for the node: a background thread takes a set now and then for one adaptation step.

Inference never waits on it: sets are offered to a one-slot mailbox (a newer one replaces one not
yet taken), the step runs on a trainable copy of the network, and the inference copy is replaced by
the adapted weights after each step (one attribute assignment). The Adapter rolls back to the last
good weights when the loss diverges. Weights are saved every ``save_period_sec`` and on stop,
whenever a step changed them since the last save.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from ddl_core.adaptation import AdaptConfig, Adapter
from ddl_core.checkpoint import save_checkpoint
from ddl_core.geometry import StereoCamera
from ddl_core.model import DDLNet

__all__ = ['LiveAdaptation']

Pair = tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8], StereoCamera]


class LiveAdaptation:
    def __init__(self, model: DDLNet, config: AdaptConfig, *, on_weights: Callable[[DDLNet], None],
                 save_path: str | Path | None = None, save_period_sec: float = 60.0,
                 metadata: dict[str, Any] | None = None, on_error: Callable[[Exception], None] | None = None):
        # Small Adam updates can leave denormal weights, which the CPU computes with orders of
        # magnitude slower; flushing them to zero costs nothing in accuracy (process-wide).
        torch.set_flush_denormal(True)
        self.adapter = Adapter(model, config)
        self.on_weights = on_weights
        self.save_path = Path(save_path) if save_path else None
        self.save_period_sec = save_period_sec
        self._saved_steps = 0
        self.metadata = dict(metadata or {})
        self.on_error = on_error
        self.last_loss = math.nan
        self.saves = 0
        self.errors = 0
        self._pending: Pair | None = None
        self._condition = threading.Condition()
        self._stop = threading.Event()
        self._last_save = time.monotonic()
        self._thread = threading.Thread(target=self._run, name='ddl_adaptation', daemon=True)
        self._thread.start()

    @property
    def steps(self) -> int:
        return self.adapter.steps

    @property
    def rollbacks(self) -> int:
        return self.adapter.rollbacks

    def offer(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera) -> None:
        """Hand a pair to the adaptation thread; never blocks."""
        with self._condition:
            self._pending = (left, right, camera)
            self._condition.notify()

    def _take(self) -> Pair | None:
        with self._condition:
            if self._pending is None:
                self._condition.wait(0.2)
            pair, self._pending = self._pending, None
            return pair

    def _run(self) -> None:
        while not self._stop.is_set():
            pair = self._take()
            if pair is not None:
                try:
                    losses = self.adapter.step(*pair)
                    self.last_loss = losses.total
                    self.on_weights(self.adapter.model)     # adapted, or rolled back to good weights
                except Exception as error:
                    self.errors += 1
                    if self.on_error is not None:
                        self.on_error(error)
            if self.save_path is not None and time.monotonic() - self._last_save >= self.save_period_sec:
                self.save()

    def save(self) -> Path | None:
        """Write the weights, unless nothing was adapted since the last write (None then)."""
        if self.save_path is None or self.adapter.steps == self._saved_steps:
            return None
        self._last_save = time.monotonic()
        self._saved_steps = self.adapter.steps
        self.saves += 1
        return save_checkpoint(self.save_path, self.adapter.model, metadata={
            **self.metadata, 'adaptation_steps': self.adapter.steps, 'rollbacks': self.adapter.rollbacks,
            'adaptation': self.adapter.config.to_dict()})

    def stop(self) -> None:
        """Finish the step in flight, then save (when a path is set)."""
        self._stop.set()
        self._thread.join(timeout=30.0)
        self.save()

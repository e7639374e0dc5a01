"""Live adaptation for the node: a background thread takes a set now and then for one adaptation step.

Inference never waits on it: sets are offered to a one-slot mailbox (a newer one replaces one not
yet taken), the step runs on a trainable copy of the network. One tile in eight of every pair's
proxy labels is never trained on (``ddl_core.adaptation.holdout``): every
``validate_every`` steps the trainable weights and the weights inference runs are scored on the
held-out labels of the last few pairs, and inference takes the new weights only if they score
better (one attribute assignment); otherwise it keeps its weights, and that is counted and said.
The Adapter rolls back to the last good weights when the loss diverges. The weights inference runs
are saved every ``save_period_sec`` and on stop, whenever they changed since the last save.
"""
from __future__ import annotations

import copy
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from ddl_core.adaptation import AdaptConfig, Adapter, sgbm_proxy
from ddl_core.adaptation.holdout import HeldOutPair, held_out_pair, held_out_proxy_error, held_out_tiles, split_proxy
from ddl_core.checkpoint import save_checkpoint
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import sgbm_hints
from ddl_core.model import DDLNet

__all__ = ['LiveAdaptation']

Pair = tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8], StereoCamera]


class LiveAdaptation:
    def __init__(self, model: DDLNet, config: AdaptConfig, *, on_weights: Callable[[DDLNet], None],
                 save_path: str | Path | None = None, save_period_sec: float = 60.0,
                 metadata: dict[str, Any] | None = None, on_error: Callable[[Exception], None] | None = None,
                 validate_every: int = 20, pool_size: int = 2,
                 on_verdict: Callable[[bool, float, float], None] | None = None):
        if validate_every < 1 or pool_size < 1:
            raise ValueError(f'validate_every and pool_size must be >= 1, got {validate_every}, {pool_size}')
        # Small Adam updates can leave denormal weights, which the CPU computes with orders of
        # magnitude slower; flushing them to zero costs nothing in accuracy (process-wide).
        torch.set_flush_denormal(True)
        self.adapter = Adapter(model, config)
        #: The weights inference runs (changed only by a validated improvement).
        self.published = copy.deepcopy(model).eval()
        self.on_weights = on_weights
        self.on_verdict = on_verdict
        self.save_path = Path(save_path) if save_path else None
        self.save_period_sec = save_period_sec
        self.validate_every = validate_every
        self._pool: deque[HeldOutPair] = deque(maxlen=pool_size)
        self._validated_at = 0
        self._saved_kept = 0
        self.metadata = dict(metadata or {})
        self.on_error = on_error
        self.last_loss = math.nan
        self.held_out_error = math.nan       # the published weights' error on the held-out labels (m)
        self.kept = 0                        # validations that gave inference new weights
        self.rejected = 0                    # validations that did not: inference kept its weights
        self.saves = 0
        self.errors = 0
        self.last_error: str | None = None
        self.last_error_at = -math.inf       # time.monotonic() of the last failed step
        self._lock = threading.Lock()        # one step, validation or save at a time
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

    def step(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera) -> None:
        """One adaptation step on a pair (its held-out tiles kept out), then a validation when due."""
        with self._lock:
            self._step(left, right, camera)

    def _step(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera) -> None:
        config = self.adapter.config
        proxy = sgbm_proxy(left, right, camera, min_depth=config.min_depth, max_depth=config.max_depth)
        training, scoring = split_proxy(proxy, held_out_tiles(camera.height, camera.width))
        # Made once for the step and every validation that scores this pair.
        hints = sgbm_hints(left, right, camera, min_depth=config.min_depth, max_depth=config.max_depth) \
            if self.adapter.model.guided else None
        self._pool.append(held_out_pair(left, right, camera, scoring, hints=hints))
        losses = self.adapter.step(left, right, camera, training, hints)
        self.last_loss = losses.total
        if self.adapter.steps - self._validated_at >= self.validate_every:
            self._validate()

    def validate(self) -> bool:
        """Score the trainable and the published weights on the held-out labels of the last pairs;
        hand the trainable ones to inference if they score better. True when they did."""
        with self._lock:
            return self._validate()

    def _validate(self) -> bool:
        self._validated_at = self.adapter.steps
        pairs, config = list(self._pool), self.adapter.config
        candidate = held_out_proxy_error(self.adapter.model, pairs, config)
        current = held_out_proxy_error(self.published, pairs, config)
        better = bool(np.isfinite(candidate) and (not np.isfinite(current) or candidate < current))
        if better:
            self.published.load_state_dict(self.adapter.model.state_dict())
            self.kept += 1
            self.on_weights(self.published)
        else:
            self.rejected += 1
        self.held_out_error = candidate if better else current
        if self.on_verdict is not None:
            self.on_verdict(better, current, candidate)
        return better

    def _run(self) -> None:
        while not self._stop.is_set():
            pair = self._take()
            if pair is not None:
                try:
                    self.step(*pair)
                except Exception as error:
                    self.last_error = f'{type(error).__name__}: {error}'.strip().splitlines()[-1][:200]
                    self.last_error_at = time.monotonic()
                    self.errors += 1
                    if self.on_error is not None:
                        self.on_error(error)
            if self.save_path is not None and time.monotonic() - self._last_save >= self.save_period_sec:
                self.save()

    def save(self) -> Path | None:
        """Write the weights inference runs, unless they did not change since the last write (None then)."""
        with self._lock:
            return self._save()

    def _save(self) -> Path | None:
        if self.save_path is None or self.kept == self._saved_kept:
            return None
        self._last_save = time.monotonic()
        self._saved_kept = self.kept
        self.saves += 1
        return save_checkpoint(self.save_path, self.published, metadata={
            **self.metadata, 'adaptation_steps': self.adapter.steps, 'rollbacks': self.adapter.rollbacks,
            'validations_kept': self.kept, 'validations_rejected': self.rejected,
            'held_out_proxy_error': self.held_out_error, 'adaptation': self.adapter.config.to_dict()})

    def stop(self) -> None:
        """Finish the step in flight, then save (when a path is set)."""
        self._stop.set()
        self._thread.join(timeout=30.0)
        if self._thread.is_alive():      # a step still running after 30 s: it saves nothing half-done
            return
        self.save()

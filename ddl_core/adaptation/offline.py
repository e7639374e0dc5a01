"""Offline adaptation over a source of unlabeled frames, with a before/after report on held-out ones."""
from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from ddl_core.adaptation.adapter import AdaptConfig, Adapter
from ddl_core.adaptation.holdout import HeldOutPair, Proxy, held_out_pair, held_out_proxy_error, held_out_tiles, split_proxy
from ddl_core.adaptation.losses import photometric_loss
from ddl_core.adaptation.proxy import sgbm_proxy
from ddl_core.data.datasets import StereoFrames
from ddl_core.errors import DDLError
from ddl_core.fill import background_fill
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import Hints, sgbm_hints
from ddl_core.inference import DepthEstimator
from ddl_core.model import DDLNet
from ddl_core.postprocess import PostProcessing

__all__ = ['AdaptationReport', 'FrameScores', 'adapt_on_frames', 'score_frames', 'split_held_out']


@dataclass(frozen=True)
class FrameScores:
    """Mean over held-out frames. ``gt_*`` are NaN without ground truth."""

    photometric: float          # SSIM + L1 reconstruction error of the right view warped by the depth
    proxy_agreement: float      # m: MAE against SGBM's confident pixels
    gt_dense: float             # m: MAE over all ground truth, holes background-filled
    gt_valid: float             # m: MAE over the estimates
    density: float              # share of the ground truth with an estimate
    default_dense: float = float('nan')   # m: the node's default pipeline (hints, tests) with these weights, filled


@dataclass
class AdaptationReport:
    steps: int
    seconds: float
    rollbacks: int
    before: FrameScores
    after: FrameScores
    losses: list[float] = field(default_factory=list)
    #: The network's error against the held-out proxy labels (m) with the starting weights and with
    #: the best weights seen; ``kept``: the adapted weights stayed (they lowered it), else the
    #: starting weights are back in the model. ``held_out``: what was held out ('pairs' or 'tiles').
    held_out_before: float = float('nan')
    held_out_after: float = float('nan')
    kept: bool = False
    held_out: str = 'pairs'

    def verdict(self) -> str:
        """One line: whether the adapted weights stayed, and why."""
        if not np.isfinite(self.held_out_before):
            return f'no held-out proxy labels ({self.held_out}) to validate on: the starting weights are kept'
        numbers = (f'held-out proxy error ({self.held_out}) {self.held_out_before:.4f} -> '
                   f'{self.held_out_after:.4f} m')
        if self.kept:
            return f'{numbers}: adapted weights kept'
        return f'{numbers}: adaptation did not lower it, the starting weights are kept'

    def table(self) -> str:
        rows = [('photometric error (SSIM+L1)', 'photometric', '{:.4f}'),
                ('agreement with confident SGBM (m)', 'proxy_agreement', '{:.3f}'),
                ('ground truth, dense MAE (m)', 'gt_dense', '{:.3f}'),
                ('ground truth, MAE of estimates (m)', 'gt_valid', '{:.3f}'),
                ('ground truth, density', 'density', '{:.3f}'),
                ("ground truth, the node's default output, dense MAE (m)", 'default_dense', '{:.4f}')]
        lines = ['| held-out frames | before | after |', '|---|---|---|']
        for label, key, fmt in rows:
            a, b = getattr(self.before, key), getattr(self.after, key)
            if np.isnan(a) and np.isnan(b):
                continue
            lines.append(f'| {label} | {fmt.format(a)} | {fmt.format(b)} |')
        return '\n'.join(lines)


def split_held_out(count: int, held_out: int) -> tuple[list[int], list[int]]:
    """(adaptation indices, held-out indices): every k-th frame is held out, k = count / held_out."""
    if count < 1:
        raise DDLError('no stereo pairs to adapt on')
    if held_out <= 0 or count == 1:
        return list(range(count)), list(range(count))     # one pair: adapt and score on it (test time)
    stride = max(2, count // held_out)
    held = list(range(stride - 1, count, stride))[:held_out]
    return [i for i in range(count) if i not in set(held)], held


def score_frames(model: DDLNet, frames: StereoFrames, indices: list[int], config: AdaptConfig, *,
                 proxies: dict[int, tuple[np.ndarray, np.ndarray]] | None = None) -> FrameScores:
    """Scores of ``model`` on the frames ``indices``. ``proxies`` caches each frame's SGBM proxy
    (depth, confidence) across calls (before and after adaptation score the same frames)."""
    proxies = {} if proxies is None else proxies
    # The network's own depth, run as it adapts: a guided one sees its SGBM hints but none is kept
    # (hint_trust 1), so the scores are the network's, not SGBM's.
    estimator = DepthEstimator(model, min_depth=config.min_depth, max_depth=config.max_depth,
                               num_planes=config.num_planes or None,
                               post=PostProcessing.bare().replace(guidance='auto', hint_trust=1.0))
    default = DepthEstimator(model, min_depth=config.min_depth, max_depth=config.max_depth,
                             num_planes=config.num_planes or None)
    sums = dict.fromkeys(('photometric', 'proxy', 'gt_dense', 'gt_valid', 'default_dense'), 0.0)
    counts = dict.fromkeys(sums, 0)
    gt_pixels = valid_pixels = 0
    for index in indices:
        left, right, gt, camera = frames.read(index)
        depth = estimator.predict(left, right, camera).depth
        filled, _ = background_fill(depth)
        with torch.no_grad():
            images = [torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1)[None].float() / 255.0
                      for x in (left, right)]
            photometric, _ = photometric_loss(images[0], images[1], torch.from_numpy(np.nan_to_num(filled, nan=1e3))[None],
                                              torch.tensor([camera.focal_baseline]), torch.tensor([camera.cx_offset]))
        sums['photometric'] += float(photometric)
        counts['photometric'] += 1
        if index not in proxies:
            proxies[index] = _proxy(left, right, camera, config)
        proxy, confidence = proxies[index]
        agree = (confidence > 0) & np.isfinite(depth)
        sums['proxy'] += float(np.abs(depth - proxy)[agree].sum())
        counts['proxy'] += int(agree.sum())
        if gt is not None:
            has_gt = np.isfinite(gt) & (gt > 0)
            valid = has_gt & np.isfinite(depth)
            sums['gt_dense'] += float(np.abs(np.nan_to_num(filled) - gt)[has_gt].sum())
            counts['gt_dense'] += int(has_gt.sum())
            sums['gt_valid'] += float(np.abs(depth - gt)[valid].sum())
            published = np.nan_to_num(background_fill(default.predict(left, right, camera).depth)[0])
            sums['default_dense'] += float(np.abs(published - gt)[has_gt].sum())
            counts['default_dense'] += int(has_gt.sum())
            counts['gt_valid'] += int(valid.sum())
            gt_pixels += int(has_gt.sum())
            valid_pixels += int(valid.sum())

    def mean(key: str) -> float:
        return sums[key] / counts[key] if counts[key] else float('nan')
    return FrameScores(photometric=mean('photometric'), proxy_agreement=mean('proxy'), gt_dense=mean('gt_dense'),
                       gt_valid=mean('gt_valid'), density=valid_pixels / gt_pixels if gt_pixels else float('nan'),
                       default_dense=mean('default_dense'))


def adapt_on_frames(model: DDLNet, frames: StereoFrames, config: AdaptConfig, *, minutes: float = 0.0,
                    steps: int = 0, held_out: int = 2, seed: int = 0, validate_every: int = 50,
                    on_step: Callable[[int, float], None] | None = None) -> AdaptationReport:
    """Adapt ``model`` in place on the frames not held out, for ``minutes`` and/or ``steps``.

    Every ``validate_every`` steps and at the end the network is scored on proxy labels it never
    trains on (``ddl_core.adaptation.holdout``): the held-out pairs, or with a single pair (or
    ``held_out`` 0) fixed tiles of every pair. The model ends with the weights that scored best,
    and keeps its starting weights unless adapting lowered that error (``AdaptationReport.kept``).
    """
    if minutes <= 0 and steps <= 0:
        raise DDLError('give a time budget (minutes) or a number of steps')
    if validate_every < 1:
        raise DDLError(f'validate_every must be >= 1 step, got {validate_every}')
    train, held = split_held_out(len(frames), held_out)
    tiles = set(train) == set(held)            # nothing to hold out whole: hold out tiles of each pair
    proxies: dict[int, tuple[np.ndarray, np.ndarray]] = {}      # SGBM proxy per frame, computed once
    splits: dict[int, tuple[Proxy, Proxy]] = {}                   # its (training, scoring) parts
    hints: dict[int, Hints] = {}                                  # and a guided network's SGBM hints

    def proxy_of(index: int) -> tuple[np.ndarray, np.ndarray]:
        if index not in proxies:
            left, right, _, camera = frames.read(index)
            proxies[index] = _proxy(left, right, camera, config)
        return proxies[index]

    def split_of(index: int) -> tuple[Proxy, Proxy]:
        if index not in splits:
            full = proxy_of(index)
            _, _, _, camera = frames.read(index)
            splits[index] = split_proxy(full, held_out_tiles(camera.height, camera.width)) if tiles else (full, full)
        return splits[index]

    def hints_of(index: int) -> Hints | None:
        """A guided network's SGBM hints for the pair (they do not change: made once)."""
        if not model.guided:
            return None
        if index not in hints:
            left, right, _, camera = frames.read(index)
            hints[index] = sgbm_hints(left, right, camera, min_depth=config.min_depth, max_depth=config.max_depth)
        return hints[index]

    def scoring_pair(index: int) -> HeldOutPair:
        left, right, _, camera = frames.read(index)
        return held_out_pair(left, right, camera, split_of(index)[1], hints=hints_of(index))

    scoring_pairs = [scoring_pair(index) for index in held]
    before = score_frames(model, frames, held, config, proxies=proxies)
    started_error = held_out_proxy_error(model, scoring_pairs, config)
    best_error, best_state = started_error, copy.deepcopy(model.state_dict())
    adapter = Adapter(model, config, seed=seed)
    started = time.perf_counter()
    deadline = started + minutes * 60 if minutes > 0 else float('inf')
    rng = np.random.default_rng(seed)
    losses: list[float] = []
    attempts = 0
    validated_at = 0

    def validate() -> None:
        nonlocal best_error, best_state, validated_at
        validated_at = adapter.steps
        error = held_out_proxy_error(model, scoring_pairs, config)
        # Without held-out labels (NaN) nothing can show the new weights are better: none are kept.
        if np.isfinite(error) and np.isfinite(best_error) and error < best_error:
            best_error, best_state = error, copy.deepcopy(model.state_dict())
    # Rolled-back steps do not count; a run that keeps diverging still ends (attempts).
    while (not steps or (adapter.steps < steps and attempts < 2 * steps + 10)) and time.perf_counter() < deadline:
        attempts += 1
        index = train[int(rng.integers(len(train)))]
        left, right, _, camera = frames.read(index)
        training_proxy = split_of(index)[0] if config.proxy_weight > 0 else None
        try:
            result = adapter.step(left, right, camera, training_proxy, hints_of(index))
        except Exception as error:      # one line for the CLI: which pair, what failed
            model.load_state_dict(best_state)          # never left half-adapted
            raise DDLError(f'adaptation step {adapter.steps + 1} failed on pair {index}: '
                           f'{type(error).__name__}: {str(error).strip().splitlines()[-1] if str(error).strip() else ""}'
                           ) from error
        losses.append(result.total)
        if on_step is not None:
            on_step(adapter.steps, result.total)
        if adapter.steps - validated_at >= validate_every:
            validate()
    seconds = time.perf_counter() - started
    if adapter.steps != validated_at:
        validate()
    model.load_state_dict(best_state)
    kept = bool(np.isfinite(started_error) and best_error < started_error)
    after = score_frames(model, frames, held, config, proxies=proxies)
    return AdaptationReport(steps=adapter.steps, seconds=seconds, rollbacks=adapter.rollbacks, before=before,
                            after=after, losses=losses, held_out_before=started_error, held_out_after=best_error,
                            kept=kept, held_out='tiles' if tiles else 'pairs')


def _proxy(left: np.ndarray, right: np.ndarray, camera: StereoCamera,
           config: AdaptConfig) -> tuple[np.ndarray, np.ndarray]:
    return sgbm_proxy(left, right, camera, min_depth=config.min_depth, max_depth=config.max_depth)

"""Depth metrics of the paper (MAE, PMAE) and common extras (AbsRel, RMSE, delta, EPE, bad-N).

Ground truth counts only where it is a finite positive depth; a prediction that is NaN/inf where
ground truth exists counts against ``density`` and is left out of the error means. Errors over a
dataset are pixel-weighted (accumulate frames with :class:`DepthErrorAccumulator`), as in the paper.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ddl_core.geometry import depth_to_disparity

__all__ = ['PAPER_BINS', 'DepthErrorAccumulator', 'DepthMetrics', 'depth_metrics', 'format_pmae_table']

#: The paper's PMAE bins in metres: [1, 10), [10, 20), ... [70, 80).
PAPER_BINS: tuple[tuple[float, float], ...] = ((1.0, 10.0),) + tuple(
    (float(low), float(low + 10)) for low in range(10, 80, 10))


@dataclass(frozen=True)
class DepthMetrics:
    mae: float                      # m, over valid pixels with ground truth in [bins[0][0], bins[-1][1])
    pmae: tuple[float, ...]         # m, per bin (NaN for an empty bin)
    bins: tuple[tuple[float, float], ...]
    bin_counts: tuple[int, ...]
    abs_rel: float
    rmse: float                     # m
    delta1: float                   # fraction with max(p/g, g/p) < 1.25
    epe: float                      # px (NaN without focal_baseline)
    bad2: float                     # fraction with disparity error > 2 px
    bad3: float                     # fraction with disparity error > 3 px
    density: float                  # fraction of valid ground truth that got a finite prediction
    count: int                      # pixels evaluated


class DepthErrorAccumulator:
    """Accumulates pixel-weighted error sums over frames."""

    def __init__(self, bins: Sequence[tuple[float, float]] = PAPER_BINS):
        self.bins = tuple((float(a), float(b)) for a, b in bins)
        self.range = (self.bins[0][0], self.bins[-1][1])
        self._bin_sum = np.zeros(len(self.bins))
        self._bin_count = np.zeros(len(self.bins), dtype=np.int64)
        self._sums = dict.fromkeys(('abs', 'sq', 'rel', 'delta1', 'epe', 'bad2', 'bad3'), 0.0)
        self._count = 0
        self._disparity_count = 0
        self._gt_count = 0

    def update(self, prediction: npt.ArrayLike, ground_truth: npt.ArrayLike, *,
               focal_baseline: float | None = None) -> None:
        pred = np.asarray(prediction, dtype=np.float64)
        gt = np.asarray(ground_truth, dtype=np.float64)
        if pred.shape != gt.shape:
            raise ValueError(f'prediction {pred.shape} and ground truth {gt.shape} differ in shape')
        low, high = self.range
        with np.errstate(invalid='ignore'):
            has_gt = np.isfinite(gt) & (gt > 0) & (gt >= low) & (gt < high)
            valid = has_gt & np.isfinite(pred) & (pred > 0)
        self._gt_count += int(has_gt.sum())
        p, g = pred[valid], gt[valid]
        error = np.abs(p - g)
        self._count += int(valid.sum())
        self._sums['abs'] += float(error.sum())
        self._sums['sq'] += float((error ** 2).sum())
        self._sums['rel'] += float((error / g).sum())
        self._sums['delta1'] += float((np.maximum(p / g, g / p) < 1.25).sum())
        for index, (bin_low, bin_high) in enumerate(self.bins):
            in_bin = (g >= bin_low) & (g < bin_high)
            self._bin_sum[index] += float(error[in_bin].sum())
            self._bin_count[index] += int(in_bin.sum())
        if focal_baseline is not None:
            disparity_error = np.abs(depth_to_disparity(p, focal_baseline) - depth_to_disparity(g, focal_baseline))
            self._disparity_count += int(valid.sum())
            self._sums['epe'] += float(disparity_error.sum())
            self._sums['bad2'] += float((disparity_error > 2.0).sum())
            self._sums['bad3'] += float((disparity_error > 3.0).sum())

    def result(self) -> DepthMetrics:
        n, nd = self._count, self._disparity_count
        mean = (lambda key: self._sums[key] / n) if n else (lambda key: float('nan'))
        dmean = (lambda key: self._sums[key] / nd) if nd else (lambda key: float('nan'))
        with np.errstate(invalid='ignore', divide='ignore'):
            pmae = np.where(self._bin_count > 0, self._bin_sum / np.maximum(self._bin_count, 1), np.nan)
        return DepthMetrics(
            mae=mean('abs'), pmae=tuple(float(v) for v in pmae), bins=self.bins,
            bin_counts=tuple(int(c) for c in self._bin_count), abs_rel=mean('rel'),
            rmse=float(np.sqrt(mean('sq'))), delta1=mean('delta1'), epe=dmean('epe'),
            bad2=dmean('bad2'), bad3=dmean('bad3'),
            density=self._count / self._gt_count if self._gt_count else float('nan'), count=n)


def depth_metrics(prediction: npt.ArrayLike, ground_truth: npt.ArrayLike, *,
                  focal_baseline: float | None = None,
                  bins: Sequence[tuple[float, float]] = PAPER_BINS) -> DepthMetrics:
    """Metrics of one depth map (metres) against ground truth (metres; 0/NaN/inf = none)."""
    accumulator = DepthErrorAccumulator(bins)
    accumulator.update(prediction, ground_truth, focal_baseline=focal_baseline)
    return accumulator.result()


def _bin_label(low: float, high: float) -> str:
    return f'[{low:g},{high:g})'


def format_pmae_table(rows: Mapping[str, DepthMetrics], *, extras: bool = True) -> str:
    """A Markdown table like the paper's (PMAE per bin, MAE), plus the extra metrics."""
    if not rows:
        return ''
    bins = next(iter(rows.values())).bins
    header = ['Model', *(_bin_label(*b) for b in bins), 'MAE']
    if extras:
        header += ['AbsRel', 'RMSE', 'δ<1.25', 'EPE px', 'bad-3', 'density']
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for name, m in rows.items():
        cells = [name, *(f'{v:.2f}' for v in m.pmae), f'{m.mae:.2f}']
        if extras:
            cells += [f'{m.abs_rel:.3f}', f'{m.rmse:.2f}', f'{m.delta1:.3f}', f'{m.epe:.2f}',
                      f'{m.bad3:.3f}', f'{m.density:.3f}']
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)

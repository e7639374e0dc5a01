"""Evaluation of depth methods on the same frames, and its report: tables and figures.

``ddl-eval``, the demos and ``ddl-bag eval`` call these; figures are drawn with matplotlib (Agg).
"""
from __future__ import annotations

import csv
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ddl_core.data.datasets import StereoFrames
from ddl_core.errors import DDLError
from ddl_core.geometry import StereoCamera
from ddl_core.metrics import DepthErrorAccumulator, DepthMetrics, depth_metrics, format_pmae_table

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ['Evaluation', 'FrameCallback', 'Predictor', 'evaluate_methods', 'frame_sheet', 'pmae_chart',
           'write_report']

Predictor = Callable[[np.ndarray, np.ndarray, StereoCamera], np.ndarray]
#: Called once per frame with (index, left RGB, ground-truth depth, {method: depth}).
FrameCallback = Callable[[int, np.ndarray, np.ndarray, dict[str, np.ndarray]], None]


@dataclass
class Evaluation:
    metrics: dict[str, DepthMetrics]
    frame_rows: list[dict[str, object]] = field(default_factory=list)


def evaluate_methods(methods: Mapping[str, Predictor], frames: StereoFrames, *,
                     limit: int | None = None, on_frame: FrameCallback | None = None) -> Evaluation:
    """Run every method on the same frames; pixel-weighted metrics per method, per-frame rows."""
    accumulators = {name: DepthErrorAccumulator() for name in methods}
    rows: list[dict[str, object]] = []
    count = len(frames) if limit is None else min(limit, len(frames))
    for index in range(count):
        left, right, depth, camera = frames.read(index)
        if depth is None:
            raise DDLError(f'frame {index} has no depth ground truth to evaluate against')
        predictions: dict[str, np.ndarray] = {}
        for name, predict in methods.items():
            start = time.perf_counter()
            prediction = predict(left, right, camera)
            elapsed_ms = (time.perf_counter() - start) * 1000
            predictions[name] = prediction
            accumulators[name].update(prediction, depth, focal_baseline=camera.focal_baseline)
            single = depth_metrics(prediction, depth, focal_baseline=camera.focal_baseline)
            rows.append({'frame': index, 'method': name, 'ms': round(elapsed_ms, 1),
                         'mae': round(single.mae, 4), 'density': round(single.density, 4)})
        if on_frame is not None:
            on_frame(index, left, depth, predictions)
    return Evaluation({name: acc.result() for name, acc in accumulators.items()}, rows)


def _figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure  # the Agg canvas, no GUI backend or pyplot state
    return Figure(figsize=(width, height), dpi=100, layout='constrained')


def pmae_chart(metrics: Mapping[str, DepthMetrics]) -> Figure:
    """Grouped bars of PMAE (m) per ground-truth depth bin, one colour per method."""
    figure = _figure(9.0, 4.2)
    axes = figure.add_subplot()
    bins = next(iter(metrics.values())).bins
    positions = np.arange(len(bins))
    width = 0.8 / max(len(metrics), 1)
    for number, (name, values) in enumerate(metrics.items()):
        heights = [value if np.isfinite(value) else 0.0 for value in values.pmae]
        axes.bar(positions - 0.4 + width * (number + 0.5), heights, width, label=name)
    axes.set_xticks(positions, [f'{low:g}-{high:g}' for low, high in bins])
    axes.set_xlabel('ground-truth depth bin (m)')
    axes.set_ylabel('PMAE (m)')
    axes.grid(axis='y', alpha=0.3)
    axes.legend(fontsize='small')
    return figure


def frame_sheet(left: np.ndarray, ground_truth: np.ndarray, predictions: Mapping[str, np.ndarray], *,
                min_depth: float, max_depth: float, title: str = '') -> Figure:
    """Left image and ground truth on top; per method its depth and its absolute error below.

    Depth uses one colour scale for all panels (metres, logarithmic so near and far both show);
    error a shared scale in metres (up to the 98th percentile). Pixels without a value are light grey.
    """
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm
    depth_colours = colormaps['turbo_r'].with_extremes(bad='0.75')     # no value: light grey
    error_colours = colormaps['magma'].with_extremes(bad='0.75')
    rows = 1 + len(predictions)
    panel_height = 5.5 * left.shape[0] / left.shape[1] + 0.45     # 5.5 in wide panels, a title line
    figure = _figure(12.0, rows * panel_height + (0.4 if title else 0.0))
    grid = figure.subplots(rows, 2, squeeze=False)
    depth_norm = LogNorm(vmin=min_depth, vmax=max_depth)
    errors = {name: np.abs(depth - ground_truth) for name, depth in predictions.items()}
    finite = np.concatenate([error[np.isfinite(error)] for error in errors.values()] or [np.zeros(1)])
    error_max = float(np.percentile(finite, 98)) if finite.size else 1.0

    def show(axes, image, label, **style):  # type: ignore[no-untyped-def]
        shown = axes.imshow(image, interpolation='nearest', **style)
        axes.set_title(label, fontsize='small')
        axes.set_axis_off()
        return shown

    show(grid[0, 0], left, 'left image')
    depth_map = show(grid[0, 1], np.where(np.isfinite(ground_truth), ground_truth, np.nan), 'ground truth',
                     cmap=depth_colours, norm=depth_norm)
    figure.colorbar(depth_map, ax=grid[0, 1], label='depth (m)', shrink=0.9)
    for row, (name, depth) in enumerate(predictions.items(), start=1):
        shown = show(grid[row, 0], depth, f'{name}: depth', cmap=depth_colours, norm=depth_norm)
        figure.colorbar(shown, ax=grid[row, 0], label='depth (m)', shrink=0.9)
        valid = np.isfinite(errors[name])
        mae = float(errors[name][valid].mean()) if valid.any() else float('nan')
        density = valid.sum() / max(int(np.isfinite(ground_truth).sum()), 1)
        shown = show(grid[row, 1], errors[name], f'{name}: |error|, MAE {mae:.2f} m on {density:.0%} of the GT',
                     cmap=error_colours, vmin=0.0, vmax=max(error_max, 1e-3))
        figure.colorbar(shown, ax=grid[row, 1], label='|error| (m)', shrink=0.9)
    if title:
        figure.suptitle(title, fontsize='medium')
    return figure


def write_report(out: Path, evaluation: Evaluation, *, title: str) -> list[Path]:
    """metrics.md, metrics.csv, frames.csv and pmae.png under ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    table = format_pmae_table(evaluation.metrics)
    markdown = out / 'metrics.md'
    markdown.write_text(f'{title}\n\n{table}\n')
    table_csv = out / 'metrics.csv'
    with table_csv.open('w', newline='') as stream:
        writer = csv.writer(stream)
        bins = next(iter(evaluation.metrics.values())).bins
        writer.writerow(['method', *(f'[{a:g},{b:g})' for a, b in bins), 'mae', 'abs_rel', 'rmse', 'delta1',
                         'epe', 'bad2', 'bad3', 'density', 'pixels'])
        for name, m in evaluation.metrics.items():
            writer.writerow([name, *m.pmae, m.mae, m.abs_rel, m.rmse, m.delta1, m.epe, m.bad2, m.bad3,
                             m.density, m.count])
    frames_csv = out / 'frames.csv'
    with frames_csv.open('w', newline='') as stream:
        rows_writer = csv.DictWriter(stream, fieldnames=['frame', 'method', 'ms', 'mae', 'density'])
        rows_writer.writeheader()
        rows_writer.writerows(evaluation.frame_rows)
    chart = out / 'pmae.png'
    pmae_chart(evaluation.metrics).savefig(chart)
    return [markdown, table_csv, frames_csv, chart]

"""ddl-eval: the paper's PMAE table for a checkpoint on a dataset, with OpenCV SGBM on the same frames.

    ddl-eval --checkpoint ddl_core/weights/ddlnet_fast.pt --kind synthetic --seeds 2000000:20 --out out/eval

Writes metrics.md (Markdown table), metrics.csv, pmae.png (bar chart) and frames.csv (per-frame
timings and MAE) under --out.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ddl_core.baselines import disparities_to_reach, sgbm_depth
from ddl_core.data.datasets import StereoFrames
from ddl_core.errors import DDLError
from ddl_core.geometry import StereoCamera
from ddl_core.inference import DepthEstimator
from ddl_core.metrics import DepthErrorAccumulator, DepthMetrics, depth_metrics, format_pmae_table

__all__ = ['Evaluation', 'evaluate_methods', 'main', 'pmae_bar_chart', 'write_report']

Predictor = Callable[[np.ndarray, np.ndarray, StereoCamera], np.ndarray]


@dataclass
class Evaluation:
    metrics: dict[str, DepthMetrics]
    frame_rows: list[dict[str, object]] = field(default_factory=list)


def evaluate_methods(methods: Mapping[str, Predictor], frames: StereoFrames, *,
                     limit: int | None = None) -> Evaluation:
    """Run every method on the same frames; pixel-weighted metrics per method, per-frame rows."""
    accumulators = {name: DepthErrorAccumulator() for name in methods}
    rows: list[dict[str, object]] = []
    count = len(frames) if limit is None else min(limit, len(frames))
    for index in range(count):
        left, right, depth, camera = frames.read(index)
        if depth is None:
            raise DDLError(f'frame {index} has no depth ground truth to evaluate against')
        for name, predict in methods.items():
            start = time.perf_counter()
            prediction = predict(left, right, camera)
            elapsed_ms = (time.perf_counter() - start) * 1000
            accumulators[name].update(prediction, depth, focal_baseline=camera.focal_baseline)
            single = depth_metrics(prediction, depth, focal_baseline=camera.focal_baseline)
            rows.append({'frame': index, 'method': name, 'ms': round(elapsed_ms, 1),
                         'mae': round(single.mae, 4), 'density': round(single.density, 4)})
    return Evaluation({name: acc.result() for name, acc in accumulators.items()}, rows)


def pmae_bar_chart(metrics: Mapping[str, DepthMetrics], *, width: int = 900, height: int = 420) -> np.ndarray:
    """RGB bar chart of PMAE per depth bin, one colour per method (drawn with OpenCV)."""
    image = np.full((height, width, 3), 255, np.uint8)
    names = list(metrics)
    bins = next(iter(metrics.values())).bins
    values = np.array([[v if np.isfinite(v) else 0.0 for v in m.pmae] for m in metrics.values()])
    top = max(float(values.max()), 1e-6) * 1.1
    left, bottom, right, upper = 60, height - 50, width - 20, 40
    palette = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)]
    group = (right - left) / len(bins)
    bar = group * 0.8 / len(names)
    for b, (low, high) in enumerate(bins):
        x0 = left + b * group + group * 0.1
        for m in range(len(names)):
            h = values[m, b] / top * (bottom - upper)
            colour = palette[m % len(palette)]
            cv2.rectangle(image, (int(x0 + m * bar), int(bottom - h)), (int(x0 + (m + 1) * bar) - 1, bottom),
                          colour, -1)
        cv2.putText(image, f'{low:g}-{high:g}', (int(x0), bottom + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.line(image, (left, bottom), (right, bottom), (0, 0, 0), 1)
    cv2.line(image, (left, bottom), (left, upper), (0, 0, 0), 1)
    for tick in np.linspace(0, top, 5):
        y = int(bottom - tick / top * (bottom - upper))
        cv2.putText(image, f'{tick:.1f}', (5, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(image, 'PMAE (m) per depth bin (m)', (left, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    for m, name in enumerate(names):
        y = upper + 18 * m + 10
        cv2.rectangle(image, (right - 260, y - 9), (right - 250, y + 1), palette[m % len(palette)], -1)
        cv2.putText(image, name[:40], (right - 245, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    return image


def write_report(out: Path, evaluation: Evaluation, *, title: str) -> list[Path]:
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
    cv2.imwrite(str(chart), cv2.cvtColor(pmae_bar_chart(evaluation.metrics), cv2.COLOR_RGB2BGR))
    return [markdown, table_csv, frames_csv, chart]


def _depth_of(estimator: DepthEstimator) -> Predictor:
    def predict(left: np.ndarray, right: np.ndarray, camera: StereoCamera) -> np.ndarray:
        return estimator.predict(left, right, camera).depth
    return predict


def _frames(args: argparse.Namespace) -> StereoFrames:
    if args.kind == 'synthetic':
        from ddl_core.data.cache import cache_path, render_cache
        from ddl_core.data.datasets import CachedFrames
        from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
        first, _, count = args.seeds.partition(':')
        seeds = range(int(first), int(first) + int(count or 1))
        render_cache(args.cache_dir, seeds, camera=DRIVINGSTEREO_HALF, workers=2)
        return CachedFrames([cache_path(args.cache_dir, s) for s in seeds])
    if args.kind == 'drivingstereo':
        from ddl_core.data.drivingstereo import DrivingStereoFrames
        return DrivingStereoFrames(left_dir=args.left_dir, right_dir=args.right_dir, depth_dir=args.depth_dir,
                                   calibration=args.calibration)
    if args.kind == 'sceneflow':
        from ddl_core.data.sceneflow import SceneFlowFrames
        return SceneFlowFrames(left_dir=args.left_dir, right_dir=args.right_dir, disparity_dir=args.disparity_dir)
    from ddl_core.data.folder import FolderFrames
    return FolderFrames(left_dir=args.left_dir, right_dir=args.right_dir, depth_dir=args.depth_dir,
                        camera=args.camera_file)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ddl-eval', description='PMAE table of a checkpoint (and SGBM).')
    parser.add_argument('--checkpoint', type=Path, nargs='+', required=True,
                        help='one or more checkpoints: one row each (e.g. the ablation rows)')
    parser.add_argument('--kind', choices=('synthetic', 'drivingstereo', 'sceneflow', 'folder'), default='synthetic')
    parser.add_argument('--seeds', default='2000000:20', help='synthetic: FIRST:COUNT (held out from training)')
    parser.add_argument('--cache-dir', type=Path, default=Path('out/cache/eval_synthetic'))
    for name in ('left-dir', 'right-dir', 'depth-dir', 'disparity-dir', 'calibration', 'camera-file'):
        parser.add_argument(f'--{name}', type=Path)
    parser.add_argument('--limit', type=int, default=None, help='first N frames only')
    parser.add_argument('--no-sgbm', action='store_true', help='skip the OpenCV SGBM reference row')
    parser.add_argument('--threads', type=int, default=None)
    parser.add_argument('--out', type=Path, default=Path('out/eval'))
    args = parser.parse_args(argv)
    needed = {'drivingstereo': ('left_dir', 'right_dir', 'depth_dir', 'calibration'),
              'sceneflow': ('left_dir', 'right_dir', 'disparity_dir'),
              'folder': ('left_dir', 'right_dir', 'depth_dir', 'camera_file')}.get(args.kind, ())
    missing = [f'--{name.replace("_", "-")}' for name in needed if getattr(args, name) is None]
    if missing:
        parser.error(f'--kind {args.kind} needs {" ".join(missing)}')     # one line, exit 2
    try:
        estimators = [DepthEstimator.from_checkpoint(path, num_threads=args.threads) for path in args.checkpoint]
        estimator = estimators[0]
        frames = _frames(args)
        methods: dict[str, Predictor] = {}
        for path, each in zip(args.checkpoint, estimators, strict=True):
            methods[f'{path.parent.name}/{path.name}'] = _depth_of(each)
        if not args.no_sgbm:
            def sgbm(left: np.ndarray, right: np.ndarray, camera: StereoCamera) -> np.ndarray:
                count = disparities_to_reach(camera, estimator.min_depth)
                return sgbm_depth(left, right, camera, num_disparities=count)
            methods['OpenCV SGBM (reaches min_depth)'] = sgbm
        evaluation = evaluate_methods(methods, frames, limit=args.limit)
        count = len(frames) if args.limit is None else min(args.limit, len(frames))
        title = f'{args.kind}: {count} frames; errors in metres (PMAE bins from the paper).'
        paths = write_report(args.out, evaluation, title=title)
        print(title)
        print(format_pmae_table(evaluation.metrics))
        for name in methods:
            times = [float(str(row['ms'])) for row in evaluation.frame_rows if row['method'] == name]
            print(f'{name}: median {np.median(times):.0f} ms/frame')
        for path in paths:
            print(f'wrote {path}')
        return 0
    except (DDLError, OSError, ValueError) as error:
        print(f'ddl-eval: {error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    raise SystemExit(main())

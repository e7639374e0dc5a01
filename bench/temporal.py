"""Depth over time: the default's depth fused over frames of a moving camera, against each frame alone.

    python -m bench.temporal [--speeds 5 10 15] [--frames 10] [--first-seed 9100000] [--threads 2]

Rendered streets (``ddl_core.data.synthetic.render_sequence``, seeds from ``--first-seed``: not the
training seeds), the camera driving straight ahead at each speed, 10 Hz; the motion between frames
is the known one (what odometry would give). Every frame runs ``DepthEstimator.from_checkpoint``
(the default depth mode) and ``ddl_core.temporal.TemporalFusion`` fuses it with the history. The
last frame of each sequence is scored: dense MAE (holes row-filled alike, ``ddl_core.fill``) per
ground-truth bin, single frame against fused, and the share of pixels fused. The fusion step's
time is the median over all frames.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_sequence
from ddl_core.fill import background_fill
from ddl_core.inference import DepthEstimator
from ddl_core.temporal import Motion, TemporalFusion

BINS = ((1.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 60.0), (60.0, 80.0), (40.0, 80.0))


def dense_errors(depth: np.ndarray, truth: np.ndarray) -> dict[tuple[float, float], tuple[float, int]]:
    filled = np.nan_to_num(background_fill(depth)[0])
    errors = {}
    for low, high in BINS:
        with np.errstate(invalid='ignore'):
            scope = np.isfinite(truth) & (truth >= low) & (truth < high)
        errors[(low, high)] = (float(np.abs(filled - truth)[scope].sum()), int(scope.sum()))
    return errors


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--speeds', nargs='+', type=float, default=[5.0, 10.0, 15.0], help='m/s')
    parser.add_argument('--frames', type=int, default=10)
    parser.add_argument('--first-seed', type=int, default=9_100_000)
    parser.add_argument('--max-frames', type=int, default=10, help="TemporalFusion's max_frames")
    parser.add_argument('--gate', type=float, default=3.0, help="TemporalFusion's gate (sigmas)")
    parser.add_argument('--odometry-sigma', type=float, default=0.02, help="TemporalFusion's odometry_sigma")
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, num_threads=args.threads, min_depth=1.0,
                                               max_depth=80.0)
    rate = 10.0
    sums: dict[str, dict[tuple[float, float], list[float]]] = {
        name: {bin_: [0.0, 0.0] for bin_ in BINS} for name in ('single frame', 'fused')}
    step_seconds: list[float] = []
    shares: list[float] = []
    rows = []
    for index, speed in enumerate(args.speeds):
        fusion = TemporalFusion(max_frames=args.max_frames, gate=args.gate, odometry_sigma=args.odometry_sigma)
        step = speed / rate
        sample = None
        for frame, sample in enumerate(render_sequence(args.frames, seed=args.first_seed + index,
                                                       camera=DRIVINGSTEREO_HALF, speed=speed, frame_rate=rate)):
            result = estimator.predict(sample.left, sample.right, sample.camera)
            motion = Motion(translation=np.array([0.0, 0.0, -step])) if frame else None
            started = time.perf_counter()
            fused = fusion.update(result.depth, result.scale_uncertainty, sample.camera, motion)
            step_seconds.append(time.perf_counter() - started)
        assert sample is not None
        shares.append(float(fused.fused.mean()))
        per_method = {'single frame': dense_errors(result.depth, sample.depth), 'fused': dense_errors(fused.depth, sample.depth)}
        cells = []
        for name, errors in per_method.items():
            for bin_, (total, count) in errors.items():
                sums[name][bin_][0] += total
                sums[name][bin_][1] += count
        for bin_ in BINS:
            single, count = per_method['single frame'][bin_]
            together = per_method['fused'][bin_][0]
            cells.append(f'{single / max(count, 1):.3f} / {together / max(count, 1):.3f}' if count else '')
        rows.append(f'| {speed:g} m/s (seed {args.first_seed + index}) | ' + ' | '.join(cells) + f' | {shares[-1]:.2f} |')
    head = ' | '.join(f'[{a:g}, {b:g})' for a, b in BINS)
    print(f'{len(args.speeds)} sequences, {args.frames} frames at 10 Hz, 881x400, the last frame scored; '
          f'dense MAE (m), single frame / fused; max_frames {args.max_frames}, gate {args.gate:g}, '
          f'odometry_sigma {args.odometry_sigma:g}\n')
    print(f'| sequence | {head} | share fused |\n|---|' + '---|' * (len(BINS) + 1))
    print('\n'.join(rows))
    total_cells = []
    for bin_ in BINS:
        single, count = sums['single frame'][bin_]
        together = sums['fused'][bin_][0]
        total_cells.append(f'{single / max(count, 1):.3f} / {together / max(count, 1):.3f} '
                           f'({together / single if single else float("nan"):.2f}x)')
    print('| all | ' + ' | '.join(total_cells) + f' | {statistics.mean(shares):.2f} |')
    print(f'\nfusion step: {1000 * statistics.median(step_seconds):.1f} ms median per frame '
          f'({DRIVINGSTEREO_HALF.width}x{DRIVINGSTEREO_HALF.height}, {args.threads} threads)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

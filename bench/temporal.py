"""Depth over time: the default's depth fused over frames of a moving camera, against each frame alone.

    python -m bench.temporal [--speeds 5 10 15 0] [--frames 10] [--first-seed 9300000] [--threads 2]

Rendered streets (``ddl_core.data.synthetic.render_drive``, seeds from ``--first-seed``: not the
training seeds; 9100000 on are the selection seeds the fusion's settings were chosen on, 9300000 on
held out), the camera driving straight ahead at each speed (0: a static camera), 10 Hz, a vehicle
crossing the street ahead (``--no-crossing``: none); the motion between frames is the known one
(what odometry would give). Every frame runs ``DepthEstimator.from_checkpoint`` (the default depth
mode) and ``ddl_core.temporal.TemporalFusion`` fuses it with the history. The last frame of each
sequence is scored per ground-truth bin: dense MAE (holes row-filled alike, ``ddl_core.fill``) and
the MAE on the pixels the single frame publishes (the fused depth has the same pixels: history
never fills a hole), single frame against fused; the crossing vehicle's pixels on their own. The
fusion step's time is the median over the frames that have a history.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, CrossingVehicle, render_drive
from ddl_core.fill import background_fill
from ddl_core.inference import DepthEstimator
from ddl_core.temporal import Motion, TemporalFusion

BINS = ((1.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 80.0))
MOVING = 'moving'
SCOPES = (*BINS, MOVING)


def _errors(depth: np.ndarray, truth: np.ndarray, moving: np.ndarray | None,
            published: np.ndarray) -> dict[str, dict[object, tuple[float, int]]]:
    """{'dense' | 'published': {scope: (sum of |error|, pixels)}}."""
    filled = np.nan_to_num(background_fill(depth)[0])
    found: dict[str, dict[object, tuple[float, int]]] = {'dense': {}, 'published': {}}
    error = np.abs(filled - truth)
    for scope in SCOPES:
        with np.errstate(invalid='ignore'):
            if scope == MOVING:
                pixels = np.isfinite(truth) & (moving if moving is not None else np.zeros(truth.shape, bool))
            else:
                low, high = scope          # type: ignore[misc]
                pixels = np.isfinite(truth) & (truth >= low) & (truth < high)
        found['dense'][scope] = (float(error[pixels].sum()), int(pixels.sum()))
        found['published'][scope] = (float(error[pixels & published].sum()), int((pixels & published).sum()))
    return found


def _name(scope: object) -> str:
    return 'moving vehicle' if scope == MOVING else '[{:g}, {:g})'.format(*scope)       # type: ignore[str-format]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--speeds', nargs='+', type=float, default=[5.0, 10.0, 15.0, 0.0], help='m/s (0: static)')
    parser.add_argument('--frames', type=int, default=10)
    parser.add_argument('--first-seed', type=int, default=9_300_000)
    parser.add_argument('--no-crossing', action='store_true', help='no vehicle crossing the street')
    parser.add_argument('--max-frames', type=int, default=10, help="TemporalFusion's max_frames")
    parser.add_argument('--gate', type=float, default=3.0, help="TemporalFusion's gate (sigmas)")
    parser.add_argument('--odometry-sigma', type=float, default=0.02, help="TemporalFusion's odometry_sigma")
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, num_threads=args.threads, min_depth=1.0,
                                               max_depth=80.0)
    rate = 10.0
    totals = {(kind, name): {scope: [0.0, 0] for scope in SCOPES}
              for kind in ('dense', 'published') for name in ('single', 'fused')}
    step_seconds: list[float] = []
    shares: list[float] = []
    rows = []
    for index, speed in enumerate(args.speeds):
        fusion = TemporalFusion(max_frames=args.max_frames, gate=args.gate, odometry_sigma=args.odometry_sigma)
        crossing = None if args.no_crossing else CrossingVehicle()
        previous_pose = None
        frame = None
        for frame in render_drive(args.frames, seed=args.first_seed + index, camera=DRIVINGSTEREO_HALF, speed=speed,
                                  frame_rate=rate, crossing=crossing):
            sample = frame.sample
            result = estimator.predict(sample.left, sample.right, sample.camera)
            motion = Motion.between(previous_pose, frame.pose) if previous_pose is not None else None
            previous_pose = frame.pose
            started = time.perf_counter()
            fused = fusion.update(result.depth, result.scale_uncertainty, sample.camera, motion,
                                  depth_range=(estimator.min_depth, estimator.max_depth))
            if motion is not None:         # the first frame has no history to fuse
                step_seconds.append(time.perf_counter() - started)
        assert frame is not None
        shares.append(float(fused.fused.mean()))
        published = np.isfinite(result.depth)
        per = {'single': _errors(result.depth, frame.sample.depth, frame.moving, published),
               'fused': _errors(fused.depth, frame.sample.depth, frame.moving, published)}
        cells = []
        for kind in ('dense', 'published'):
            for scope in SCOPES:
                for name in ('single', 'fused'):
                    total, count = per[name][kind][scope]
                    totals[(kind, name)][scope][0] += total
                    totals[(kind, name)][scope][1] += count
                single, count = per['single'][kind][scope]
                together = per['fused'][kind][scope][0]
                cells.append(f'{single / count:.3f} / {together / count:.3f}' if count else '')
        rows.append((f'{speed:g} m/s (seed {args.first_seed + index})', cells, shares[-1]))
    heads = [_name(scope) for scope in SCOPES]
    print(f'{len(args.speeds)} sequences, {args.frames} frames at 10 Hz, '
          f'{DRIVINGSTEREO_HALF.width}x{DRIVINGSTEREO_HALF.height}, the last frame scored; MAE (m), single frame / '
          f'fused; max_frames {args.max_frames}, gate {args.gate:g}, odometry_sigma {args.odometry_sigma:g}')
    for part, kind in enumerate(('dense', 'published')):
        scope_note = 'holes row-filled alike' if kind == 'dense' else "on the single frame's pixels"
        print(f'\n{kind} ({scope_note}):\n')
        print(f'| sequence | {" | ".join(heads)} |' + (' share fused |' if not part else '') + '\n|---|'
              + '---|' * (len(heads) + (0 if part else 1)))
        for label, cells, share in rows:
            chunk = cells[part * len(SCOPES):(part + 1) * len(SCOPES)]
            print(f'| {label} | ' + ' | '.join(chunk) + (f' | {share:.2f} |' if not part else ' |'))
        summary = []
        for scope in SCOPES:
            single, count = totals[(kind, 'single')][scope]
            together = totals[(kind, 'fused')][scope][0]
            summary.append(f'{together / single:.2f}x' if single else '')
        print('| all (fused / single) | ' + ' | '.join(summary) + (f' | {statistics.mean(shares):.2f} |' if not part else ' |'))
    print(f'\nfusion step: {1000 * statistics.median(step_seconds):.1f} ms median per frame '
          f'({DRIVINGSTEREO_HALF.width}x{DRIVINGSTEREO_HALF.height}, {args.threads} threads)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

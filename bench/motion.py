"""Depth from motion: a moving camera's past frames against each frame alone, far and near.

    python -m bench.motion [--first-seed 9700000] [--frames 10] [--threads 2] [--rounds 15]

Rendered streets (``ddl_core.data.synthetic.render_drive``, ``clear_path``: nothing parked where
the camera drives; a vehicle crossing the street ahead), 10 Hz, one drive per condition: 5, 10 and
15 m/s straight, a still camera, and a curve (10 m/s turning at 15 degrees per second). Seeds from
``--first-seed`` (9500000 on: the selection seeds the defaults were chosen on; 9700000 on: held
out). Every frame runs the default ``DepthEstimator`` once; the methods then run on the same
single-frame results, through ``ddl_core.depth_over_time.DepthOverTime``:

- ``single``: each frame alone;
- ``fusion``: the filter over time alone (depth over time before depth from motion);
- ``motion``: depth from motion alone (``ddl_core.motion_stereo``);
- ``motion+fusion``: both (``DepthOverTime``'s default).

With the motion each frame's true one, and again with noisy odometry: each step's translation off
by 1 % of its length per axis, its rotation by 0.1 degrees about a random axis, and the poses taken
20 ms late (a camera-to-odometry time offset). The last frame of each drive is scored per
ground-truth bin: dense (holes row-filled alike, ``ddl_core.fill``), on the single frame's pixels,
away from depth edges (beyond 3 px of a 10 % depth step or the sky), on the crossing vehicle, and
beyond 40 m by the equivalent baseline of depth from motion's longest view at each pixel. Sky
phantoms: sky pixels published nearer than 40 m. The step's time (depth from motion and the
filter) is timed beside OpenCV SGBM-128 (3-way, grey, 128 disparities, unpadded), interleaved on
the 10 m/s drive's frames.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ddl_core.baselines import sgbm_disparity
from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, CrossingVehicle, drive_pose, render_drive
from ddl_core.depth_over_time import DepthOverTime, TimedDepth
from ddl_core.fill import background_fill
from ddl_core.inference import DepthEstimator, DepthResult
from ddl_core.motion_stereo import MotionStereo, MotionStereoConfig
from ddl_core.search_window import SearchWindow
from ddl_core.temporal import Motion

BINS = ((1.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 80.0))
BASELINE_BANDS = ((0.0, 0.54), (0.54, 1.62), (1.62, np.inf))     # B_eq (m): up to stereo's, to 3x, beyond
METHODS = ('single', 'fusion', 'motion', 'motion+fusion')
#: (label, speed m/s, yaw rate degrees/s)
CONDITIONS = (('5 m/s', 5.0, 0.0), ('10 m/s', 10.0, 0.0), ('15 m/s', 15.0, 0.0), ('still', 0.0, 0.0),
              ('curve 15 deg/s', 10.0, 15.0))
RATE = 10.0
TIME_OFFSET = 0.02


@dataclass
class Drive:
    label: str
    speed: float
    yaw_rate: float
    images: list[np.ndarray]
    rights: list[np.ndarray]
    results: list[DepthResult]
    poses: list[np.ndarray]
    truth: np.ndarray
    moving: np.ndarray


def _over_time(name: str, config: MotionStereoConfig) -> DepthOverTime:
    return DepthOverTime(motion_stereo=MotionStereo(config) if 'motion' in name else None,
                         use_motion_stereo='motion' in name, use_fusion='fusion' in name)


def _config(settings: list[str]) -> MotionStereoConfig:
    """MotionStereoConfig with ``name=value`` settings (values as the defaults' types)."""
    defaults = MotionStereoConfig()
    changes: dict[str, object] = {}
    for setting in settings:
        name, _, value = setting.partition('=')
        if not hasattr(defaults, name):
            raise SystemExit(f'bench.motion: --set {setting}: MotionStereoConfig has no {name!r}')
        kind = type(getattr(defaults, name))
        changes[name] = (value.lower() in ('1', 'true', 'yes')) if kind is bool else kind(value)
    return dataclasses.replace(defaults, **changes)


def _motions(drive: Drive, *, noisy: bool, seed: int) -> Iterator[Motion | None]:
    rng = np.random.default_rng(seed)
    poses = drive.poses
    if noisy:      # poses 20 ms late: what odometry stamped with the camera's clock would give
        poses = [drive_pose(index / RATE + TIME_OFFSET, speed=drive.speed, yaw_rate=drive.yaw_rate)
                 for index in range(len(poses))]
    yield None
    for previous, current in zip(poses, poses[1:], strict=False):
        motion = Motion.between(previous, current)
        if not noisy:
            yield motion
            continue
        translation = motion.translation + rng.normal(0.0, 0.01, 3) * motion.distance
        axis = rng.normal(size=3)
        angle = np.radians(rng.normal(0.0, 0.1))
        turn, _ = cv2.Rodrigues((axis / np.linalg.norm(axis) * angle).reshape(3, 1))
        yield Motion(rotation=turn @ motion.rotation, translation=translation)


def _edges(truth: np.ndarray) -> np.ndarray:
    """Pixels within 3 px of a depth step of more than 10 % (or of the sky)."""
    known = np.isfinite(truth)
    values = np.where(known, truth, 0.0).astype(np.float32)
    kernel = np.ones((7, 7), np.uint8)
    high = cv2.dilate(np.where(known, values, np.float32(1e6)), kernel)
    low = cv2.erode(np.where(known, values, np.float32(1e6)), kernel)
    with np.errstate(invalid='ignore', divide='ignore'):
        return (high / np.maximum(low, 1e-3) > 1.1) | (cv2.erode(known.astype(np.uint8), kernel) == 0)


class Tally:
    """Sums of |error| and pixel counts per (method, odometry, scope)."""

    def __init__(self) -> None:
        self.sums: dict[tuple[str, ...], list[float]] = {}

    def add(self, key: tuple[str, ...], error: np.ndarray, pixels: np.ndarray) -> None:
        entry = self.sums.setdefault(key, [0.0, 0.0])
        entry[0] += float(error[pixels].sum())
        entry[1] += float(pixels.sum())

    def mae(self, key: tuple[str, ...]) -> float:
        total, count = self.sums.get(key, [0.0, 0.0])
        return total / count if count else float('nan')

    def ratio(self, key: tuple[str, ...], reference: tuple[str, ...]) -> float:
        total, _ = self.sums.get(key, [0.0, 0.0])
        base, _ = self.sums.get(reference, [0.0, 0.0])
        return total / base if base else float('nan')


def _score(tally: Tally, prefix: tuple[str, ...], depth: np.ndarray, drive: Drive, single: np.ndarray,
           baseline: np.ndarray | None) -> None:
    truth = drive.truth
    filled = np.nan_to_num(background_fill(depth)[0])
    error = np.abs(filled - truth)
    published = np.isfinite(single)
    away = ~_edges(truth)
    with np.errstate(invalid='ignore'):
        for low, high in BINS:
            pixels = np.isfinite(truth) & (truth >= low) & (truth < high)
            name = f'[{low:g}, {high:g})'
            tally.add((*prefix, 'dense', name), error, pixels)
            tally.add((*prefix, 'published', name), error, pixels & published)
            tally.add((*prefix, 'away', name), error, pixels & away)
        tally.add((*prefix, 'dense', 'moving'), error, drive.moving & np.isfinite(truth))
        far = np.isfinite(truth) & (truth >= 40.0) & (truth < 80.0)
        equivalent = np.zeros(truth.shape, np.float32) if baseline is None else baseline
        for low, high in BASELINE_BANDS:
            tally.add((*prefix, 'band', f'{low:g}-{high:g}'), error, far & (equivalent >= low) & (equivalent < high))
        sky = ~np.isfinite(truth)
        near_sky = sky & np.isfinite(depth) & (depth < 40.0)
        tally.add((*prefix, 'sky', 'near'), near_sky.astype(np.float32), sky)


def _render(first_seed: int, frames: int, estimator: DepthEstimator) -> list[Drive]:
    drives = []
    for index, (label, speed, yaw_rate) in enumerate(CONDITIONS):
        images, rights, results, poses = [], [], [], []
        frame = None
        for frame in render_drive(frames, seed=first_seed + index, camera=DRIVINGSTEREO_HALF, speed=speed,
                                  frame_rate=RATE, crossing=CrossingVehicle(), yaw_rate=yaw_rate, clear_path=True):
            sample = frame.sample
            images.append(sample.left)
            rights.append(sample.right)
            results.append(estimator.predict(sample.left, sample.right, sample.camera))
            poses.append(frame.pose)
        assert frame is not None and frame.moving is not None
        drives.append(Drive(f'{label} (seed {first_seed + index})', speed, yaw_rate, images, rights, results, poses,
                            frame.sample.depth, frame.moving))
    return drives


def _run(drive: Drive, name: str, config: MotionStereoConfig, *, noisy: bool,
         seed: int) -> tuple[TimedDepth, tuple[int, int], int]:
    """The last frame's depth over time, (refused, tried) pose refinements over the drive, and the
    bytes of past images depth from motion holds at the end."""
    over_time = _over_time(name, config)
    timed = None
    refused = tried = 0
    for image, result, motion in zip(drive.images, drive.results, _motions(drive, noisy=noisy, seed=seed), strict=True):
        timed = over_time.after(result, image, motion)
        if timed.refinement is not None:
            tried += 1
            refused += timed.refinement.motion is None
    assert timed is not None
    held = 0 if over_time.motion_stereo is None else over_time.motion_stereo.memory_bytes
    return timed, (refused, tried), held


def _print_tables(tally: Tally, drives: list[Drive], odometry: str) -> None:
    scopes = [f'[{low:g}, {high:g})' for low, high in BINS]
    for kind, note in (('dense', 'holes row-filled alike; last column: the crossing vehicle'),
                       ('published', "on the single frame's pixels"), ('away', 'beyond 3 px of a depth edge')):
        extra = ['moving'] if kind == 'dense' else []
        print(f'\n{odometry} odometry, {kind} ({note}); MAE (m), single / motion+fusion, and each method / single:\n')
        print('| drive | ' + ' | '.join(scopes + extra) + ' |\n|---|' + '---|' * (len(scopes) + len(extra)))
        for drive in drives:
            cells = []
            for scope in scopes + extra:
                single = tally.mae((drive.label, odometry, 'single', kind, scope))
                best = tally.mae((drive.label, odometry, 'motion+fusion', kind, scope))
                cells.append(f'{single:.3f} / {best:.3f}')
            print(f'| {drive.label} | ' + ' | '.join(cells) + ' |')
        for name in METHODS[1:]:
            cells = [f'{tally.ratio(("all", odometry, name, kind, scope), ("all", odometry, "single", kind, scope)):.2f}x'
                     for scope in scopes + extra]
            print(f'| all, {name} / single | ' + ' | '.join(cells) + ' |')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--first-seed', type=int, default=9_700_000)
    parser.add_argument('--frames', type=int, default=10)
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--rounds', type=int, default=15, help='timing rounds beside SGBM-128')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='a MotionStereoConfig setting (repeatable), e.g. --set angles=480')
    args = parser.parse_args()
    config = _config(args.set)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, num_threads=args.threads, min_depth=1.0,
                                               max_depth=80.0)
    drives = _render(args.first_seed, args.frames, estimator)
    tally = Tally()
    memory = 0
    for number, drive in enumerate(drives):
        single = drive.results[-1].depth
        for odometry in ('exact', 'noisy'):
            outcomes = {name: _run(drive, name, config, noisy=odometry == 'noisy', seed=number) for name in METHODS}
            runs = {name: timed for name, (timed, _, _) in outcomes.items()}
            best, refusals, held = outcomes['motion+fusion']
            # Every method's far pixels split by the same map: depth from motion's longest view's B_eq.
            baseline = None if best.motion is None else best.motion.equivalent_baseline
            for name, timed in runs.items():
                for prefix in ((drive.label, odometry, name), ('all', odometry, name)):
                    _score(tally, prefix, timed.depth, drive, single, baseline)
            memory = max(memory, held)
            print(f'{drive.label}, {odometry} odometry: depth from motion improved {best.motion_share:.1%} of the '
                  f'pixels; views (m behind) {tuple(round(view, 2) for view in best.motion.views) if best.motion else ()}'
                  f'; median B_eq beyond 40 m {best.median_equivalent_baseline():.2f} m; refused pose refinements '
                  f'{refusals[0]} of {refusals[1]}')
    print(f'\n{len(drives)} drives of {args.frames} frames at {RATE:g} Hz, {DRIVINGSTEREO_HALF.width}x'
          f'{DRIVINGSTEREO_HALF.height}, 1-80 m, the last frame scored; seeds from {args.first_seed}')
    for odometry in ('exact', 'noisy'):
        _print_tables(tally, drives, odometry)
        print(f'\n{odometry} odometry, beyond 40 m by equivalent baseline (dense MAE, single / motion+fusion):\n')
        print('| B_eq band (m) | pixels | single | motion+fusion | ratio |\n|---|---|---|---|---|')
        for low, high in BASELINE_BANDS:
            band = f'{low:g}-{high:g}'
            count = tally.sums.get(('all', odometry, 'single', 'band', band), [0.0, 0.0])[1]
            single_mae = tally.mae(('all', odometry, 'single', 'band', band))
            best = tally.mae(('all', odometry, 'motion+fusion', 'band', band))
            print(f'| {band} | {count:.0f} | {single_mae:.3f} | {best:.3f} | {best / single_mae:.2f}x |')
        print(f'\n{odometry} odometry, sky phantoms (sky pixels published nearer than 40 m): '
              + ', '.join(f'{name} {tally.mae(("all", odometry, name, "sky", "near")):.2%}' for name in METHODS))
    # Time: the step (depth from motion + the filter) on the 10 m/s drive, beside SGBM-128.
    drive = drives[1]
    grey = [[cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for image in pair] for pair in zip(drive.images, drive.rights, strict=True)]
    window = SearchWindow(0, 128, DRIVINGSTEREO_HALF.width)
    step_times: list[float] = []
    sgbm_times: list[float] = []
    motions = list(_motions(drive, noisy=False, seed=0))
    for _ in range(max(1, args.rounds // len(drive.images) + 1)):
        over_time = _over_time('motion+fusion', config)
        for index, (image, result, motion) in enumerate(zip(drive.images, drive.results, motions, strict=True)):
            started = time.perf_counter()
            over_time.after(result, image, motion)
            if index >= 2:     # with two past views to match
                step_times.append(time.perf_counter() - started)
            started = time.perf_counter()
            sgbm_disparity(grey[index][0], grey[index][1], window, pad=False)
            sgbm_times.append(time.perf_counter() - started)
    step, reference = statistics.median(step_times), statistics.median(sgbm_times)
    print(f'\nstep (depth from motion + the filter): {1000 * step:.0f} ms median, SGBM-128 {1000 * reference:.0f} ms: '
          f'{step / reference:.2f}x ({args.threads} threads); the past images depth from motion holds: '
          f'{memory / 2 ** 20:.1f} MiB')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

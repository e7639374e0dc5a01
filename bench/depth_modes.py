"""The depth modes side by side: time against OpenCV SGBM-128, and error on the held-out sets.

    python -m bench.depth_modes --aloe /path/to/opencv/samples/data --threads 2
    python -m bench.depth_modes --sets motorcycle road-7100000 road-7200000   # selection (the choice)
    python -m bench.depth_modes --rounds 15 --sets                             # time only

Time: each mode's ``predict`` (``DepthEstimator.from_checkpoint(..., depth_mode=...)``, hints and
post-processing included) and the strongest SGBM, interleaved round after round with SGBM-128
(OpenCV SGBM 3-way, grey, 128 disparities, unpadded: the unit the speed goals are stated in) on
one rendered 881x400 pair, 1-80 m; medians, and their ratios to SGBM-128's. Error: ``bench/heldout.py``'s
table per set (on SGBM px, + fill, dense, share, sky phantoms) with each mode as a method, then one
summary row per mode over all the sets' frames.
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import torch

from bench.heldout import HELD_OUT, SELECTION, Tally, goal_lines, load_set, methods_for, run_set, set_table
from bench.outside_scenes import DEFAULT_PHOTOS
from ddl_core.baselines import sgbm_depth, sgbm_disparity
from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.depth_modes import DEPTH_MODES
from ddl_core.inference import DepthEstimator
from ddl_core.search_window import SearchWindow

REFERENCE = 'SGBM-128'
STRONGEST = 'SGBM (strongest: colour, padded, 1-80 m)'


def time_modes(checkpoint: Path, *, modes: list[str], rounds: int, threads: int | None) -> dict[str, float]:
    """Median seconds per frame of SGBM-128, the strongest SGBM and each mode, interleaved."""
    sample = render_random_pair(0, DRIVINGSTEREO_HALF)
    grey = [cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for image in (sample.left, sample.right)]
    window = SearchWindow(0, 128, sample.camera.width)
    calls: dict[str, Callable[[], object]] = {
        REFERENCE: lambda: sgbm_disparity(grey[0], grey[1], window, pad=False),
        STRONGEST: lambda: sgbm_depth(sample.left, sample.right, sample.camera, min_depth=1.0, max_depth=80.0)}
    for mode in modes:
        estimator = DepthEstimator.from_checkpoint(checkpoint, depth_mode=mode, num_threads=threads,
                                                   min_depth=1.0, max_depth=80.0)
        calls[mode] = lambda estimator=estimator: estimator.predict(sample.left, sample.right, sample.camera)
    for call in calls.values():       # warm-up (twice: memory format 'auto' is not used here, but caches are)
        call()
        call()
    seconds: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(rounds):
        for name, call in calls.items():
            started = time.perf_counter()
            call()
            seconds[name].append(time.perf_counter() - started)
    return {name: statistics.median(values) for name, values in seconds.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument('--modes', nargs='+', default=list(DEPTH_MODES), choices=list(DEPTH_MODES))
    parser.add_argument('--sets', nargs='*', default=list(HELD_OUT), help=f'selection: {SELECTION}; held out: {HELD_OUT}')
    parser.add_argument('--aloe', type=Path, default=None, help='folder with aloeL.jpg, aloeR.jpg, aloeGT.png')
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--rounds', type=int, default=9, help='interleaved timing rounds (0: no timing)')
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    if args.rounds:
        medians = time_modes(args.checkpoint, modes=args.modes, rounds=args.rounds, threads=args.threads)
        print(f'881x400, {args.threads} threads, median of {args.rounds} interleaved rounds\n')
        print('| method | ms/frame | x SGBM-128 |\n|---|---|---|')
        for name, median in medians.items():
            print(f'| {name} | {1000 * median:.0f} | {median / medians[REFERENCE]:.2f} |')
        print(flush=True)
    totals = {name: Tally() for name in ['SGBM', *args.modes]}
    goals = ['| set | goal 1 | goal 2 (reported) | density | sky |', '|---|---|---|---|---|']
    for name in args.sets:
        scene_set = load_set(name, aloe=args.aloe, photos=args.photos)
        role = 'selection' if name in SELECTION else 'held out'
        methods = methods_for(args.checkpoint, scene_set.depth_range, threads=args.threads, with_default=False,
                              variants=[(mode, {'depth_mode': mode}) for mode in args.modes])
        overall, bins, ms = run_set(scene_set, methods)
        print(set_table(scene_set, overall, ms).replace('### ', f'### [{role}] ', 1) + '\n', flush=True)
        for method, tally in overall.items():
            for key, value in tally.sums.items():
                totals[method].add(key, value)
        for mode in args.modes:
            goals += goal_lines(f'{name} [{role}] {mode}', scene_set, overall, bins, mode)
    if args.sets:
        print('All the sets\' frames together (sums over the sets, so larger depths weigh more):\n')
        print('| method | on SGBM px | + fill | dense | share of SGBM px | sky < 40 m (road) |\n|---|---|---|---|---|---|')
        for method, tally in totals.items():
            sky = f'{tally.ratio("sky_near", "sky"):.1%}' if tally.sums['sky'] else ''
            print(f'| {method} | {tally.ratio("miss", "miss_sgbm"):.2f} | {tally.ratio("filled", "miss_sgbm"):.2f} | '
                  f'{tally.ratio("dense", "dense_sgbm"):.2f} | {tally.ratio("published", "sgbm_px"):.3f} | {sky} |')
        print('\nPer set (the any-camera goals):\n\n' + '\n'.join(goals))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

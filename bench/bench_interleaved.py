"""Speed of checkpoints and estimator options against OpenCV SGBM, interleaved in one process.

    python bench/bench_interleaved.py --checkpoint ddl_core/weights/ddlnet_fast.pt [more.pt ...] --rounds 15

``bench_inference.py`` runs each method in its own process (for its peak memory); on a machine whose
speed drifts that compares methods measured minutes apart. This one times every method once per
round, round after round, on one rendered 881x400 pair, so drift hits all alike; ratios are of
medians to SGBM-128's. Variants per checkpoint: the network alone, with the node's default texture
test, and with that plus the sub-pixel refinement (``subpixel_radius`` 3).
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import torch

from ddl_core.baselines import sgbm_depth
from ddl_core.checkpoint import load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.inference import NODE_DEFAULTS, PRECISE_SUBPIXEL_RADIUS, DepthEstimator


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, nargs='+', default=[Path('ddl_core/weights/ddlnet_fast.pt')])
    parser.add_argument('--rounds', type=int, default=15)
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    sample = render_random_pair(0, DRIVINGSTEREO_HALF)
    methods: dict[str, Callable[[], object]] = {
        'OpenCV SGBM 3-way, 128 disp.': lambda: sgbm_depth(sample.left, sample.right, sample.camera, num_disparities=128)}
    variants = (('network', {}), ('+ texture test', dict(NODE_DEFAULTS)),
                ('+ texture test + sub-pixel 3 px', {**NODE_DEFAULTS, 'subpixel_radius': PRECISE_SUBPIXEL_RADIUS}))
    for path in args.checkpoint:
        model, _ = load_checkpoint(path)
        for label, options in variants:
            estimator = DepthEstimator(model, **options)  # type: ignore[arg-type]
            methods[f'`{path}` {label}'] = lambda estimator=estimator: estimator.predict(
                sample.left, sample.right, sample.camera)
    for call in methods.values():       # warm-up
        call()
    times: dict[str, list[float]] = {name: [] for name in methods}
    for _ in range(args.rounds):
        for name, call in methods.items():
            started = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - started)
    reference = statistics.median(times['OpenCV SGBM 3-way, 128 disp.'])
    print(f'881x400, {args.threads} threads, median of {args.rounds} interleaved rounds')
    print('| method | ms/frame | x SGBM-128 |')
    print('|---|---|---|')
    for name, values in times.items():
        median = statistics.median(values)
        print(f'| {name} | {1000 * median:.0f} | {median / reference:.1f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""Speed of checkpoints and estimator options against OpenCV SGBM, interleaved in one process.

    python -m bench.bench_interleaved --checkpoint ddl_core/weights/ddlnet_fast.pt [more.pt ...] --rounds 15

``bench_inference.py`` runs each method in its own process (for its peak memory); on a machine whose
speed drifts that compares methods measured minutes apart. This one times every method once per
round, round after round, on one rendered 881x400 pair, so drift hits all alike; ratios are of
medians to SGBM-128's: OpenCV SGBM 3-way on the grey images, 128 disparities, unpadded (the unit
the speed budget has always been stated in). The strongest SGBM (colour, left-padded, reaching 1 m)
is timed beside it. Variants per checkpoint: the network alone, with the node's default texture
test, with that plus the sub-pixel refinement (``subpixel_radius`` 3), with SGBM hints
(``guidance: sgbm``) matched at half and at full size (banded, the default, and unbanded), hint
computation included, and the node's defaults as they are (also with one SGBM phase,
``hint_phases: 1``, and at ``input_scale`` 0.5).
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import torch

from ddl_core.baselines import sgbm_depth, sgbm_disparity
from ddl_core.checkpoint import load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.guidance import sgbm_hints
from ddl_core.inference import NODE_DEFAULTS, PRECISE_SUBPIXEL_RADIUS, DepthEstimator
from ddl_core.postprocess import PostProcessing
from ddl_core.search_window import SearchWindow, search_window

REFERENCE = 'OpenCV SGBM 3-way, grey, 128 disp. (SGBM-128)'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, nargs='+', default=[Path('ddl_core/weights/ddlnet_fast.pt')])
    parser.add_argument('--rounds', type=int, default=15)
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    sample = render_random_pair(0, DRIVINGSTEREO_HALF)
    grey = [cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for image in (sample.left, sample.right)]
    reach = search_window(sample.camera, min_depth=1.0, max_depth=80.0).num_disparities
    reference_window = SearchWindow(0, 128, sample.camera.width)
    phases = PostProcessing().hint_phases
    methods: dict[str, Callable[[], object]] = {
        REFERENCE: lambda: sgbm_disparity(grey[0], grey[1], reference_window, pad=False),
        f'OpenCV SGBM 3-way, colour, padded, {reach} disp. (1-80 m)':
            lambda: sgbm_depth(sample.left, sample.right, sample.camera, min_depth=1.0, max_depth=80.0),
        f'the default\'s SGBM hints alone (banded: 128 disp. at full size, the rest at half; {phases} phases; smoothed)':
            lambda: sgbm_hints(sample.left, sample.right, sample.camera, min_depth=1.0, max_depth=80.0),
        'the default\'s SGBM hints alone, 1 phase':
            lambda: sgbm_hints(sample.left, sample.right, sample.camera, min_depth=1.0, max_depth=80.0, phases=1)}
    texture = {**NODE_DEFAULTS, 'guidance': 'none'}
    variants = (('network', {}), ('+ texture test', texture),
                ('+ texture test + sub-pixel 3 px', {**texture, 'subpixel_radius': PRECISE_SUBPIXEL_RADIUS}),
                ('+ texture test + SGBM hints (half size)', {**texture, 'guidance': 'sgbm', 'hint_scale': 0.5}),
                ('+ texture test + SGBM hints (full size, unbanded)',
                 {**texture, 'guidance': 'sgbm', 'hint_scale': 1.0, 'hint_full_size_disparities': 0}),
                ('+ texture test + SGBM hints (full size)', {**texture, 'guidance': 'sgbm', 'hint_scale': 1.0}))
    for path in args.checkpoint:
        model, _ = load_checkpoint(path)
        for label, options in variants:
            estimator = DepthEstimator(model, post=PostProcessing.bare(), **options)  # type: ignore[arg-type]
            methods[f'`{path}` {label}'] = lambda estimator=estimator: estimator.predict(
                sample.left, sample.right, sample.camera)
        for label, scale, count in (('the node\'s default', 1.0, phases), ('the node\'s default, 1 phase', 1.0, 1),
                                    ('the node\'s default at input_scale 0.5', 0.5, phases)):
            estimator = DepthEstimator(model, input_scale=scale, hint_phases=count)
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
    reference = statistics.median(times[REFERENCE])
    print(f'881x400, {args.threads} threads, median of {args.rounds} interleaved rounds')
    print('| method | ms/frame | x SGBM-128 |')
    print('|---|---|---|')
    for name, values in times.items():
        median = statistics.median(values)
        print(f'| {name} | {1000 * median:.0f} | {median / reference:.1f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

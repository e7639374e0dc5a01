"""Test-time adaptation on unlabeled pairs, scored with ground truth it never sees.

Adapts a checkpoint with ``ddl_core.adaptation`` (SGBM proxy labels, optionally photometric and
smoothness terms) on the frames themselves, for a CPU-time budget, then scores before / after
against SGBM and SGBM + fill (``bench/accuracy.py``'s columns):

* ``motorcycle``: the real Middlebury Motorcycle pair (scikit-image), adapted on itself;
* ``road``: outside-rendered road scenes (``bench/outside_scenes.py``) seen by another camera than
  the training's (672x376, f 500 px, B 12 cm: a compact stereo camera; range 1-40 m), adapted on
  their pairs.

    python -m bench.adapt --minutes 5 --set motorcycle
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from bench.accuracy import motorcycle_frames, score_frames, table
from bench.outside_scenes import DEFAULT_PHOTOS, outside_road_frames
from ddl_core.adaptation import AdaptConfig, Adapter, sgbm_proxy
from ddl_core.baselines import sgbm_depth
from ddl_core.checkpoint import load_checkpoint
from ddl_core.geometry import StereoCamera
from ddl_core.inference import NODE_DEFAULTS, DepthEstimator
from ddl_core.postprocess import PostProcessing


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=Path('ddl_core/weights/ddlnet_fast.pt'))
    parser.add_argument('--set', choices=('motorcycle', 'road'), default='motorcycle')
    parser.add_argument('--road', type=int, default=3, help='road scenes (set road)')
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS, help='photos for the road scenes')
    parser.add_argument('--minutes', type=float, default=5.0)
    parser.add_argument('--max-steps', type=int, default=0)
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--proxy', type=float, default=1.0)
    parser.add_argument('--photometric', type=float, default=0.0)
    parser.add_argument('--smoothness', type=float, default=0.0)
    parser.add_argument('--lr', type=float, default=2e-4)
    parser.add_argument('--crop', type=int, nargs=2, default=(256, 512))
    parser.add_argument('--node-defaults', action='store_true',
                        help="score before and after with the node's default texture test")
    parser.add_argument('--subpixel-radius', type=int, default=0, help='and with the sub-pixel refinement (px)')
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.set == 'motorcycle':
        frames, (low, high) = motorcycle_frames(), (1.5, 6.0)
    else:
        compact = StereoCamera(fx=500.0, fy=500.0, cx_left=335.5, cx_right=335.5, cy=187.5, baseline=0.12,
                               width=672, height=376)
        frames, (low, high) = outside_road_frames(args.road, camera=compact, photos=args.photos), (1.0, 40.0)
    model, _ = load_checkpoint(args.checkpoint)
    options: dict[str, float] = dict(NODE_DEFAULTS) if args.node_defaults else {}
    if args.subpixel_radius:
        options['subpixel_radius'] = args.subpixel_radius
    before = DepthEstimator(model, min_depth=low, max_depth=high, post=PostProcessing.bare(), **options)
    config = AdaptConfig(proxy_weight=args.proxy, photometric_weight=args.photometric,
                         smoothness_weight=args.smoothness, lr=args.lr, crop=tuple(args.crop),
                         min_depth=low, max_depth=high)
    adapter = Adapter(model, config)
    proxies = [sgbm_proxy(left, right, camera, min_depth=low, max_depth=high) if args.proxy > 0 else None
               for left, right, _, camera in frames]
    started = time.process_time()
    wall = time.perf_counter()
    while time.process_time() - started < args.minutes * 60 * args.threads and (
            not args.max_steps or adapter.steps < args.max_steps):
        index = adapter.steps % len(frames)
        left, right, _, camera = frames[index]
        losses = adapter.step(left, right, camera, proxies[index])
        if adapter.steps % 25 == 0:
            print(f'step {adapter.steps}: loss {losses.total:.4f} (proxy {losses.proxy:.4f}, photometric '
                  f'{losses.photometric:.4f}, smoothness {losses.smoothness:.4f})', flush=True)
    cpu_minutes = (time.process_time() - started) / 60
    after = DepthEstimator(model, min_depth=low, max_depth=high, post=PostProcessing.bare(), **options)

    def sgbm(left: np.ndarray, right: np.ndarray, camera, index: int) -> np.ndarray:  # type: ignore[no-untyped-def]
        return sgbm_depth(left, right, camera, min_depth=low, max_depth=high)
    methods = {'SGBM': sgbm,
               'before adaptation': lambda left, right, camera, index: before.predict(left, right, camera).depth,
               f'after {adapter.steps} steps': lambda left, right, camera, index: after.predict(left, right, camera).depth}
    scores, seconds = score_frames(frames, methods, reference='SGBM', gt_range=(max(low, 1.0), high))
    print(table(f'{args.set}: adapted on its own unlabeled frames, {adapter.steps} steps, {cpu_minutes:.1f} CPU '
                f'min ({(time.perf_counter() - wall) / 60:.1f} min wall, {args.threads} threads); losses: proxy '
                f'{args.proxy:g}, photometric {args.photometric:g}, smoothness {args.smoothness:g}; lr {args.lr:g}; '
                f'rollbacks {adapter.rollbacks}; scored with {options or "no tests"}',
                scores, seconds, len(frames), far=False))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""How precise can window matching be on the road scenes? An oracle's floor next to SGBM.

Starting from the *true* disparity, each pixel takes the offset in [-1, 1] px (0.05 px steps, bicubic
warps of the right image) that minimises the offset-invariant SSD over a ``--window`` square of the
three colour channels. This is a floor for any matcher that compares windows (SGBM, ZNCC, a
network's features at full resolution): it never picks the wrong surface, and what it still gets
wrong is what the images do not say (texture aliasing in the renders, slanted surfaces under a
fronto-parallel window). Printed beside SGBM's matches (in range, smoothed as the node's hints are)
and SGBM + the background fill, dense and beyond 40 m.

    python -m bench.matching_floor --road 8 --road-seed 7100000
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from bench.accuracy import Scores
from bench.outside_scenes import DEFAULT_PHOTOS, outside_road_frames
from ddl_core.guidance import sgbm_hints
from ddl_core.postprocess import PostProcessing


def oracle_matches(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, *, window: int,
                   reach: float = 1.0, step: float = 0.05) -> np.ndarray:
    """Per pixel, the true ``disparity`` (NaN = none) moved to its best offset within +-``reach`` px."""
    height, width = disparity.shape
    columns = np.broadcast_to(np.arange(width, dtype=np.float32), (height, width))
    rows = np.ascontiguousarray(np.broadcast_to(np.arange(height, dtype=np.float32)[:, None], (height, width)))
    base = np.nan_to_num(disparity).astype(np.float32)
    left_f, right_f = left.astype(np.float32), right.astype(np.float32)
    offsets = np.arange(-reach, reach + step / 2, step, dtype=np.float32)
    best_cost = np.full((height, width), np.inf, np.float32)
    best = np.zeros((height, width), np.float32)
    for offset in offsets:
        map_x = np.ascontiguousarray(columns - base - offset)
        warped = cv2.remap(right_f, map_x, rows, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
        difference = left_f - warped
        difference -= cv2.blur(difference, (window, window))     # offset (brightness) invariant
        cost = cv2.blur((difference ** 2).sum(axis=2), (window, window))
        better = cost < best_cost
        best_cost[better], best[better] = cost[better], offset
    return np.where(np.isfinite(disparity), disparity + best, np.nan).astype(np.float32)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--road', type=int, default=8)
    parser.add_argument('--road-seed', type=int, default=7_100_000)
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--window', type=int, default=9)
    args = parser.parse_args()
    frames = outside_road_frames(args.road, photos=args.photos, first_seed=args.road_seed)
    methods = {'oracle window matcher (from the truth)': Scores(), 'SGBM in range, smoothed': Scores()}
    for left, right, gt, camera in frames:
        truth = camera.depth_to_disparity(np.where(np.isfinite(gt), gt, np.nan))
        oracle = camera.disparity_to_depth(oracle_matches(left, right, truth, window=args.window))
        hints = sgbm_hints(left, right, camera, min_depth=1.0, max_depth=80.0,
                           smoothing=PostProcessing().hint_smoothing)
        for name, depth in zip(methods, (oracle, hints.depth), strict=True):
            methods[name].add_frame(depth, gt)
    print(f'{args.road} road scenes (seeds {args.road_seed}+), 1-80 m, window {args.window}; metres\n')
    print('| method | dense | own valid (density) | >= 40 m dense |')
    print('|---|---|---|---|')
    for name, s in methods.items():
        own = s.own.result()
        print(f'| {name} | {s.dense.result().mae:.3f} | {own.mae:.3f} ({own.density:.2f}) | {s.far_mae(s.dense):.2f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

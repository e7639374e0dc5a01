"""Depth from motion in the network's own cost volume: past left views' features warped by each depth
plane's homography and scored by the coarse stage's aggregation, added to the stereo pair's scores
(a probe with the shipped weights, not trained for it; not a method the project ships).

    python -m bench.motion_network [--first-seed 9500000] [--weights 0.5 1 2] [--planes 0] [--threads 1]

On each moving drive of ``bench.motion`` (10 frames at 10 Hz, the true motion), the last frame runs
the default ``DepthEstimator`` once as it ships (``single``) and once per weight ``w`` with the
views: for every plane d, the past view's coarse features are sampled at ``H_d = K (R + t n^T / d)
K^-1`` (n = (0, 0, 1), at the coarse features' resolution), the aggregation scores the current left
features against them as it scores the right view's, and ``w`` times those scores (less their mean
over the planes) are added to the stereo scores where the view sees the pixel at every plane. The
views are the left images 9 and 4 frames back (the longest baseline, and one about half as far),
as ``bench.motion_sweep`` and ``ddl_core.motion_stereo`` take.

Dense MAE beyond 40 m and at [20, 40) m (holes row-filled alike), per drive and over all, and the
share of the far pixels whose published depth is SGBM's own (``classical``), which the network's
cost volume does not decide.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
from ddl_core.fill import background_fill
from ddl_core.model.coarse import CoarseDepthEstimation, CoarseOutput

BACK = (0, 5)          # frame indices of the past views: 9 and 4 frames before the last (10 frames)


def plane_grids(k: np.ndarray, rotation: np.ndarray, translation: np.ndarray, depths: np.ndarray,
                height: int, width: int) -> tuple[Tensor, Tensor]:
    """grid_sample grids (D, h, w, 2) of a view at each plane depth, and where it sees the pixel at
    every plane (h, w). ``k``: the features' intrinsics; x_view = R x + t."""
    rows, columns = np.mgrid[0:height, 0:width].astype(np.float64)
    pixels = np.stack((columns.ravel(), rows.ravel(), np.ones(columns.size)))
    rays = np.linalg.inv(k) @ pixels
    grids = np.empty((len(depths), height, width, 2), np.float32)
    seen = np.ones(height * width, bool)
    for plane, depth in enumerate(depths):
        points = rotation @ (rays * depth) + translation[:, None]
        with np.errstate(divide='ignore', invalid='ignore'):
            projected = (k @ points)[:2] / points[2]
        inside = (points[2] > 0.1) & (projected[0] >= 0) & (projected[0] <= width - 1) \
            & (projected[1] >= 0) & (projected[1] <= height - 1)
        seen &= inside
        # align_corners=False: pixel centres at (i + 0.5) / n * 2 - 1.
        grids[plane, ..., 0] = ((projected[0] + 0.5) / width * 2 - 1).reshape(height, width)
        grids[plane, ..., 1] = ((projected[1] + 0.5) / height * 2 - 1).reshape(height, width)
    grids = np.nan_to_num(grids, nan=-2.0, posinf=-2.0, neginf=-2.0)
    return torch.from_numpy(grids), torch.from_numpy(seen.reshape(height, width))


class ViewedCoarse(nn.Module):
    """The coarse stage with ``views`` (past coarse features (1, C, h, w), grids, seen) added."""

    def __init__(self, base: CoarseDepthEstimation):
        super().__init__()
        self.base = base
        self.views: list[tuple[Tensor, Tensor, Tensor]] = []
        self.weight = 0.0

    def forward(self, left: Tensor, right: Tensor, plane_disparity: Tensor, plane_values: Tensor,
                output_size: tuple[int, int], hint_gaussian: Tensor | None = None) -> CoarseOutput:
        extra = None
        for features, grids, seen in self.views:
            planes = grids.shape[0]
            warped = F.grid_sample(features.expand(planes, -1, -1, -1), grids, mode='bilinear',
                                   padding_mode='zeros', align_corners=False)      # (D, C, h, w)
            scores = self.base.aggregation(left, warped.permute(1, 0, 2, 3).unsqueeze(0))  # (1, D, h, w)
            term = self.weight * (scores - scores.mean(1, keepdim=True)) * seen.to(scores.dtype)
            extra = term if extra is None else extra + term
        return self.base(left, right, plane_disparity, plane_values, output_size, hint_gaussian, view_scores=extra)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--first-seed', type=int, default=9_500_000)
    parser.add_argument('--weights', type=float, nargs='+', default=[0.5, 1.0, 2.0])
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--planes', type=int, default=0, help="plane count (0: the default mode's)")
    args = parser.parse_args()
    from bench.motion import Tally, _render
    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.inference import DepthEstimator, _network_image, as_rgb_float
    torch.set_num_threads(args.threads)
    camera = DRIVINGSTEREO_HALF
    estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, min_depth=1.0, max_depth=80.0,
                                               num_threads=args.threads, memory_format='contiguous')
    if args.planes:
        estimator.settings = estimator.with_changes(num_planes=args.planes)
    drives = [drive for drive in _render(args.first_seed, 10, estimator) if drive.speed > 0]
    model = estimator.model
    viewed = ViewedCoarse(model.coarse)
    model.coarse = viewed
    estimator._contiguous_model = None       # the probe's module is the one run
    net_camera = estimator.network_camera(camera)
    multiple = model.config.size_multiple
    padded = (-(-net_camera.height // multiple) * multiple, -(-net_camera.width // multiple) * multiple)
    planes = estimator.depth_planes(camera, estimator.settings).reshape(-1).numpy().astype(np.float64)
    tally = Tally()
    print(f'drives from seed {args.first_seed}, last frame; dense MAE (m) beyond 40 m and at [20, 40) m')
    for drive in drives:
        truth = drive.truth
        far = np.isfinite(truth) & (truth >= 40.0) & (truth < 80.0)
        middle = np.isfinite(truth) & (truth >= 20.0) & (truth < 40.0)
        views = []
        for back in BACK:
            image = _network_image(as_rgb_float(drive.images[back]), camera, net_camera)[None]
            image = F.pad(image, (0, padded[1] - image.shape[-1], 0, padded[0] - image.shape[-2]), mode='replicate')
            with torch.inference_mode():
                features = model.features((image - model.mean) / model.std)[0]
            height, width = features.shape[-2:]
            ratio = width / padded[1]
            k = np.array([[net_camera.fx * ratio, 0.0, (net_camera.cx_left + 0.5) * ratio - 0.5],
                          [0.0, net_camera.fy * ratio, (net_camera.cy + 0.5) * ratio - 0.5], [0.0, 0.0, 1.0]])
            relative = np.linalg.inv(drive.poses[back]) @ drive.poses[-1]
            grids, seen = plane_grids(k, relative[:3, :3], relative[:3, 3], planes, height, width)
            views.append((features, grids, seen))
        line = []
        for weight in [0.0, *args.weights]:
            viewed.views, viewed.weight = (views if weight > 0 else []), weight
            started = time.perf_counter()
            result = estimator.predict(drive.images[-1], drive.rights[-1], camera)
            seconds = time.perf_counter() - started
            error = np.abs(np.nan_to_num(background_fill(result.depth)[0]) - truth)
            name = 'single' if weight == 0 else f'w {weight:g}'
            for prefix in (drive.label, 'all'):
                tally.add((prefix, name, 'far'), error, far)
                tally.add((prefix, name, 'middle'), error, middle)
            line.append(f'{name} {tally.mae((drive.label, name, "far")):.3f} / '
                        f'{tally.mae((drive.label, name, "middle")):.3f} ({seconds:.1f} s)')
            if weight == 0 and result.classical is not None and far.any():
                line.append(f'classical at {result.classical[far].mean():.0%} of the far pixels')
        print(f'- {drive.label}: ' + '; '.join(line), flush=True)
    print('\nall moving drives, with the views / single: ' + ', '.join(
        f'w {weight:g}: beyond 40 m {tally.ratio(("all", f"w {weight:g}", "far"), ("all", "single", "far")):.2f}x, '
        f'[20, 40) m {tally.ratio(("all", f"w {weight:g}", "middle"), ("all", "single", "middle")):.2f}x'
        for weight in args.weights))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

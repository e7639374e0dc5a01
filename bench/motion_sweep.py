"""Depth from motion's headroom: what an ideal matcher would give, and what a joint multi-view plane
sweep gives, beyond 40 m on bench.motion's drives (a probe, not a method the project ships).

    python -m bench.motion_sweep [--first-seed 9500000]     # about 5 min on 2 cores

On each drive's last frame (``bench.motion``'s drives and single-frame results, 10 frames at 10 Hz):

- **ideal**: per far pixel, the error a matcher with ``--sigma-px`` (0.25 px) of noise and no gross
  error would have on the oldest view's equivalent baseline (``0.8 Z^2 sigma / (f B_eq)``, the
  mean absolute error of a Gaussian), and the better of it and the single frame's actual error: the
  bound of any per-pixel choice between them;
- **sweep**: one cost volume over 256 planes uniform in inverse depth (12-300 m) from the stereo
  right image and two past left images (9 and 4 frames back), each warped by its plane homography
  ``K (R + t n^T / d) K^-1``; census 5x5 Hamming costs, per plane the mean of the better half of
  the views that see the pixel (occlusion: a view that does not see it is outvoted), 8-path SGM
  (P1 4, P2 96 scaled down at intensity edges), winner-take-all with a parabola; its depth taken
  where stereo says 20 m or more, the two differ by more than 6 %, the sweep's best cost is below
  0.9 of its best outside +-2 planes, and the oldest view's B_eq is at least stereo's 0.54 m.

Dense MAE (holes row-filled alike) beyond 40 m and at [20, 40) m, per drive and over all, single
frame against the sweep's choice.
"""
from __future__ import annotations

import argparse
import time

import cv2
import numba
import numpy as np

from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
from ddl_core.fill import background_fill

PLANES = 256
NEAR, FAR = 12.0, 300.0
PATHS = np.array([[0, 1], [0, -1], [1, 0], [-1, 0], [1, 1], [1, -1], [-1, 1], [-1, -1]], np.int64)


@numba.njit(cache=True)
def _census(image):  # type: ignore[no-untyped-def]
    height, width = image.shape
    codes = np.zeros((height, width), np.uint32)
    for y in range(2, height - 2):
        for x in range(2, width - 2):
            centre, code = image[y, x], np.uint32(0)
            for dy in range(-2, 3):
                for dx in range(-2, 3):
                    if dy != 0 or dx != 0:
                        code = (code << np.uint32(1)) | np.uint32(image[y + dy, x + dx] < centre)
            codes[y, x] = code
    return codes


@numba.njit(cache=True)
def _hamming(current, warped, seen, costs, plane):  # type: ignore[no-untyped-def]
    height, width = current.shape
    for y in range(height):
        for x in range(width):
            if not seen[y, x]:
                costs[y, x, plane] = -1.0
                continue
            bits, count = current[y, x] ^ warped[y, x], 0
            while bits:
                bits &= bits - np.uint32(1)
                count += 1
            costs[y, x, plane] = count


@numba.njit(cache=True)
def _better_half(view_costs, unseen):  # type: ignore[no-untyped-def]
    views, height, width, planes = view_costs.shape
    out = np.empty((height, width, planes), np.float32)
    seen = np.empty(views, np.float32)
    for y in range(height):
        for x in range(width):
            for d in range(planes):
                n = 0
                for v in range(views):
                    if view_costs[v, y, x, d] >= 0:
                        seen[n] = view_costs[v, y, x, d]
                        n += 1
                if n == 0:
                    out[y, x, d] = unseen
                    continue
                ordered = np.sort(seen[:n])
                keep = (n + 1) // 2
                out[y, x, d] = ordered[:keep].sum() / keep
    return out


@numba.njit(cache=True)
def _sgm(costs, grey, p1, p2, paths):  # type: ignore[no-untyped-def]
    height, width, planes = costs.shape
    total = np.zeros((height, width, planes), np.float32)
    here = np.empty(planes, np.float32)
    before = np.empty(planes, np.float32)
    for k in range(paths.shape[0]):
        dy, dx = paths[k, 0], paths[k, 1]
        for y0 in range(height):
            for x0 in range(width):
                if 0 <= y0 - dy < height and 0 <= x0 - dx < width:
                    continue        # not where a path starts
                y, x, first = y0, x0, True
                while 0 <= y < height and 0 <= x < width:
                    if first:
                        here[:] = costs[y, x]
                        first = False
                    else:
                        lowest = before.min()
                        jump = max(p2 / (1.0 + abs(grey[y, x] - grey[y - dy, x - dx]) / 8.0), p1 + 1.0)
                        for d in range(planes):
                            best = before[d]
                            if d > 0 and before[d - 1] + p1 < best:
                                best = before[d - 1] + p1
                            if d < planes - 1 and before[d + 1] + p1 < best:
                                best = before[d + 1] + p1
                            best = min(best, lowest + jump)
                            here[d] = costs[y, x, d] + best - lowest
                    total[y, x] += here
                    before[:] = here
                    y += dy
                    x += dx
    return total


@numba.njit(cache=True)
def _winner(total):  # type: ignore[no-untyped-def]
    height, width, planes = total.shape
    index = np.zeros((height, width), np.float32)
    ratio = np.ones((height, width), np.float32)
    for y in range(height):
        for x in range(width):
            best = 0
            for d in range(1, planes):
                if total[y, x, d] < total[y, x, best]:
                    best = d
            sub = float(best)
            if 0 < best < planes - 1:
                a, b, c = total[y, x, best - 1], total[y, x, best], total[y, x, best + 1]
                if a - 2 * b + c > 0:
                    sub = best + 0.5 * (a - c) / (a - 2 * b + c)
            other = np.inf
            for d in range(planes):
                if abs(d - best) > 2 and total[y, x, d] < other:
                    other = total[y, x, d]
            index[y, x] = sub
            ratio[y, x] = total[y, x, best] / max(other, 1e-6)
    return index, ratio


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)


def sweep(current: np.ndarray, views: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
          k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(depth, ratio) of ``current`` from ``views`` (image, K, R, t with x_view = R x + t)."""
    height, width = current.shape[:2]
    grey = _grey(current)
    codes = _census(grey)
    inverse = np.linspace(1.0 / FAR, 1.0 / NEAR, PLANES)
    view_costs = np.empty((len(views), height, width, PLANES), np.float32)
    whole = np.full((height, width), 255, np.uint8)
    normal = np.array([0.0, 0.0, 1.0])
    for v, (image, k_view, rotation, translation) in enumerate(views):
        view_grey = _grey(image)
        for plane, q in enumerate(inverse):
            homography = k_view @ (rotation + np.outer(translation, normal) * q) @ np.linalg.inv(k)
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            warped = cv2.warpPerspective(view_grey, homography, (width, height), flags=flags,
                                         borderMode=cv2.BORDER_REPLICATE)
            seen = cv2.warpPerspective(whole, homography, (width, height), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
            seen = cv2.erode(seen, np.ones((5, 5), np.uint8)) > 0
            _hamming(codes, _census(warped), seen, view_costs[v], plane)
    total = _sgm(_better_half(view_costs, 12.0), grey, 4.0, 96.0, PATHS)
    index, ratio = _winner(total)
    return (1.0 / np.interp(index, np.arange(PLANES), inverse)).astype(np.float32), ratio


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--first-seed', type=int, default=9_500_000)
    parser.add_argument('--sigma-px', type=float, default=0.25)
    args = parser.parse_args()
    from bench.motion import Tally, _render
    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.inference import DepthEstimator
    camera = DRIVINGSTEREO_HALF
    estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, min_depth=1.0, max_depth=80.0)
    drives = [drive for drive in _render(args.first_seed, 10, estimator) if drive.speed > 0]
    k = camera.projection_left()[:, :3].astype(np.float64)
    k_right = k.copy()
    k_right[0, 2] = camera.cx_right
    rows, columns = np.mgrid[0:camera.height, 0:camera.width]
    tally = Tally()

    print(f'drives from seed {args.first_seed}, last frame; dense MAE (m), single -> ...')
    for drive in drives:
        started = time.perf_counter()
        views = [(drive.rights[-1], k_right, np.eye(3), np.array([-camera.baseline, 0.0, 0.0]))]
        for back in (0, 5):
            relative = np.linalg.inv(drive.poses[back]) @ drive.poses[-1]
            views.append((drive.images[back], k, relative[:3, :3], relative[:3, 3]))
        depth, ratio = sweep(drive.images[-1], views, k)
        single, truth = drive.results[-1].depth, drive.truth
        relative = np.linalg.inv(drive.poses[0]) @ drive.poses[-1]
        centre = -relative[:3, :3].T @ relative[:3, 3]           # the oldest camera in the current frame
        epipole = (camera.fx * centre[0] / centre[2] + camera.cx_left, camera.fy * centre[1] / centre[2] + camera.cy)
        equivalent = np.hypot(columns - epipole[0], rows - epipole[1]) * -centre[2] / camera.fx
        with np.errstate(invalid='ignore'):
            take = (np.isfinite(single) & (single >= 20.0) & np.isfinite(depth) & (depth <= 80.0)
                    & (np.abs(depth - single) > 0.06 * single) & (ratio < 0.9) & (equivalent >= camera.baseline))
        chosen = np.where(take, depth, single).astype(np.float32)
        far = np.isfinite(truth) & (truth >= 40.0) & (truth < 80.0)
        middle = np.isfinite(truth) & (truth >= 20.0) & (truth < 40.0)
        single_error = np.abs(np.nan_to_num(background_fill(single)[0]) - truth)
        chosen_error = np.abs(np.nan_to_num(background_fill(chosen)[0]) - truth)
        ideal = 0.8 * truth ** 2 * args.sigma_px / (camera.fx * np.maximum(equivalent, 1e-6))
        for prefix in (drive.label, 'all'):
            tally.add((prefix, 'single', 'far'), single_error, far)
            tally.add((prefix, 'sweep', 'far'), chosen_error, far)
            tally.add((prefix, 'single', 'middle'), single_error, middle)
            tally.add((prefix, 'sweep', 'middle'), chosen_error, middle)
            tally.add((prefix, 'ideal or single', 'far'), np.minimum(single_error, ideal), far)
            tally.add((prefix, 'ideal alone', 'far'), ideal, far)

        def mae(method: str, scope: str, label: str = drive.label) -> float:
            return tally.mae((label, method, scope))
        print(f'- {drive.label}: beyond 40 m {mae("single", "far"):.3f} -> sweep {mae("sweep", "far"):.3f}, '
              f'ideal alone {mae("ideal alone", "far"):.3f}, ideal or single {mae("ideal or single", "far"):.3f}; '
              f'[20, 40) m {mae("single", "middle"):.3f} -> {mae("sweep", "middle"):.3f}; sweep taken at '
              f'{take.mean():.1%} of the pixels, median B_eq beyond 40 m '
              f'{np.median(equivalent[far]) if far.any() else float("nan"):.2f} m '
              f'({time.perf_counter() - started:.0f} s)', flush=True)
    print(f'\nall moving drives: beyond 40 m sweep / single '
          f'{tally.ratio(("all", "sweep", "far"), ("all", "single", "far")):.2f}x, ideal or single '
          f'{tally.ratio(("all", "ideal or single", "far"), ("all", "single", "far")):.2f}x; [20, 40) m sweep / single '
          f'{tally.ratio(("all", "sweep", "middle"), ("all", "single", "middle")):.2f}x')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

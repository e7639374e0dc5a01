"""Depth hints for guided DDL-Net: classical matches on the same pair, or external sparse depth.

A hint source gives ``Hints``: a depth map registered to the left camera (NaN where there is no
hint), a confidence in [0, 1] per pixel and the hint's own precision (metres, 1 sigma). The network
takes them into its depth planes (``ddl_core.model.guidance``); the post-processing
(``ddl_core.postprocess``) decides where a hint's own value is published.

* ``sgbm_hints``: OpenCV SGBM on the same pair (``ddl_core.baselines``), at full size (the most
  precise) or smaller: at half size it costs about a third as much in the node, but its matches
  are twice as coarse (docs/benchmarks.md, "Speed").
* ``depth_hints``: an external depth image (e.g. a LiDAR projected into the left camera).
* ``points_to_hints``: points in the left camera's optical frame, projected and z-buffered.
* ``lidar_like_hints``: scan-line samples of a ground-truth depth map with noise and dropout,
  for training and benchmarks.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.baselines import banded_sgbm_disparity, sgbm_matches, smooth_disparity
from ddl_core.geometry import StereoCamera
from ddl_core.search_window import search_window

__all__ = ['GUIDANCE_MODES', 'RANGE_TOLERANCE', 'SGBM_DISPARITY_SIGMA', 'Hints', 'depth_hints',
           'fuse_hints', 'lidar_like_hints', 'merge_hints', 'points_to_hints', 'sgbm_hints']

FloatMap = npt.NDArray[np.float32]

#: Where hints come from: ``auto`` (SGBM for a guided checkpoint, none for another), none, SGBM on
#: the same pair, the caller (a topic, a LiDAR), or both (the caller's where it has one, SGBM's elsewhere).
GUIDANCE_MODES = ('auto', 'none', 'sgbm', 'topic', 'sgbm+topic')
#: SGBM's disparity error (px, 1 sigma, at the resolution it matched at) on its surviving pixels:
#: OpenCV's 1/16-px output is good to about a quarter pixel on textured surfaces.
SGBM_DISPARITY_SIGMA = 0.25
#: px of disparity beyond an end of the depth range within which an SGBM match is clamped to that
#: end instead of dropped (at the matching resolution; banded hints: at full size).
RANGE_TOLERANCE = 0.5


@dataclass(frozen=True)
class Hints:
    """Maps (H, W) float32 at the left camera's resolution."""

    depth: FloatMap        # metres along z; NaN where there is no hint
    confidence: FloatMap   # [0, 1]; 0 where there is no hint
    sigma: FloatMap        # the hint's own depth error, metres (1 sigma); inf where there is none
    #: SGBM hints: SGBM's own answers inside the range (metres, NaN where it gave none), also where
    #: the hints' further tests (phases, the band's support) rejected them; not given to the
    #: network: the post-processing checks the network's depth against them. None otherwise.
    classical: FloatMap | None = None

    def __post_init__(self) -> None:
        shapes = {self.depth.shape, self.confidence.shape, self.sigma.shape}
        if self.classical is not None:
            shapes.add(self.classical.shape)
        if len(shapes) != 1 or self.depth.ndim != 2:
            raise ValueError(f'hint maps must be (H, W) of one size, got {sorted(shapes)}')

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        return np.isfinite(self.depth) & (self.confidence > 0)

    @property
    def density(self) -> float:
        """The share of pixels with a hint."""
        return float(self.valid.mean()) if self.depth.size else 0.0

    def resized(self, width: int, height: int) -> Hints:
        """The hints at another image size (nearest neighbour: no depth mixed across edges)."""
        if (width, height) == (self.depth.shape[1], self.depth.shape[0]):
            return self
        def resize(m: FloatMap) -> FloatMap:
            return np.asarray(cv2.resize(m, (width, height), interpolation=cv2.INTER_NEAREST), np.float32)
        return Hints(depth=resize(self.depth), confidence=resize(self.confidence), sigma=resize(self.sigma),
                     classical=None if self.classical is None else resize(self.classical))

    def scattered(self, width: int, height: int) -> Hints:
        """Sparse hints (a LiDAR's) at another image size: each hint lands on the pixel its centre falls
        in, the nearest where several do (a z-buffer); nearest-neighbour resizing would drop most
        isolated points when shrinking."""
        source_height, source_width = self.depth.shape
        if (width, height) == (source_width, source_height):
            return self
        rows, columns = np.nonzero(self.valid)
        u = np.clip(((columns + 0.5) * width / source_width).astype(np.int64), 0, width - 1)
        v = np.clip(((rows + 0.5) * height / source_height).astype(np.int64), 0, height - 1)
        target = v * width + u
        order = np.lexsort((self.depth[rows, columns], target))           # by target pixel, nearest first
        first = np.unique(target[order], return_index=True)[1]
        keep = order[first]
        maps = []
        for source, empty in ((self.depth, np.nan), (self.confidence, 0.0), (self.sigma, np.inf)):
            scattered = np.full(height * width, empty, np.float32)
            scattered[target[keep]] = source[rows[keep], columns[keep]]
            maps.append(scattered.reshape(height, width))
        return Hints(depth=maps[0], confidence=maps[1], sigma=maps[2])


def _hints(depth: npt.ArrayLike, confidence: npt.ArrayLike, sigma: npt.ArrayLike,
           classical: FloatMap | None = None) -> Hints:
    depth_map = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid='ignore'):
        valid = np.isfinite(depth_map) & (depth_map > 0)
    confidence_map = np.where(valid, np.clip(np.asarray(confidence, np.float32), 0.0, 1.0), 0.0)
    valid &= confidence_map > 0
    return Hints(depth=np.where(valid, depth_map, np.nan).astype(np.float32),
                 confidence=np.where(valid, confidence_map, 0.0).astype(np.float32),
                 sigma=np.where(valid, np.asarray(sigma, np.float32), np.inf).astype(np.float32), classical=classical)


def sgbm_hints(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera, *,
               min_depth: float, max_depth: float, scale: float = 1.0,
               max_disparities: int | None = None, smoothing: float = 3.0,
               full_size_disparities: int = 128, phases: int = 2) -> Hints:
    """SGBM's surviving matches (left-right check, uniqueness, speckle filter) within the depth range
    (those within ``RANGE_TOLERANCE`` px of disparity beyond an end clamped to it).

    ``scale`` resizes the pair first (area filter; 0.5 = half size). The search covers the range's
    window (``ddl_core.search_window.search_window``: from the far end, for any principal-point
    offset), at most ``max_disparities`` of it (a multiple of 16) from the far end. Matches within 2 px (at the
    matching resolution) of a rejected pixel get confidence 0.5: SGBM's errors cluster there
    (occlusion edges, texture edges). ``smoothing`` > 0: SGBM's disparities pass through
    ``ddl_core.baselines.smooth_disparity`` with this sigma (px at the matching resolution; 0 = off).
    ``full_size_disparities`` > 0 (at full size, where the range needs more than
    ``ddl_core.baselines.BAND_ABOVE`` times as many): SGBM matches only that many disparities at full size and the nearer part of
    the range at half size
    (``banded_sgbm_disparity``; those hints get twice the sigma); 0 = the whole range at full size.
    ``phases`` > 1: SGBM's sub-pixel bias cancelled over that many shifted matches
    (``ddl_core.baselines.sgbm_disparity``; when banded, in the full-size band only).
    The defaults are the estimator's (``PostProcessing``), so training, adaptation and the
    benchmarks make the hints the node makes.
    ``sigma`` = Z^2 / fB * SGBM_DISPARITY_SIGMA / scale.
    """
    if smoothing < 0:
        raise ValueError(f'smoothing must be >= 0 (0 = off), got {smoothing}')
    if not 0 < scale <= 1:
        raise ValueError(f'scale must be in (0, 1], got {scale}')
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise ValueError(f'sgbm_hints needs uint8 images, got {left.dtype} and {right.dtype}')
    height, width = left.shape[:2]
    if (width, height) != (camera.width, camera.height) or right.shape != left.shape:
        raise ValueError(f'images {left.shape} / {right.shape} do not match the camera ({camera.width}x{camera.height})')
    small = camera
    if scale != 1.0:
        size = (max(16, int(round(width * scale))), max(16, int(round(height * scale))))
        small = camera.resized(*size)
        left, right = (np.asarray(cv2.resize(image, size, interpolation=cv2.INTER_AREA), np.uint8)
                       for image in (left, right))
    window = search_window(small, min_depth=min_depth, max_depth=max_depth)
    if max_disparities is not None:      # the cap, from the far end: nearer depths stay unmatched
        window = window.band(max(16, max_disparities // 16 * 16))
    coarse: npt.NDArray[np.bool_] | None = None
    if scale == 1.0 and full_size_disparities > 0:       # banded where the window is wide (BAND_ABOVE)
        disparity, coarse, raw = banded_sgbm_disparity(left, right, small, min_depth=min_depth, max_depth=max_depth,
                                                       full_size_disparities=full_size_disparities, phases=phases,
                                                       window=window)
    else:
        disparity, raw = sgbm_matches(left, right, window, phases=phases)
    if smoothing:
        disparity = smooth_disparity(disparity, sigma=smoothing)
    depth = small.disparity_to_depth(disparity)
    # A match within RANGE_TOLERANCE px of disparity beyond an end of the range is that end: SGBM's
    # noise there, not a point outside (dropped, its pixel would be left to the network's guess).
    near_end, far_end = (float(small.depth_to_disparity(z)) for z in (min_depth, max_depth))

    def in_range(disparity: npt.NDArray[np.float32]) -> npt.NDArray[np.bool_]:
        with np.errstate(invalid='ignore'):
            return (np.isfinite(disparity) & (disparity - small.cx_offset > 0) & (disparity >= far_end - RANGE_TOLERANCE)
                    & (disparity <= near_end + RANGE_TOLERANCE))
    valid = in_range(disparity)
    depth = np.clip(depth, min_depth, max_depth)
    classical = np.where(in_range(raw), np.clip(small.disparity_to_depth(raw), min_depth, max_depth), np.nan)
    interior = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    confidence = np.where(interior, 1.0, 0.5) * valid
    sigma = depth * depth / small.focal_baseline * SGBM_DISPARITY_SIGMA
    if coarse is not None:
        sigma = np.where(coarse, 2.0 * sigma, sigma)
    hints = _hints(np.where(valid, depth, np.nan), confidence, sigma, classical.astype(np.float32))
    return hints.resized(width, height)


def depth_hints(depth: npt.ArrayLike, *, confidence: npt.ArrayLike | float = 1.0,
                sigma: npt.ArrayLike | float = 0.05) -> Hints:
    """Hints from a depth image registered to the left camera (metres; NaN, inf or <= 0 = none)."""
    depth_map = np.asarray(depth, dtype=np.float32)
    if depth_map.ndim != 2:
        raise ValueError(f'a hint depth image must be (H, W), got shape {depth_map.shape}')
    return _hints(depth_map, np.broadcast_to(np.asarray(confidence, np.float32), depth_map.shape),
                  np.broadcast_to(np.asarray(sigma, np.float32), depth_map.shape))


def points_to_hints(points: npt.ArrayLike, camera: StereoCamera, *, sigma: float = 0.05) -> Hints:
    """Hints from (N, 3) points x, y, z in the left camera's optical frame (x right, y down, z forward).

    Each point lands on its nearest pixel; where several do, the nearest point wins (z-buffer).
    Points behind the camera, outside the image or not finite are dropped.
    """
    xyz = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    with np.errstate(invalid='ignore', divide='ignore'):
        keep = np.isfinite(xyz).all(axis=1) & (xyz[:, 2] > 0)
        xyz = xyz[keep]
        u = np.round(camera.fx * xyz[:, 0] / xyz[:, 2] + camera.cx_left).astype(np.int64)
        v = np.round(camera.fy * xyz[:, 1] / xyz[:, 2] + camera.cy).astype(np.int64)
    inside = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    u, v, z = u[inside], v[inside], xyz[inside, 2].astype(np.float32)
    depth = np.full((camera.height, camera.width), np.inf, np.float32)
    np.minimum.at(depth, (v, u), z)
    depth[~np.isfinite(depth)] = np.nan
    return depth_hints(depth, sigma=sigma)


def lidar_like_hints(depth: npt.ArrayLike, rng: np.random.Generator, *, density: float = 0.05,
                     noise: float = 0.03, dropout: float = 0.1) -> Hints:
    """A LiDAR-like sample of a ground-truth depth map: scan lines, noise, dropout.

    Rows are chosen as a spinning LiDAR's rings would be (evenly spaced with jitter) and every
    k-th pixel along them, so that about ``density`` of the pixels carry a hint; each gets Gaussian
    noise of ``noise`` metres and ``dropout`` of them are lost (dark or specular surfaces).
    """
    truth = np.asarray(depth, dtype=np.float32)
    height, width = truth.shape
    if not 0 < density <= 1:
        raise ValueError(f'density must be in (0, 1], got {density}')
    rings = max(1, int(round(height * min(1.0, np.sqrt(density) * 1.5))))
    rows = np.unique(np.clip((np.linspace(0, height - 1, rings) + rng.uniform(-1, 1, rings)).round(), 0,
                             height - 1).astype(np.int64))
    step = max(1, int(round(len(rows) * width / (density * height * width))))
    mask = np.zeros((height, width), bool)
    mask[np.ix_(rows, np.arange(int(rng.integers(0, step)), width, step))] = True
    mask &= rng.random((height, width)) >= dropout
    with np.errstate(invalid='ignore'):
        mask &= np.isfinite(truth) & (truth > 0)
    noisy = truth + rng.normal(0.0, noise, truth.shape).astype(np.float32)
    return depth_hints(np.where(mask, np.maximum(noisy, 1e-3), np.nan), sigma=noise)


def merge_hints(primary: Hints, fallback: Hints) -> Hints:
    """``primary``'s hints where it has one (e.g. a LiDAR's), ``fallback``'s elsewhere (e.g. SGBM's)."""
    if primary.depth.shape != fallback.depth.shape:
        raise ValueError(f'hints of {primary.depth.shape} and {fallback.depth.shape} cannot be merged')
    take = primary.valid
    return Hints(depth=np.where(take, primary.depth, fallback.depth).astype(np.float32),
                 confidence=np.where(take, primary.confidence, fallback.confidence).astype(np.float32),
                 sigma=np.where(take, primary.sigma, fallback.sigma).astype(np.float32),
                 classical=fallback.classical if primary.classical is None else primary.classical)


def fuse_hints(depth: FloatMap, scale_uncertainty: FloatMap, hints: Hints, camera: StereoCamera, *,
               agreement: float) -> tuple[FloatMap, FloatMap, npt.NDArray[np.bool_]]:
    """(depth, SU, kept): the hint's value where the network's depth agrees with it within
    ``agreement`` px of disparity, and its precision as the SU there; the network's elsewhere.

    The network has seen the hints, so where it moved away from one it had a reason (a bad match
    at an occlusion edge, a repetitive texture); where it agrees, the full-resolution match is the
    more precise of the two.
    """
    with np.errstate(invalid='ignore'):
        gap = np.abs(camera.depth_to_disparity(depth) - camera.depth_to_disparity(hints.depth))
        kept = hints.valid & np.isfinite(depth) & (gap <= agreement)
    fused = np.where(kept, hints.depth, depth).astype(np.float32)
    scale = np.where(kept, hints.sigma, scale_uncertainty).astype(np.float32)
    return fused, scale, kept

"""Local sub-pixel refinement of a depth map by matching at full resolution.

The ``fast`` network estimates depth at 1/4 resolution (its cost volume at 1/8) and upsamples it;
a fraction of a pixel of disparity is metres at range (dZ = Z^2 / fB * dd). Around the network's
own disparity, this sweeps a few whole-pixel shifts of the right image at the input resolution,
scores each with zero-mean normalised cross-correlation (ZNCC: insensitive to gain and offset
between the two cameras) over a small window, and moves the disparity to the vertex of the parabola
through the best shift and its two neighbours. The network's depth stays wherever the match does
not say better: the best shift at either end of the sweep (the network is further off than the
sweep reaches, or the cost has no minimum), a weak correlation, or a flat cost (nothing to match).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.data.images import grey_levels
from ddl_core.geometry import StereoCamera

__all__ = ['SubpixelRefinement', 'refine_depth']

FloatMap = npt.NDArray[np.float32]


@dataclass(frozen=True)
class SubpixelRefinement:
    """What :func:`refine_depth` did, per pixel of the depth map."""

    depth: FloatMap                       # refined depth (metres); the input where not refined
    refined: npt.NDArray[np.bool_]        # True where the match moved the depth
    correlation: FloatMap                 # ZNCC at the best shift, [-1, 1]; NaN where no depth came in


def refine_depth(left: npt.NDArray[np.generic], right: npt.NDArray[np.generic], depth: npt.NDArray[np.floating],
                 camera: StereoCamera, *, radius: int = 3, window: int = 9, min_correlation: float = 0.6,
                 min_curvature: float = 0.02) -> SubpixelRefinement:
    """Refine ``depth`` (H, W, metres, NaN = none) of the left image by ZNCC matching.

    Shifts of -radius..radius whole pixels around the network's disparity are scored over a
    ``window`` square. The best shift, if interior, moves the disparity to its parabola vertex
    where its correlation is at least ``min_correlation`` and the cost's curvature (in 1 - ZNCC per
    px^2) at least ``min_curvature``. left/right: (H, W, 3) RGB or (H, W), any of uint8, uint16 or
    float in [0, 1].
    """
    if radius < 1:
        raise ValueError(f'radius must be >= 1 px, got {radius}')
    if window < 3 or window % 2 == 0:
        raise ValueError(f'window must be an odd number >= 3, got {window}')
    left_grey, right_grey = grey_levels(left), grey_levels(right)
    if left_grey.shape != depth.shape or right_grey.shape != depth.shape:
        raise ValueError(f'images {left_grey.shape} and depth {depth.shape} differ in size')
    height, width = depth.shape
    columns = np.arange(width, dtype=np.float32)[None, :]
    rows = np.ascontiguousarray(np.broadcast_to(np.arange(height, dtype=np.float32)[:, None], (height, width)))
    with np.errstate(invalid='ignore', divide='ignore'):
        disparity = camera.depth_to_disparity(depth).astype(np.float32)
    has_depth = np.isfinite(disparity)
    disparity = np.where(has_depth, disparity, np.float32(0.0))
    base_x = columns - disparity

    size = (window, window)
    mean_left = cv2.boxFilter(left_grey, -1, size)
    var_left = cv2.boxFilter(left_grey * left_grey, -1, size) - mean_left * mean_left
    shifts = np.arange(-radius, radius + 1, dtype=np.float32)
    costs = np.empty((len(shifts), height, width), np.float32)
    for index, shift in enumerate(shifts):
        warped = cv2.remap(right_grey, base_x - shift, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        mean_right = cv2.boxFilter(warped, -1, size)
        var_right = cv2.boxFilter(warped * warped, -1, size) - mean_right * mean_right
        covariance = cv2.boxFilter(left_grey * warped, -1, size) - mean_left * mean_right
        costs[index] = 1.0 - covariance / (np.sqrt(np.maximum(var_left * var_right, 0.0)) + np.float32(1e-3))

    # The best shift and its neighbours' costs, tracked shift by shift (np.argmin over the stack
    # and gathers cost several times as much on a CPU).
    last = len(shifts) - 1
    at = costs[0].copy()
    best = np.zeros((height, width), np.int64)
    for index in range(1, len(shifts)):
        np.less(costs[index], at, out=(better := np.empty((height, width), bool)))
        np.copyto(at, costs[index], where=better)
        best[better] = index
    interior = (best > 0) & (best < last)
    inner = np.clip(best, 1, last - 1)
    flat = inner.reshape(-1) * (height * width) + np.arange(height * width)
    before, after = (costs.reshape(-1)[flat + offset * height * width].reshape(height, width) for offset in (-1, 1))
    curvature = before + after - 2 * at
    with np.errstate(invalid='ignore', divide='ignore'):
        vertex = np.clip(0.5 * (before - after) / curvature, -0.5, 0.5)
    new_disparity = disparity + shifts[best] + vertex
    correlation = 1.0 - at
    refined = (has_depth & interior & (correlation >= min_correlation) & (curvature >= min_curvature)
               & np.isfinite(vertex) & (columns - new_disparity >= 0))
    with np.errstate(invalid='ignore', divide='ignore'):
        new_depth = camera.disparity_to_depth(new_disparity).astype(np.float32)
    refined &= np.isfinite(new_depth) & (new_depth > 0)
    return SubpixelRefinement(depth=np.where(refined, new_depth, depth).astype(np.float32), refined=refined,
                              correlation=np.where(has_depth, correlation, np.float32(np.nan)).astype(np.float32))

"""Classical reference: OpenCV semi-global matching, converted to depth with the same camera."""
from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.geometry import StereoCamera

__all__ = ['disparities_to_reach', 'sgbm_depth']


def disparities_to_reach(camera: StereoCamera, min_depth: float) -> int:
    """SGBM's numDisparities (a multiple of 16) needed to see ``min_depth`` metres."""
    return int(math.ceil(camera.focal_baseline / min_depth / 16.0)) * 16


def _grey(image: npt.NDArray[np.uint8]) -> npt.NDArray[Any]:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image


def sgbm_depth(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera, *,
               num_disparities: int = 128, block_size: int = 5) -> npt.NDArray[np.float32]:
    """Depth (m, NaN where SGBM has no match) from OpenCV StereoSGBM in 3-way mode."""
    if num_disparities % 16 or num_disparities <= 0:
        raise ValueError(f'num_disparities must be a positive multiple of 16, got {num_disparities}')
    channels = 1
    matcher = cv2.StereoSGBM.create(
        minDisparity=int(math.floor(camera.cx_offset)), numDisparities=num_disparities,
        blockSize=block_size, P1=8 * channels * block_size ** 2, P2=32 * channels * block_size ** 2,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    fixed_point = matcher.compute(_grey(left), _grey(right))      # int16, disparity * 16
    disparity = fixed_point.astype(np.float32) / 16.0
    valid = fixed_point > (matcher.getMinDisparity() - 1) * 16
    depth = camera.disparity_to_depth(np.where(valid, disparity, np.nan)).astype(np.float32)
    return depth

"""A photometric consistency check of the network's own output: the right image warped to the left
view by the predicted depth should look like the left image. Where it does not, the depth is wrong
(a bad match) or the point is hidden from the right camera (occlusion): either way, no estimate.
"""
from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.data.images import grey_levels
from ddl_core.geometry import StereoCamera

__all__ = ['photometric_error']


def photometric_error(left: npt.NDArray[np.generic], right: npt.NDArray[np.generic], depth: npt.NDArray[np.floating],
                      camera: StereoCamera, *, window: int = 5) -> npt.NDArray[np.float32]:
    """Mean |left - warped right| (grey levels 0-255) over a ``window`` square, per pixel.

    The right image is sampled at x - d(Z), d = fB / Z + cx offset (bilinear). +inf where the depth
    is not finite or the match falls outside the right image, so any threshold rejects those.
    """
    left_grey, right_grey = grey_levels(left), grey_levels(right)
    height, width = depth.shape
    columns = np.arange(width, dtype=np.float32)[None, :]
    with np.errstate(invalid='ignore', divide='ignore'):
        map_x = (columns - camera.depth_to_disparity(depth)).astype(np.float32)
    valid = np.isfinite(map_x) & (map_x >= 0) & (map_x <= width - 1)
    map_x = np.where(valid, map_x, np.float32(-1.0))
    map_y = np.broadcast_to(np.arange(height, dtype=np.float32)[:, None], (height, width))
    warped = cv2.remap(right_grey, map_x, np.ascontiguousarray(map_y), cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    difference = np.where(valid, np.abs(left_grey - warped), 0.0).astype(np.float32)
    # Mean over the window of the valid pixels only, so one out-of-view neighbour does not count as error.
    total = cv2.boxFilter(difference, -1, (window, window), normalize=False)
    count = cv2.boxFilter(valid.astype(np.float32), -1, (window, window), normalize=False)
    with np.errstate(invalid='ignore', divide='ignore'):
        mean = total / count
    return np.where(valid, mean, np.float32(np.inf)).astype(np.float32)

"""Proxy labels from a classical matcher: OpenCV SGBM's confident pixels, with a confidence weight."""
from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.baselines import sgbm_depth
from ddl_core.geometry import StereoCamera

__all__ = ['sgbm_proxy']


def sgbm_proxy(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera, *,
               min_depth: float, max_depth: float, phases: int = 2) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """(depth with NaN where there is no confident match, confidence in [0, 1]).

    SGBM runs with its left-right check (disp12MaxDiff 1), uniqueness 10 and speckle filter; kept
    pixels lie inside [min_depth, max_depth] and at least 2 px from a rejected one (SGBM's errors
    cluster at the borders of what it rejects: occlusion edges, texture edges). The confidence
    grows with local texture (gradient energy in a 5x5 window), 0 on flat areas where any match is luck.
    ``phases``: SGBM's sub-pixel bias cancelled as in the estimator's hints (``sgbm_disparity``), so
    a guided network is not taught the bias its hints no longer have.
    """
    depth = sgbm_depth(left, right, camera, min_depth=min_depth, max_depth=max_depth, phases=phases)
    # Padded (OpenCV leaves the first min + num disparities columns unmatched otherwise: all of a
    # near range's image), but no label whose match lies left of the right image: the padding's guess.
    columns = np.arange(depth.shape[1], dtype=np.float64)[None, :]
    with np.errstate(invalid='ignore'):
        valid = (np.isfinite(depth) & (depth >= min_depth) & (depth <= max_depth)
                 & (columns - camera.depth_to_disparity(depth) >= 0))
    kept = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    grey = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY) if left.ndim == 3 else left
    grey = grey.astype(np.float32) / 255.0
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    energy = cv2.boxFilter(gx * gx, -1, (5, 5))
    confidence = np.clip(np.sqrt(np.maximum(energy, 0.0)) / 0.05, 0.0, 1.0) * kept
    return np.where(kept, depth, np.nan).astype(np.float32), confidence.astype(np.float32)

"""Depth over time, the library's one entry point: each set's depth with what the camera's motion adds.

Per set, in this order:

1. the estimator's single-frame depth (``DepthEstimator.predict``);
2. depth from motion (``ddl_core.motion_stereo``): the current left image matched against the
   last frames' left images along the motion's epipolar lines, fused with stereo where they agree
   (far pixels only, where the motion's baseline beats stereo's);
3. the per-pixel filter over time (``ddl_core.temporal.TemporalFusion``): the last fused depth,
   warped by the motion, fused by inverse variance where it agrees.

Either of 2 and 3 can be left out (None). The node (``temporal.mode``) and ``bench.motion`` both
run it:

    over_time = DepthOverTime(estimator)
    timed = over_time.update(left, right, camera, motion)     # motion: ddl_core.temporal.Motion or None
    timed.depth, timed.sigma

``motion`` is the new camera relative to the previous set's (``Motion.between`` of two world
poses); None restarts the history (no motion known). A node that runs ``predict`` itself calls
``after(result, left, motion)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.geometry import StereoCamera
from ddl_core.guidance import Hints
from ddl_core.inference import DepthEstimator, DepthResult, as_rgb_float
from ddl_core.motion_stereo import MotionFused, MotionStereo, RefinedMotion
from ddl_core.temporal import FusedDepth, Motion, TemporalFusion

__all__ = ['DepthOverTime', 'TimedDepth']

FloatMap = npt.NDArray[np.float32]


@dataclass(frozen=True)
class TimedDepth:
    """One set's depth over time: maps (H, W) float32 at ``result.camera``."""

    result: DepthResult          # the set's own single-frame depth
    depth: FloatMap              # NaN where the set has none (history never fills a hole)
    sigma: FloatMap              # metres, 1 sigma
    motion: MotionFused | None   # depth from motion's part (None: not run)
    fused: FusedDepth | None     # the filter over time's part (None: not run)
    refinement: RefinedMotion | None = None   # depth from motion's refinement of this set's motion

    @property
    def motion_share(self) -> float:
        """The share of the set's depth pixels that depth from motion improved."""
        published = int(np.isfinite(self.result.depth).sum())
        return 0.0 if self.motion is None or not published else float(self.motion.improved.sum()) / published

    def median_equivalent_baseline(self, *, min_depth: float = 40.0) -> float:
        """Depth from motion's median equivalent baseline (m) over the pixels at least ``min_depth``
        away; 0 where no past view was matched."""
        if self.motion is None or self.motion.equivalent_baseline is None:
            return 0.0
        with np.errstate(invalid='ignore'):
            far = np.isfinite(self.depth) & (self.depth >= min_depth)
        values = self.motion.equivalent_baseline[far]
        return float(np.median(values)) if values.size else 0.0


def _rgb8(image: npt.NDArray[np.generic], camera: StereoCamera) -> npt.NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB of an input image at ``camera``'s size (resized where the maps are the network's)."""
    rgb: npt.NDArray[np.uint8] = np.asarray(image, np.uint8) if image.dtype == np.uint8 and image.ndim == 3 else \
        np.clip(as_rgb_float(image) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if rgb.shape[:2] != (camera.height, camera.width):
        rgb = np.asarray(cv2.resize(rgb, (camera.width, camera.height), interpolation=cv2.INTER_AREA), np.uint8)
    return np.ascontiguousarray(rgb)


class DepthOverTime:
    """The estimator's depth, depth from motion and the filter over time, with their state between sets."""

    def __init__(self, estimator: DepthEstimator | None = None, *,
                 motion_stereo: MotionStereo | None = None, fusion: TemporalFusion | None = None,
                 use_motion_stereo: bool = True, use_fusion: bool = True):
        self.estimator = estimator
        self.motion_stereo = motion_stereo if motion_stereo is not None or not use_motion_stereo else MotionStereo()
        self.fusion = fusion if fusion is not None or not use_fusion else TemporalFusion()

    def reset(self) -> None:
        """Forget every history: the next set is single-frame."""
        if self.motion_stereo is not None:
            self.motion_stereo.reset()
        if self.fusion is not None:
            self.fusion.reset()

    def update(self, left: npt.NDArray[np.generic], right: npt.NDArray[np.generic], camera: StereoCamera,
               motion: Motion | None, *, hints: Hints | npt.ArrayLike | None = None) -> TimedDepth:
        """The set's depth over time (``predict``'s inputs, and the motion since the last set)."""
        if self.estimator is None:
            raise ValueError('DepthOverTime was made without an estimator: call after(result, left, motion)')
        return self.after(self.estimator.predict(left, right, camera, hints=hints), left, motion)

    def after(self, result: DepthResult, left: npt.NDArray[np.generic], motion: Motion | None) -> TimedDepth:
        """Steps 2 and 3 for a set whose single-frame depth is ``result`` and left image ``left``."""
        depth, sigma = result.depth, result.scale_uncertainty
        depth_range = (result.min_depth, result.max_depth)
        moved, refinement = None, None
        step = motion
        if self.motion_stereo is not None:
            moved = self.motion_stereo.update(_rgb8(left, result.camera), result.camera, motion, depth=depth,
                                              sigma=sigma, depth_range=depth_range)
            depth, sigma = moved.depth, moved.sigma
            refinement = self.motion_stereo.last_refinement
            if refinement is not None:
                # The filter moves its history by the checked motion too (None where the images
                # contradict it: the history restarts rather than smear).
                step = refinement.motion
        fused = None
        if self.fusion is not None:
            fused = self.fusion.update(depth, sigma, result.camera, step, depth_range=depth_range)
            depth, sigma = fused.depth, fused.sigma
        return TimedDepth(result=result, depth=depth, sigma=sigma, motion=moved, fused=fused, refinement=refinement)

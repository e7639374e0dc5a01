"""The sub-pixel refinement on pairs with a known, fractional disparity."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.geometry import StereoCamera
from ddl_core.subpixel import refine_depth

# cx_right != cx_left, so disparity and the pixel shift differ (d = fB / Z + cx offset).
CAMERA = StereoCamera(fx=200, fy=200, cx_left=60, cx_right=57, cy=30, baseline=0.5, width=160, height=64)


def _pair(shift: float, *, plain_right_half: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A smooth random texture and the same texture seen shifted by ``shift`` px."""
    rng = np.random.default_rng(4)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (64, 260)).astype(np.float32), (0, 0), 1.5)
    columns = np.arange(160, dtype=np.float32)[None, :].repeat(64, 0) + 50
    rows = np.arange(64, dtype=np.float32)[:, None].repeat(160, 1)
    left = cv2.remap(texture, columns, rows, cv2.INTER_CUBIC)
    # The right image sees the left's pixel x at x - shift.
    right = cv2.remap(texture, columns + shift, rows, cv2.INTER_CUBIC)
    if plain_right_half:
        left[:, 80:] = 128.0
        right[:, 80:] = 128.0
    return np.clip(left, 0, 255).astype(np.uint8), np.clip(right, 0, 255).astype(np.uint8)


def _depth_for(shift: float) -> np.ndarray:
    return np.full((64, 160), CAMERA.disparity_to_depth(shift), np.float32)


def test_a_depth_off_by_a_pixel_and_a_half_is_moved_to_the_true_fractional_disparity() -> None:
    left, right = _pair(12.3)
    result = refine_depth(left, right, _depth_for(12.3 + 1.45), CAMERA, radius=3)
    inner = (slice(8, -8), slice(30, -8))          # away from the borders of the window and the view
    disparity = CAMERA.depth_to_disparity(result.depth)[inner]
    assert result.refined[inner].mean() > 0.95
    assert np.median(np.abs(disparity - 12.3)) < 0.1        # was 1.45 px off
    assert np.percentile(np.abs(disparity - 12.3), 95) < 0.25
    assert np.nanmedian(result.correlation[inner]) > 0.9


def test_plain_regions_too_far_off_and_missing_depth_are_left_alone() -> None:
    left, right = _pair(12.3, plain_right_half=True)
    depth = _depth_for(12.0)
    depth[:, 40:50] = np.nan
    result = refine_depth(left, right, depth, CAMERA, radius=3)
    assert not result.refined[:, 90:].any()                   # nothing to match on a plain wall
    assert (result.depth[:, 90:] == depth[:, 90:]).all()
    assert np.isnan(result.depth[:, 40:50]).all() and not result.refined[:, 40:50].any()
    # 5 px off with a 3 px sweep: the best shift is at the end, so the network's depth stays.
    far_off = refine_depth(left, right, _depth_for(17.3), CAMERA, radius=3)
    assert far_off.refined[8:-8, 30:70].mean() < 0.05


def test_rendered_pair_with_blurred_ground_truth_gets_closer_to_it() -> None:
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    sample = render_random_pair(5, camera)
    truth = camera.depth_to_disparity(sample.depth).astype(np.float32)
    # A coarse estimate: the true disparity at 1/4 size, bilinearly upsampled, 0.4 px too near.
    coarse = cv2.resize(cv2.resize(np.nan_to_num(truth), (110, 50), interpolation=cv2.INTER_AREA), (440, 200))
    estimate = camera.disparity_to_depth(coarse + 0.4).astype(np.float32)
    result = refine_depth(sample.left, sample.right, estimate, camera)
    valid = np.isfinite(sample.depth) & np.isfinite(estimate)
    before = np.abs(camera.depth_to_disparity(estimate) - truth)[valid]
    after = np.abs(camera.depth_to_disparity(result.depth) - truth)[valid]
    refined = result.refined[valid]
    assert refined.mean() > 0.4                    # the rest: too smooth to match, or off by more than 3 px
    assert np.median(after[refined]) < 0.5 * np.median(before[refined])
    assert after.mean() < 0.97 * before.mean()


def test_bad_options_are_refused() -> None:
    left, right = _pair(5.0)
    with pytest.raises(ValueError, match='radius'):
        refine_depth(left, right, _depth_for(5.0), CAMERA, radius=0)
    with pytest.raises(ValueError, match='window'):
        refine_depth(left, right, _depth_for(5.0), CAMERA, window=4)
    with pytest.raises(ValueError, match='differ in size'):
        refine_depth(left[:, :80], right[:, :80], _depth_for(5.0), CAMERA)


class _OffByOneAndAHalf:
    """A stand-in DepthNetwork: a constant depth 1.45 px of disparity nearer than the truth."""

    def __init__(self, depth: float):
        from ddl_core.config import preset
        self.config = preset('fast').replace(min_depth=1.0, max_depth=80.0)
        self.depth = depth

    def __call__(self, left, right, focal_baseline, cx_offset, depth_planes):  # type: ignore[no-untyped-def]
        import torch

        from ddl_core.model.ddlnet import DDLOutput
        shape = (left.shape[0], left.shape[2], left.shape[3])
        full = torch.full(shape, self.depth)
        return DDLOutput(depth=full, coarse_depth=full, scale_uncertainty=torch.ones(shape),
                         confidence=torch.ones(shape))


def test_estimator_option_refines_the_networks_depth() -> None:
    from ddl_core.inference import DepthEstimator

    left, right = _pair(12.3)
    network = _OffByOneAndAHalf(float(CAMERA.disparity_to_depth(12.3 + 1.45)))
    plain = DepthEstimator(network).predict(left, right, CAMERA)  # type: ignore[arg-type]
    refined = DepthEstimator(network, subpixel_radius=3).predict(left, right, CAMERA)  # type: ignore[arg-type]
    inner = (slice(8, -8), slice(30, -8))
    assert np.allclose(CAMERA.depth_to_disparity(plain.depth[inner]), 13.75, atol=1e-3)
    assert np.median(np.abs(CAMERA.depth_to_disparity(refined.depth[inner]) - 12.3)) < 0.1
    with pytest.raises(ValueError, match='subpixel_radius'):
        DepthEstimator(network, subpixel_radius=-1)  # type: ignore[arg-type]

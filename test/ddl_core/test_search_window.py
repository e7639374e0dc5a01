"""The depth range's search window, for any principal-point offset, and SGBM over it on many cameras."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ddl_core.adaptation import sgbm_proxy
from ddl_core.baselines import sgbm_depth, sgbm_disparity
from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, random_street_scene, render_pair
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import sgbm_hints
from ddl_core.inference import DepthEstimator
from ddl_core.search_window import FAR_MARGIN, SearchWindow, search_window

#: A real pair's camera (Middlebury 2006 Aloe at half size): fB 299.2 px m, cx_right - cx_left 135 px.
ALOE = StereoCamera(fx=1870.0, fy=1870.0, cx_left=320.0, cx_right=455.0, cy=277.0, baseline=0.16, width=641, height=555)


def test_the_window_runs_from_the_far_end_to_the_near_end() -> None:
    window = search_window(ALOE, min_depth=1.0, max_depth=2.4)
    # disparity(2.4 m) = 299.2 / 2.4 - 135 = -10.33, disparity(1 m) = 164.2: not "from infinity" (-135).
    assert window.min_disparity == math.floor(299.2 / 2.4 - 135) - FAR_MARGIN == -13
    assert window.max_disparity >= 166 and window.num_disparities == 192
    assert window.unseen is None and window.fits(pad=True) and window.fits(pad=False)
    assert window.pad_columns() == window.min_disparity + window.num_disparities
    assert window.pad_columns(pad=False) == 0


@pytest.mark.parametrize('cx_offset', [-135.0, -16.0, 0.0, 24.0, 135.0])
@pytest.mark.parametrize(('width', 'depth_range'), [(881, (1.0, 80.0)), (440, (2.0, 60.0)), (640, (0.3, 10.0))])
def test_the_window_covers_the_range_for_any_offset(cx_offset: float, width: int, depth_range: tuple[float, float]) -> None:
    camera = dataclasses.replace(DRIVINGSTEREO_HALF.resized(width, 400 * width // 881), cx_right=0.0)
    camera = dataclasses.replace(camera, cx_right=camera.cx_left - cx_offset)
    low, high = depth_range
    window = search_window(camera, min_depth=low, max_depth=high)
    far, near = (float(camera.depth_to_disparity(z)) for z in (high, low))
    assert window.min_disparity == math.floor(far) - FAR_MARGIN
    assert window.num_disparities % 16 == 0 and window.fits(pad=True)
    if near <= width - 1:
        assert window.unseen is None and window.max_disparity >= math.ceil(near)
        assert window.num_disparities - 16 < math.ceil(near) + 1 - window.min_disparity + 1   # no wasted 16s
    else:          # the image cannot hold the near end: clamped, and said
        assert window.max_disparity <= width + 15 and window.unseen is not None and 'nearer than' in window.unseen
    unpadded = search_window(camera, min_depth=low, max_depth=high, pad=False)
    assert unpadded.fits(pad=False)
    blank = np.zeros((24, camera.width, 3), np.uint8)
    for each, pad in ((window, True), (unpadded, False)):      # OpenCV runs every one of them
        assert sgbm_disparity(blank, blank, each, pad=pad).shape == (24, camera.width)


def test_a_near_min_depth_on_a_wide_camera_is_clamped_not_a_crash() -> None:
    # 881 px wide, fB 546.5 px m: 0.3 m is 1822 px of disparity, far beyond the image (OpenCV used
    # to fail to allocate 18446744073704654373 bytes).
    camera = DRIVINGSTEREO_HALF
    window = search_window(camera, min_depth=0.3, max_depth=10.0)
    assert window.max_disparity <= camera.width + 15 and window.fits(pad=True)
    assert 'min_depth 0.3 m' in str(window.unseen) and 'nearer than 0.621 m' in str(window.unseen)
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    depth = sgbm_depth(sample.left, sample.right, camera, min_depth=0.3, max_depth=10.0)
    proxy, confidence = sgbm_proxy(sample.left, sample.right, camera, min_depth=0.3, max_depth=10.0)
    hints = sgbm_hints(sample.left, sample.right, camera, min_depth=0.3, max_depth=10.0)
    for result in (depth, proxy, hints.depth):
        valid = np.isfinite(result) & np.isfinite(sample.depth) & (sample.depth < 10)
        assert valid.sum() > 1000
        assert np.median(np.abs(result[valid] - sample.depth[valid]) / sample.depth[valid]) < 0.03
    assert confidence.max() > 0


def test_a_range_the_image_cannot_see_is_an_error() -> None:
    with pytest.raises(ValueError, match='beyond a 64-px image'):
        search_window(dataclasses.replace(ALOE, width=64, cx_right=ALOE.cx_left), min_depth=1.0, max_depth=2.4)
    with pytest.raises(ValueError, match='min_depth < max_depth'):
        search_window(ALOE, min_depth=2.0, max_depth=1.0)
    with pytest.raises(ValueError, match='outside'):
        SearchWindow(-64, 16, 64)


@pytest.mark.parametrize('cx_offset', [-135.0, -40.0, 0.0, 24.0])
@pytest.mark.parametrize('depth_range', [(2.0, 8.0), (2.0, 60.0)])
def test_sgbm_hints_and_the_default_match_sgbm_over_the_window_for_any_offset(
        cx_offset: float, depth_range: tuple[float, float], default_estimator: DepthEstimator) -> None:
    base = DRIVINGSTEREO_HALF.resized(440, 200)
    camera = dataclasses.replace(base, cx_right=base.cx_left - cx_offset)
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    low, high = depth_range
    depth = sgbm_depth(sample.left, sample.right, camera, min_depth=low, max_depth=high)
    with np.errstate(invalid='ignore'):
        truth = np.isfinite(sample.depth) & (sample.depth > low) & (sample.depth < high)
        sgbm_valid = np.isfinite(depth) & truth & (depth >= low) & (depth <= high)
    assert sgbm_valid.sum() > 0.6 * truth.sum()
    hints = sgbm_hints(sample.left, sample.right, camera, min_depth=low, max_depth=high)
    # Measured: the hints keep 0.95-1.00 of SGBM's pixels, the default publishes 0.92-0.99 of them
    # (its texture test empties plain surfaces), each more accurately than SGBM there.
    hinted = hints.valid & sgbm_valid
    assert hinted.sum() > 0.94 * sgbm_valid.sum()
    assert np.abs(hints.depth - sample.depth)[hinted].mean() <= np.abs(depth - sample.depth)[hinted].mean()
    default_estimator.settings = dataclasses.replace(default_estimator.settings, min_depth=low, max_depth=high)
    result = default_estimator.predict(sample.left, sample.right, camera)
    published = np.isfinite(result.depth) & sgbm_valid
    assert published.sum() > 0.9 * sgbm_valid.sum()
    assert np.abs(result.depth - sample.depth)[published].mean() <= np.abs(depth - sample.depth)[published].mean()


@pytest.fixture(scope='module')
def default_estimator() -> DepthEstimator:
    return DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, num_threads=2)


def test_on_a_cropped_real_pair_the_window_keeps_the_right_border() -> None:
    # Motorcycle (Middlebury 2014, scikit-image) with 104 columns cut off the left image's left
    # edge and the right image's right edge: cx_right - cx_left grows from 31 to 135 px.
    from skimage.data import stereo_motorcycle
    left, right, disparity = stereo_motorcycle()
    cut = 104
    f, doffs, baseline = 3979.911 / 4, 124.343 / 4, 0.193001
    cx = 1244.772 / 4
    width = left.shape[1] - cut
    camera = StereoCamera(fx=f, fy=f, cx_left=cx - cut, cx_right=cx + doffs, cy=1019.507 / 4, baseline=baseline,
                          width=width, height=left.shape[0])
    assert camera.cx_offset == pytest.approx(-doffs - cut)
    left, right = np.ascontiguousarray(left[:, cut:]), np.ascontiguousarray(right[:, :width])
    with np.errstate(invalid='ignore'):
        truth = np.where(np.isfinite(disparity), f * baseline / (disparity + doffs), np.nan)[:, cut:]
    known = np.isfinite(truth)
    window = search_window(camera, min_depth=2.0, max_depth=6.0)
    depth = camera.disparity_to_depth(sgbm_disparity(left, right, window))
    count = (window.max_disparity - math.floor(camera.cx_offset) + 16) // 16 * 16
    # As before: from "infinity", and OpenCV alone on the right (x >= width + min_disparity unmatched;
    # the left padding, which the old search had, does not reach the right third).
    old = camera.disparity_to_depth(sgbm_disparity(left, right, SearchWindow(math.floor(camera.cx_offset), count, width),
                                                   pad=False))
    third = slice(2 * width // 3, None)
    matched, matched_before = ((np.isfinite(d) & known)[:, third].sum() for d in (depth, old))
    # 0.65 against 0.36 of the right third (matches right of the right image are dropped), as accurate
    assert matched > 1.6 * matched_before
    right_third = (np.isfinite(depth) & known)[:, third]
    assert np.abs(depth - truth)[:, third][right_third].mean() < 0.06                  # 0.048 m
    valid = np.isfinite(depth) & known
    hints = sgbm_hints(left, right, camera, min_depth=2.0, max_depth=6.0)
    hinted = hints.valid & valid
    assert hinted.sum() > 0.97 * valid.sum()
    assert np.abs(hints.depth - truth)[hinted].mean() < np.abs(depth - truth)[hinted].mean()     # 0.050 vs 0.058 m


def test_a_negative_window_start_still_matches_the_right_border() -> None:
    # OpenCV leaves x >= width + min_disparity unmatched; the padding on the right gives them back.
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (48, 240, 3), dtype=np.uint8)
    right = np.ascontiguousarray(np.roll(left, -5, axis=1))          # disparity +5 everywhere but the last 5 columns
    window = SearchWindow(-40, 64, 240)
    disparity = sgbm_disparity(left, right, window)
    assert np.isfinite(disparity[:, 200:230]).mean() > 0.9
    assert np.median(disparity[:, 200:230][np.isfinite(disparity[:, 200:230])]) == pytest.approx(5.0, abs=0.25)
    unpadded = sgbm_disparity(left, right, window, pad=False)
    assert not np.isfinite(unpadded[:, 200:]).any()                   # what OpenCV alone does


def test_a_capped_window_holds_for_the_banded_search_too() -> None:
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    capped = search_window(camera, min_depth=0.6, max_depth=80.0).band(96)
    from ddl_core.baselines import banded_sgbm_disparity
    banded = banded_sgbm_disparity(sample.left, sample.right, camera, min_depth=0.6, max_depth=80.0,
                                   full_size_disparities=48, window=capped)
    assert np.nanmax(banded.raw) <= capped.max_disparity + 2           # nothing nearer than the cap
    hints = sgbm_hints(sample.left, sample.right, camera, min_depth=0.6, max_depth=80.0, max_disparities=96)
    with np.errstate(invalid='ignore'):
        assert np.nanmax(camera.depth_to_disparity(hints.depth)) <= capped.max_disparity + 2

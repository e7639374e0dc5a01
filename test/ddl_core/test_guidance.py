"""Hint sources (SGBM on the pair, external depth, points, LiDAR-like samples) and the hint fusion."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ddl_core.baselines import BAND_ABOVE, WHOLE_WINDOW
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, random_street_scene, render_pair
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import (
    RANGE_TOLERANCE,
    SGBM_DISPARITY_SIGMA,
    Hints,
    depth_hints,
    fuse_hints,
    lidar_like_hints,
    merge_hints,
    points_to_hints,
    sgbm_hints,
)
from ddl_core.search_window import search_window

CAMERA = DRIVINGSTEREO_HALF.resized(440, 200)


@pytest.fixture(scope='module')
def sample():
    return render_pair(random_street_scene(5), CAMERA, noise_std=1.0, seed=5)


@pytest.mark.parametrize('scale', [1.0, 0.5])
def test_sgbm_hints_are_accurate_in_range_and_carry_their_precision(sample, scale: float) -> None:
    hints = sgbm_hints(sample.left, sample.right, CAMERA, min_depth=3.0, max_depth=60.0, scale=scale)
    assert hints.depth.shape == (200, 440)
    valid = hints.valid
    assert 0.3 < hints.density < 1.0
    assert (hints.depth[valid] >= 3.0).all() and (hints.depth[valid] <= 60.0).all()
    assert set(np.unique(hints.confidence[valid])) <= {0.5, 1.0}
    truth = sample.depth
    both = valid & np.isfinite(truth) & (truth < 40)
    relative = np.abs(hints.depth[both] - truth[both]) / truth[both]
    assert np.median(relative) < 0.03 / scale
    # sigma = Z^2 / fB * 0.25 px at the matching resolution (fB scales with it).
    expected = hints.depth[valid] ** 2 / (CAMERA.focal_baseline * scale) * SGBM_DISPARITY_SIGMA
    np.testing.assert_allclose(hints.sigma[valid], expected, rtol=1e-4)
    assert np.isinf(hints.sigma[~valid]).all() and (hints.confidence[~valid] == 0).all()


def test_sgbm_hints_reject_bad_input(sample) -> None:
    with pytest.raises(ValueError, match='scale'):
        sgbm_hints(sample.left, sample.right, CAMERA, min_depth=3.0, max_depth=60.0, scale=0.0)
    with pytest.raises(ValueError, match='do not match the camera'):
        sgbm_hints(sample.left[:100], sample.right[:100], CAMERA, min_depth=3.0, max_depth=60.0)
    with pytest.raises(ValueError, match='uint8'):
        sgbm_hints(sample.left.astype(np.float32), sample.right, CAMERA, min_depth=3.0, max_depth=60.0)


def test_depth_hints_drop_what_is_no_depth() -> None:
    depth = np.array([[2.0, np.nan, np.inf], [0.0, -1.0, 5.0]], np.float32)
    hints = depth_hints(depth, sigma=0.1)
    np.testing.assert_array_equal(hints.valid, [[True, False, False], [False, False, True]])
    assert hints.density == pytest.approx(2 / 6)
    assert hints.sigma[0, 0] == pytest.approx(0.1) and np.isinf(hints.sigma[0, 1])
    with pytest.raises(ValueError, match=r'\(H, W\)'):
        depth_hints(np.zeros((2, 2, 2)))


def test_points_project_to_their_pixel_and_the_nearest_wins() -> None:
    camera = DRIVINGSTEREO_HALF.resized(40, 20)
    def at(u: float, v: float, z: float) -> list[float]:
        return [(u - camera.cx_left) * z / camera.fx, (v - camera.cy) * z / camera.fy, z]
    points = np.array([at(10, 5, 8.0), at(10, 5, 4.0), at(30, 15, 20.0), at(10, 5, -3.0),
                       at(100, 5, 9.0), [np.nan, 0, 5]])
    hints = points_to_hints(points, camera, sigma=0.03)
    assert hints.valid.sum() == 2
    assert hints.depth[5, 10] == pytest.approx(4.0)       # nearest of the two on that pixel
    assert hints.depth[15, 30] == pytest.approx(20.0)


def test_lidar_like_hints_have_the_asked_density_and_noise() -> None:
    truth = np.full((200, 400), 10.0, np.float32)
    truth[:40] = np.nan                                     # sky: no returns
    rng = np.random.default_rng(0)
    hints = lidar_like_hints(truth, rng, density=0.05, noise=0.03, dropout=0.0)
    assert 0.025 < hints.density < 0.06                     # sky rows give nothing
    errors = hints.depth[hints.valid] - 10.0
    assert abs(errors.std() - 0.03) < 0.006 and abs(errors.mean()) < 0.005
    assert not hints.valid[:40].any()
    rows = np.flatnonzero(hints.valid.any(axis=1))
    assert len(rows) < 0.5 * 160                            # scan lines, not a random scatter
    dropped = lidar_like_hints(truth, np.random.default_rng(0), density=0.05, noise=0.03, dropout=0.5)
    assert dropped.density < 0.7 * hints.density


def test_fuse_keeps_the_hint_where_the_network_agrees() -> None:
    camera = dataclasses.replace(DRIVINGSTEREO_HALF, width=4, height=1)      # fB 546.5 px m
    network = np.array([[10.0, 10.0, 10.0, 10.0]], np.float32)
    hint_depth = np.array([[10.2, 20.0, np.nan, 10.1]], np.float32)     # disparities 53.6, 27.3, -, 54.1
    hints = Hints(depth=hint_depth, confidence=np.array([[1, 1, 0, 1]], np.float32),
                  sigma=np.array([[0.05, 0.05, np.inf, 0.07]], np.float32))
    su = np.full((1, 4), 2.0, np.float32)
    depth, scale, kept = fuse_hints(network, su, hints, camera, agreement=1.5)
    np.testing.assert_array_equal(kept, [[True, False, False, True]])
    np.testing.assert_allclose(depth, [[10.2, 10.0, 10.0, 10.1]], rtol=1e-6)
    np.testing.assert_allclose(scale, [[0.05, 2.0, 2.0, 0.07]], rtol=1e-6)


def test_banded_sgbm_hints_are_coarser_only_beyond_the_band(sample) -> None:
    # 1-60 m: a window of 288 disparities, wider than WHOLE_WINDOW, so banded.
    hints = sgbm_hints(sample.left, sample.right, CAMERA, min_depth=1.0, max_depth=60.0, full_size_disparities=48)
    valid = hints.valid
    precision = hints.depth ** 2 / CAMERA.focal_baseline * SGBM_DISPARITY_SIGMA
    with np.errstate(invalid='ignore'):
        near = valid & (hints.depth < CAMERA.focal_baseline / 60)         # > 60 px: matched at half size
        far = valid & (hints.depth > CAMERA.focal_baseline / 30)          # < 30 px: at full size
    assert near.sum() > 100 and far.sum() > 1000
    np.testing.assert_allclose(hints.sigma[far], precision[far], rtol=1e-4)
    np.testing.assert_allclose(hints.sigma[near], 2 * precision[near], rtol=1e-4)
    truth = sample.depth
    both = valid & np.isfinite(truth)
    assert np.median(np.abs(hints.depth[both] - truth[both]) / truth[both]) < 0.03


def test_merge_hints_prefers_the_primary_where_it_has_one() -> None:
    lidar = depth_hints(np.array([[5.0, np.nan], [np.nan, 7.0]]), sigma=0.03)
    sgbm = depth_hints(np.array([[6.0, 8.0], [np.nan, 9.0]]), confidence=0.5, sigma=0.2)
    merged = merge_hints(lidar, sgbm)
    np.testing.assert_array_equal(merged.depth, np.array([[5.0, 8.0], [np.nan, 7.0]], np.float32))
    np.testing.assert_array_equal(merged.confidence, np.array([[1.0, 0.5], [0.0, 1.0]], np.float32))
    np.testing.assert_allclose(merged.sigma[merged.valid], [0.03, 0.2, 0.03])
    with pytest.raises(ValueError, match='cannot be merged'):
        merge_hints(lidar, depth_hints(np.ones((3, 2))))


def test_sgbm_hints_just_beyond_the_far_end_are_clamped_to_it(sample) -> None:
    from ddl_core.baselines import sgbm_disparity
    max_depth = 30.0
    disparity = sgbm_disparity(sample.left, sample.right, search_window(CAMERA, min_depth=2.0, max_depth=max_depth))
    far_end = float(CAMERA.depth_to_disparity(max_depth))
    hints = sgbm_hints(sample.left, sample.right, CAMERA, min_depth=2.0, max_depth=max_depth, smoothing=0.0,
                       full_size_disparities=0, phases=1)
    with np.errstate(invalid='ignore'):
        inside = disparity >= far_end
        within = (disparity < far_end) & (disparity >= far_end - RANGE_TOLERANCE)
        beyond = disparity < far_end - RANGE_TOLERANCE
    assert within.sum() > 50 and beyond.sum() > 50 and inside.sum() > 1000
    assert hints.valid[within].all() and np.all(hints.depth[within] == np.float32(max_depth))
    assert not hints.valid[beyond].any()
    assert hints.valid[inside].mean() > 0.99 and np.nanmax(hints.depth) <= max_depth


def test_sgbm_hints_defaults_are_the_estimators() -> None:
    # Training, adaptation and the benchmarks call sgbm_hints with its defaults: they must make the
    # hints the node makes.
    import inspect

    from ddl_core.postprocess import PostProcessing
    defaults = {name: p.default for name, p in inspect.signature(sgbm_hints).parameters.items()}
    post = PostProcessing()
    assert (defaults['scale'], defaults['smoothing'], defaults['full_size_disparities'], defaults['phases']) == (
        post.hint_scale, post.hint_smoothing, post.hint_full_size_disparities, post.hint_phases)


def test_a_window_within_twice_the_band_is_matched_whole_at_full_size() -> None:
    rng = np.random.default_rng(5)
    left = rng.integers(0, 256, (64, 320, 3), dtype=np.uint8)
    right = np.ascontiguousarray(np.roll(left, -100, axis=1))           # disparity 100 px: 1 m
    camera = StereoCamera(fx=100, fy=100, cx_left=160, cx_right=160, cy=32, baseline=1.0, width=320, height=64)
    low, high = 100 / 150, 20.0
    assert 128 < search_window(camera, min_depth=low, max_depth=high).num_disparities <= BAND_ABOVE * 128   # 160
    whole, default = (sgbm_hints(left, right, camera, min_depth=low, max_depth=high, full_size_disparities=n)
                      for n in (0, 128))
    assert np.array_equal(whole.depth, default.depth, equal_nan=True)
    inside = default.valid[:, 120:300]
    assert inside.mean() > 0.9 and np.abs(default.depth[:, 120:300][inside] - 1.0).max() < 0.01
    full_size_sigma = 1.0 / camera.focal_baseline * SGBM_DISPARITY_SIGMA
    assert np.allclose(default.sigma[:, 120:300][inside], full_size_sigma, rtol=0.05)
    # A depth mode's narrower band (64, 48) leaves a window this narrow whole (WHOLE_WINDOW).
    for band in (64, 48):
        narrow = sgbm_hints(left, right, camera, min_depth=low, max_depth=high, full_size_disparities=band)
        assert np.array_equal(narrow.depth, default.depth, equal_nan=True)
    # A window wider than WHOLE_WINDOW (here 288) is banded, and 100 px lies beyond the 64-disparity
    # band: matched at half size.
    low = 100 / 290
    assert search_window(camera, min_depth=low, max_depth=high).num_disparities > WHOLE_WINDOW
    default = sgbm_hints(left, right, camera, min_depth=low, max_depth=high, full_size_disparities=0)
    inside = default.valid[:, 120:300]
    banded = sgbm_hints(left, right, camera, min_depth=low, max_depth=high, full_size_disparities=64)
    both = banded.valid[:, 120:300] & inside
    assert both.mean() > 0.8 and np.allclose(banded.sigma[:, 120:300][both], 2 * full_size_sigma, rtol=0.05)

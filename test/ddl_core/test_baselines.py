"""OpenCV SGBM, the classical reference: its disparity count and its depth on a rendered pair."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ddl_core.baselines import banded_sgbm_disparity, sgbm_depth, sgbm_disparity, shifted_right, smooth_disparity
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, random_street_scene, render_pair
from ddl_core.search_window import SearchWindow, search_window


def test_sgbm_takes_the_window_of_its_image() -> None:
    with pytest.raises(ValueError, match='multiple of 16'):
        SearchWindow(0, 20, 64)
    with pytest.raises(ValueError, match='window is for a 64-px image'):
        sgbm_disparity(np.zeros((8, 32), np.uint8), np.zeros((8, 32), np.uint8), SearchWindow(0, 16, 64))
    with pytest.raises(ValueError, match='cannot search'):      # OpenCV would fail to allocate
        sgbm_disparity(np.zeros((8, 64), np.uint8), np.zeros((8, 64), np.uint8), SearchWindow(40, 32, 64), pad=False)


@pytest.mark.parametrize('cx_shift', [0.0, 6.0])
def test_depth_is_right_where_it_answers_also_with_a_principal_point_offset(cx_shift: float) -> None:
    base = DRIVINGSTEREO_HALF.resized(440, 200)
    camera = dataclasses.replace(base, cx_right=base.cx_right - cx_shift)     # cx_left - cx_right = shift
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    depth = sgbm_depth(sample.left, sample.right, camera, min_depth=3.0, max_depth=80.0)
    both = np.isfinite(depth) & np.isfinite(sample.depth) & (sample.depth < 40)
    assert both.mean() > 0.3
    relative = np.abs(depth[both] - sample.depth[both]) / sample.depth[both]
    assert np.median(relative) < 0.03


def test_padding_matches_the_left_border_as_accurately() -> None:
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    window = search_window(camera, min_depth=3.0, max_depth=80.0)
    count = window.min_disparity + window.num_disparities      # 1 + 96: the columns OpenCV leaves unmatched
    plain = sgbm_depth(sample.left, sample.right, camera, min_depth=3.0, max_depth=80.0, pad=False)
    padded = sgbm_depth(sample.left, sample.right, camera, min_depth=3.0, max_depth=80.0)
    assert not np.isfinite(plain[:, :count]).any()
    border = np.isfinite(padded[:, :count]) & np.isfinite(sample.depth[:, :count]) & (sample.depth[:, :count] < 40)
    assert border.mean() > 0.3
    truth = sample.depth[:, :count][border]
    assert np.median(np.abs(padded[:, :count][border] - truth) / truth) < 0.03
    both = np.isfinite(plain) & np.isfinite(padded)
    # Elsewhere nearly the same matches (SGM's left-to-right paths now start in the padding).
    assert both.sum() > 0.9 * np.isfinite(plain).sum()
    assert np.mean(np.isclose(padded[both], plain[both], rtol=1e-5)) > 0.9


def test_smooth_disparity_averages_noise_and_keeps_edges_and_holes() -> None:
    rng = np.random.default_rng(3)
    rows, cols = np.mgrid[0:60, 0:80].astype(np.float32)
    truth = np.where(cols < 40, 10.0 + 0.05 * rows, 25.0 + 0.02 * cols).astype(np.float32)   # two slanted planes
    noisy = truth + rng.normal(0.0, 0.15, truth.shape).astype(np.float32)
    noisy[20:24, 10:14] = np.nan
    smoothed = smooth_disparity(noisy, sigma=3.0, gate=0.5)
    interior = np.isfinite(noisy) & (np.abs(cols - 40) > 8) & (rows > 8) & (rows < 52) & (cols > 8) & (cols < 72)
    raw_error = np.abs(noisy - truth)[interior].mean()
    assert np.abs(smoothed - truth)[interior].mean() < 0.5 * raw_error      # noise averaged away
    at_edge = np.isfinite(noisy) & (np.abs(cols - 39.5) < 2)
    assert np.abs(smoothed - truth)[at_edge].max() < 0.5                    # no mixing across the 15 px step
    assert np.isnan(smoothed[20:24, 10:14]).all()                            # holes stay holes
    with pytest.raises(ValueError, match='sigma'):
        smooth_disparity(noisy, sigma=0.0)


def test_banded_sgbm_matches_far_at_full_size_and_near_at_half() -> None:
    camera = DRIVINGSTEREO_HALF.resized(440, 200)                 # fB 273 px m
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    # 1-80 m: 288 disparities, wider than WHOLE_WINDOW (256), so banded.
    window = search_window(camera, min_depth=1.0, max_depth=80.0)
    full = sgbm_disparity(sample.left, sample.right, window)
    banded, from_half, raw = banded_sgbm_disparity(sample.left, sample.right, camera, min_depth=1.0, max_depth=80.0,
                                                   full_size_disparities=48)
    truth = camera.depth_to_disparity(np.where(np.isfinite(sample.depth), sample.depth, np.nan))
    with np.errstate(invalid='ignore'):
        far, near = np.isfinite(truth) & (truth < 30), np.isfinite(truth) & (truth > 60)
    assert near.mean() > 0.02 and far.mean() > 0.3               # the scene has both
    # Far: the full-size matches themselves.
    same = far & np.isfinite(full) & np.isfinite(banded)
    assert same.sum() > 0.9 * (far & np.isfinite(full)).sum()
    assert np.mean(banded[same] == full[same]) > 0.95
    # Near (beyond the band): half-size matches, twice as coarse but right.
    matched = near & np.isfinite(banded)
    assert matched.sum() > 0.5 * near.sum() and from_half[matched].mean() > 0.95
    assert np.median(np.abs(banded[matched] - truth[matched])) < 1.0
    with pytest.raises(ValueError, match='multiple of 16'):
        banded_sgbm_disparity(sample.left, sample.right, camera, min_depth=1.5, max_depth=80.0,
                              full_size_disparities=40)


def test_shifted_right_resamples_columns_and_moves_matches_by_the_shift() -> None:
    ramp = np.tile(np.arange(0, 200, 2, dtype=np.uint8), (4, 1))              # 2 grey levels per column
    assert shifted_right(ramp, 0.0) is ramp
    shifted = shifted_right(ramp, 0.25).astype(int)
    assert np.array_equal(shifted[:, :-1], ramp[:, :-1].astype(int) + 1)      # x + 0.25: half a level, rounded up
    assert shifted[0, -1] == ramp[0, -1]                                     # the last column repeated
    with pytest.raises(ValueError, match='shift'):
        shifted_right(ramp, 1.0)
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    window = search_window(camera, min_depth=3.0, max_depth=80.0)
    plain = sgbm_disparity(sample.left, sample.right, window)
    moved = sgbm_disparity(sample.left, shifted_right(sample.right, 0.5), window)
    both = np.isfinite(plain) & np.isfinite(moved)
    assert both.mean() > 0.5
    assert abs(float(np.median(moved[both] - plain[both])) - 0.5) < 0.1


def test_phases_cancel_sgbm_sub_pixel_bias() -> None:
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    errors = {}
    for seed in (5, 6):
        sample = render_pair(random_street_scene(seed), camera, noise_std=1.0, seed=seed)
        truth = camera.depth_to_disparity(np.where(np.isfinite(sample.depth), sample.depth, np.nan))
        window = search_window(camera, min_depth=3.0, max_depth=80.0)
        maps = {phases: sgbm_disparity(sample.left, sample.right, window, phases=phases)
                for phases in (1, 2)}
        both = np.isfinite(truth) & np.isfinite(maps[1]) & np.isfinite(maps[2])
        assert both.sum() > 0.97 * (np.isfinite(truth) & np.isfinite(maps[1])).sum()   # few matches lost
        with np.errstate(invalid='ignore'):
            both &= np.abs(maps[1] - truth) < 1.0          # the bias, not the outliers (occlusions, sky)
        for phases, disparity in maps.items():
            errors.setdefault(phases, []).append(np.abs(disparity[both] - truth[both]))
    plain, cancelled = (float(np.mean(np.concatenate(errors[p]))) for p in (1, 2))
    assert cancelled < 0.92 * plain, (plain, cancelled)      # 0.217 -> 0.188 px here
    for phases in (0, 1.5, True):
        with pytest.raises(ValueError, match='phases'):
            sgbm_disparity(np.zeros((8, 32), np.uint8), np.zeros((8, 32), np.uint8), SearchWindow(0, 16, 32),
                           phases=phases)


def test_banded_sgbm_cancels_the_bias_in_its_full_size_band() -> None:
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    sample = render_pair(random_street_scene(5), camera, noise_std=1.0, seed=5)
    window = search_window(camera, min_depth=1.0, max_depth=80.0)      # 288: banded at 48
    banded, from_half, raw = banded_sgbm_disparity(sample.left, sample.right, camera, min_depth=1.0,
                                                   max_depth=80.0, full_size_disparities=48, phases=2)
    band = sgbm_disparity(sample.left, sample.right, window.band(48), phases=2)
    plain = sgbm_disparity(sample.left, sample.right, window.band(48))
    full = np.isfinite(banded) & ~from_half
    assert full.sum() > 1000
    np.testing.assert_array_equal(banded[full], band[full])              # the two-phase band's matches
    np.testing.assert_array_equal(raw[full], plain[full])                # SGBM's own answers there: phase 0
    assert np.isfinite(raw[np.isfinite(banded)]).all()                   # raw answers cover every kept match
    assert np.mean(banded[full] != plain[full]) > 0.5

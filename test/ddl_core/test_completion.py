from __future__ import annotations

import numpy as np
import pytest

from ddl_core.completion import Completion, complete_sparse_depth, fuse_depths, hint_spacing
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF

CAMERA = DRIVINGSTEREO_HALF.resized(220, 100)
HEIGHT, WIDTH = CAMERA.height, CAMERA.width
ROWS, COLUMNS = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)


def scan_lines(truth: np.ndarray, rng: np.random.Generator, *, every_row: int = 4, every_column: int = 6,
               noise: float = 0.03) -> np.ndarray:
    """A LiDAR-like sample of ``truth``: every n-th row and column, Gaussian noise."""
    mask = (ROWS % every_row == 1) & (COLUMNS % every_column == 2) & np.isfinite(truth)
    return np.where(mask, truth + rng.normal(0.0, noise, truth.shape), np.nan).astype(np.float32)


def unconfident_stereo(truth: np.ndarray, rng: np.random.Generator, *, pixels: float = 0.5
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Stereo of ``truth`` off by about ``pixels`` of disparity, with an SU that says so."""
    disparity = CAMERA.focal_baseline / truth + rng.normal(0.0, pixels, truth.shape)
    depth = (CAMERA.focal_baseline / np.maximum(disparity, 0.5)).astype(np.float32)
    sigma = (depth * depth / CAMERA.focal_baseline * pixels * 2).astype(np.float32)
    return np.where(np.isfinite(truth), depth, np.nan), np.where(np.isfinite(truth), sigma, np.inf)


def test_a_slanted_plane_is_recovered_between_scan_lines_to_within_the_noise() -> None:
    rng = np.random.default_rng(0)
    # 1/Z affine in the image: a plane, from 20 m at the top-left to about 60 m at the bottom-right.
    truth = 1.0 / (1 / 20 - 0.012 * COLUMNS / WIDTH - 0.02 * ROWS / HEIGHT)
    stereo, su = unconfident_stereo(truth, rng)
    hints = scan_lines(truth, rng)
    done = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su)
    inside = (ROWS >= 1) & (ROWS <= 97) & (COLUMNS >= 2) & (COLUMNS <= 218)     # between the first and last hints
    assert done.completed[inside].mean() > 0.99
    error = np.abs(done.depth - truth)[inside & done.completed]
    assert np.median(error) < 0.03 and np.percentile(error, 95) < 0.08       # the hints' own noise: 3 cm
    assert np.abs(stereo - truth)[inside].mean() > 10 * error.mean()        # stereo alone is metres off
    # The sigma grows away from the hints, and stays near the hints' noise on a plane.
    assert np.all(done.sigma[done.measured] == pytest.approx(0.03))
    assert (done.sigma[inside & ~done.measured] > 0.03).all() and np.median(done.sigma[inside]) < 0.2


def test_the_completion_does_not_bleed_across_a_depth_edge() -> None:
    rng = np.random.default_rng(1)
    edge_column = 111                 # between two hint columns (every 6th, from 2)
    truth = np.where(COLUMNS < edge_column, 10.0, 30.0)
    stereo, su = unconfident_stereo(truth, rng, pixels=0.2)
    done = complete_sparse_depth(scan_lines(truth, rng), 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su)
    values = done.depth[done.completed]
    assert not ((values > 10.5) & (values < 29.0)).any()         # nothing mixed from the two sides
    right_side = done.completed & (COLUMNS >= edge_column)
    left_side = done.completed & (COLUMNS < edge_column)
    assert np.abs(done.depth[left_side] - 10.0).max() < 0.2
    assert np.abs(done.depth[right_side] - 30.0).max() < 0.2
    assert done.completed[(ROWS > 2) & (ROWS < 96)].mean() > 0.95


def fattened_edge(edge_column: int, rng: np.random.Generator, *, fattening: int = 3
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A near wall (15 m, left) before a far one (60 m) meeting at ``edge_column``; stereo that
    spreads the near wall ``fattening`` px into the far one (as block matching does) with an SU that
    does not say so; an image whose colour changes at the true edge, with texture on both walls."""
    truth = np.where(COLUMNS < edge_column, 15.0, 60.0)
    stereo = np.where(COLUMNS < edge_column + fattening, 15.0, 60.0).astype(np.float32)
    su = (stereo * stereo / CAMERA.focal_baseline * 0.2).astype(np.float32)        # 0.2 px: confident
    image = np.empty((HEIGHT, WIDTH, 3), np.float32)
    image[:] = np.where(COLUMNS[..., None] < edge_column, [0.7, 0.3, 0.2], [0.3, 0.5, 0.8])
    image += rng.uniform(-0.08, 0.08, image.shape).astype(np.float32)              # texture on each wall
    return truth, stereo, su, image


def test_the_image_places_an_edge_that_stereo_fattens() -> None:
    rng = np.random.default_rng(5)
    edge_column = 106                  # 2 px past the hint column 104 (every 6th, from 2); stereo's spread ends at 108
    truth, stereo, su, image = fattened_edge(edge_column, rng)
    hints = scan_lines(truth, rng)
    rows = (ROWS >= 5) & (ROWS <= 93)
    gap = rows & (COLUMNS >= edge_column) & (COLUMNS < edge_column + 3)         # the far wall stereo calls near
    # Without the image, each pixel takes the side stereo is nearer to: the far wall's first 3 px near.
    blind = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su)
    assert np.abs(blind.depth[gap] - 15.0).max() < 0.2
    # With it, the gap between the hints splits where the colour changes: every pixel on its own wall.
    seen = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su, image=image)
    between = rows & (COLUMNS >= 98) & (COLUMNS <= 116)
    assert seen.completed[between].mean() > 0.99
    np.testing.assert_allclose(seen.depth[between], truth[between], rtol=0.02)
    # The sigma at the edge grows with the depth change, still far below the stereo error it mends.
    assert np.all(seen.sigma[gap] > 0.03) and np.all(seen.sigma[gap] < 1.0)


def test_with_the_image_an_edge_is_still_not_filled_where_stereo_has_no_estimate() -> None:
    rng = np.random.default_rng(6)
    truth, stereo, su, image = fattened_edge(106, rng)
    stereo[:, 105:109] = np.nan          # stereo unknown at the edge (an occlusion, a plain patch)
    su[:, 105:109] = np.inf
    done = complete_sparse_depth(scan_lines(truth, rng), 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su,
                                 image=image)
    assert not done.completed[:, 105:109][~np.isfinite(scan_lines(truth, rng)[:, 105:109])].any()
    with pytest.raises(ValueError, match='the image is'):
        complete_sparse_depth(scan_lines(truth, rng), 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su,
                              image=image[:10])


def test_a_pole_no_hint_hit_keeps_its_stereo_depth() -> None:
    """Along a line, confident stereo that sees an object between two hints of one surface keeps it
    (the pole's columns then have no completed value for the pass between the lines to carry)."""
    from ddl_core.guidance import depth_hints
    from ddl_core.postprocess import complete_and_fuse
    rng = np.random.default_rng(7)
    pole = (COLUMNS >= 106) & (COLUMNS <= 108)            # between the hint columns 104 and 110
    truth = np.where(pole, 10.0, 30.0)
    stereo = truth.astype(np.float32)
    su = (stereo * stereo / CAMERA.focal_baseline * 0.1).astype(np.float32)     # confident
    image = np.where(pole[..., None], [0.2, 0.2, 0.2], [0.6, 0.6, 0.5]).astype(np.float32)
    wall_only = np.where(pole, np.nan, truth)             # the LiDAR's points miss the pole
    hints = depth_hints(scan_lines(wall_only, rng), sigma=0.03)
    depth, _, completed, _ = complete_and_fuse(stereo, su, hints, CAMERA, min_depth=1.0, max_depth=80.0, image=image)
    np.testing.assert_array_equal(depth[pole], 10.0)
    assert not completed[pole].any()
    assert completed[:, 5:100].mean() > 0.95


def test_between_the_lines_the_completed_lines_win_over_confident_stereo() -> None:
    rng = np.random.default_rng(8)
    truth = np.full((HEIGHT, WIDTH), 30.0)
    stereo = np.full((HEIGHT, WIDTH), 30.0, np.float32)
    between = (ROWS % 4 == 3) & (ROWS < 95)        # halfway between the scan lines (rows 1, 5, 9, ...)
    stereo[between] = 8.0                          # confidently wrong (12 px off) where no line is
    su = (stereo * stereo / CAMERA.focal_baseline * 0.1).astype(np.float32)
    hints = scan_lines(truth, rng)
    trusted = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su)
    inside = between & (COLUMNS >= 2) & (COLUMNS <= 218)
    assert trusted.completed[inside].all()
    np.testing.assert_allclose(trusted.depth[inside], 30.0, atol=0.1)
    # With stereo_objects_between_lines, confident stereo keeps its own value there (not completed).
    kept = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su,
                                 stereo_objects_between_lines=True)
    assert not kept.completed[inside].any()
    assert kept.completed[(ROWS % 4 == 1) & (COLUMNS >= 2) & (COLUMNS <= 218)].all()    # the lines themselves


def test_past_the_last_hint_a_pixel_reached_from_both_sides_takes_the_hint_after_it() -> None:
    hints = scan_lines(np.full((HEIGHT, WIDTH), 20.0), np.random.default_rng(9), noise=0.0)
    hints[49, 60:100] = np.nan
    hints[49, 98] = 21.0                 # after a gap of 39 px (not bridged: 2.5 spacings of 6 at most)
    stereo = np.full((HEIGHT, WIDTH), 20.5, np.float32)          # agrees with both (within 4 px)
    su = np.full((HEIGHT, WIDTH), 1.0, np.float32)
    done = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su, past_last=4.0)
    row = done.depth[49]
    # 24 px from each side (4 spacings): 60-82 from 20 m's last hint at 56, 74-97 before 21 m's at 98.
    np.testing.assert_allclose(row[57:74], 20.0, rtol=1e-6)
    np.testing.assert_allclose(row[74:98], 21.0, rtol=1e-6)


def test_a_grey_image_and_any_memory_layout_give_the_same_completion() -> None:
    rng = np.random.default_rng(10)
    truth, stereo, su, image = fattened_edge(106, rng)
    hints = scan_lines(truth, rng)
    grey = image.mean(axis=2)
    reference = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su,
                                      image=np.repeat(grey[..., None], 3, axis=2))
    for picture, depth_so_far, sigma_so_far in ((grey, stereo, su), (np.asfortranarray(grey), stereo.T.copy().T,
                                                                    np.asfortranarray(su))):
        done = complete_sparse_depth(np.asfortranarray(hints), 0.03, CAMERA, stereo_depth=depth_so_far,
                                     stereo_sigma=sigma_so_far, image=picture)
        np.testing.assert_array_equal(done.depth, reference.depth)
    # fuse_depths takes one sigma for every pixel too, as a whole-array expression would.
    one = fuse_depths(stereo, su, reference.depth, np.float32(0.03))
    every = fuse_depths(stereo, su, reference.depth, np.full(stereo.shape, 0.03, np.float32))
    np.testing.assert_array_equal(one.depth, every.depth)


def test_a_hint_free_sky_stays_unknown() -> None:
    rng = np.random.default_rng(2)
    horizon = 40
    truth = np.where(ROWS >= horizon, 1.0 / (0.002 + 0.002 * np.maximum(ROWS - horizon, 0)), np.nan)   # road; sky above
    stereo, su = unconfident_stereo(truth, rng)
    done = complete_sparse_depth(scan_lines(truth, rng), 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su)
    assert not done.completed[:horizon].any()
    assert done.completed[horizon + 2:].mean() > 0.95
    # Sky between two walls at one depth (a gap no hint hit, where stereo has none) is no surface.
    walls = np.where((COLUMNS <= 100) | (COLUMNS >= 109), 30.0, np.nan)
    stereo, su = unconfident_stereo(walls, rng)
    done = complete_sparse_depth(scan_lines(walls, rng), 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su)
    assert not done.completed[:, 101:109].any()
    assert done.completed[5:95, 3:98].mean() > 0.95 and done.completed[5:95, 111:215].mean() > 0.95


def test_a_hint_that_confident_stereo_contradicts_is_dropped() -> None:
    rng = np.random.default_rng(3)
    truth = np.full((HEIGHT, WIDTH), 20.0)
    hints = scan_lines(truth, rng)
    hints[49, 110] = 12.0              # a LiDAR return off glass: 12 m where the wall is at 20 m
    stereo = np.full((HEIGHT, WIDTH), 20.0, np.float32)
    su = np.full((HEIGHT, WIDTH), 20.0 ** 2 / CAMERA.focal_baseline * 0.05, np.float32)    # 0.05 px: confident
    done = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=su)
    assert done.outliers.sum() == 1 and done.outliers[49, 110]
    assert not done.measured[49, 110]
    assert np.abs(done.depth[44:54, 104:117] - 20.0).max() < 0.15          # its neighbours are not pulled
    # The same hint with stereo that is not sure (1 px) stays: then it is the hint that knows.
    unsure = np.full_like(su, 20.0 ** 2 / CAMERA.focal_baseline * 1.0)
    kept = complete_sparse_depth(hints, 0.03, CAMERA, stereo_depth=stereo, stereo_sigma=unsure)
    assert not kept.outliers.any() and kept.measured[49, 110]


def test_two_gaussians_fuse_by_inverse_variance() -> None:
    stereo = np.array([[10.0, 10.0, np.nan, 10.0]], np.float32)
    stereo_sigma = np.array([[0.3, 0.3, np.inf, 0.3]], np.float32)
    other = np.array([[10.4, 14.0, 12.0, np.nan]], np.float32)
    other_sigma = np.array([[0.4, 0.2, 0.5, np.inf]], np.float32)
    fused = fuse_depths(stereo, stereo_sigma, other, other_sigma)
    weights = np.array([1 / 0.3 ** 2, 1 / 0.4 ** 2])
    assert fused.depth[0, 0] == pytest.approx((10.0 * weights[0] + 10.4 * weights[1]) / weights.sum(), rel=1e-6)
    assert fused.sigma[0, 0] == pytest.approx(1 / np.sqrt(weights.sum()), rel=1e-6)      # 0.24 m
    assert (fused.depth[0, 1], fused.sigma[0, 1]) == pytest.approx((14.0, 0.2))   # 8 sigmas apart: the surer one
    assert (fused.depth[0, 2], fused.sigma[0, 2]) == pytest.approx((12.0, 0.5))   # only one answers
    assert (fused.depth[0, 3], fused.sigma[0, 3]) == pytest.approx((10.0, 0.3))
    assert fused.from_hints.tolist() == [[True, True, True, False]]


def test_spacing_and_no_hints() -> None:
    mask = (ROWS % 4 == 1) & (COLUMNS % 6 == 2)
    assert hint_spacing(mask, axis=1) == 6 and hint_spacing(mask, axis=0) == 4
    empty = complete_sparse_depth(np.full((HEIGHT, WIDTH), np.nan, np.float32), 0.03, CAMERA)
    assert isinstance(empty, Completion) and not empty.completed.any()
    with pytest.raises(ValueError, match='sparse depth is 10x10'):
        complete_sparse_depth(np.ones((10, 10), np.float32), 0.03, CAMERA)


def test_fusion_where_one_side_does_not_answer() -> None:
    """A depth answers where it and its sigma are finite: NaN with a small sigma (the mask's no
    estimate), or a depth with an infinite sigma, leaves the other; two exact estimates average."""
    stereo = np.array([[np.nan, 10.0, 10.0]], np.float32)
    stereo_sigma = np.array([[0.01, np.inf, 0.0]], np.float32)
    other = np.array([[20.0, 10.5, 10.0]], np.float32)
    other_sigma = np.array([[0.5, 0.5, 0.0]], np.float32)
    fused = fuse_depths(stereo, stereo_sigma, other, other_sigma)
    np.testing.assert_allclose(fused.depth, [[20.0, 10.5, 10.0]])
    np.testing.assert_allclose(fused.sigma, [[0.5, 0.5, 0.0]])
    assert fused.from_hints.all()


def test_sparse_hints_shrink_without_losing_points() -> None:
    from ddl_core.guidance import depth_hints
    depth = np.full((HEIGHT, WIDTH), np.nan, np.float32)
    depth[1::4, 2::6] = 20.0
    depth[1, 2], depth[1, 3] = 30.0, 12.0          # two hints on one half-size pixel: the nearer stays
    small = depth_hints(depth).scattered(WIDTH // 2, HEIGHT // 2)
    assert small.valid.sum() == np.isfinite(depth[1::4, 2::6]).sum()         # every scan-line point kept
    assert small.depth[0, 1] == 12.0
    assert depth_hints(depth).resized(WIDTH // 2, HEIGHT // 2).valid.sum() < small.valid.sum()


def test_completed_values_keep_to_the_range_and_the_uncertainty_threshold() -> None:
    from ddl_core.guidance import depth_hints
    from ddl_core.postprocess import complete_and_fuse
    rng = np.random.default_rng(4)
    truth = np.where(COLUMNS < 110, 30.0, 150.0)            # a wall, and a LiDAR return beyond max_depth
    stereo, su = unconfident_stereo(np.where(COLUMNS < 110, 30.0, 79.0), rng)
    hints = depth_hints(scan_lines(truth, rng), sigma=0.03)
    depth, sigma, completed, _ = complete_and_fuse(stereo, su, hints, CAMERA, min_depth=1.0, max_depth=80.0)
    assert completed[:, 5:105].mean() > 0.9 and not completed[:, 112:].any()
    assert (depth[completed] <= 80.0).all()
    np.testing.assert_array_equal(depth[:, 112:], stereo[:, 112:])          # the depth so far stays there
    _, sigma, completed, _ = complete_and_fuse(stereo, su, hints, CAMERA, max_scale_uncertainty=0.02)
    assert not completed[~hints.valid].any()                # carried values (sigma > the hints' 3 cm) are not taken

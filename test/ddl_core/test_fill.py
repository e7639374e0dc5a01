from __future__ import annotations

import numpy as np
import pytest

from ddl_core.fill import background_fill

nan = np.nan


def test_holes_take_the_farther_neighbour_and_row_ends_extrapolate() -> None:
    depth = np.array([[nan, 2.0, nan, nan, 5.0, nan],
                      [1.0, nan, 3.0, 0.0, 4.0, np.inf]], np.float32)
    filled, hole = background_fill(depth)
    np.testing.assert_array_equal(filled, [[2, 2, 5, 5, 5, 5], [1, 3, 3, 4, 4, 4]])
    np.testing.assert_array_equal(hole, [[1, 0, 1, 1, 0, 1], [0, 1, 0, 1, 0, 1]])


def test_rows_without_estimates_take_the_nearest_filled_row() -> None:
    depth = np.full((4, 3), nan, np.float32)
    depth[1] = [1.0, nan, 3.0]
    depth[3, 0] = 7.0
    filled, hole = background_fill(depth)
    np.testing.assert_array_equal(filled[1], [1, 3, 3])
    np.testing.assert_array_equal(filled[0], filled[1])     # above the first row with estimates
    np.testing.assert_array_equal(filled[3], [7, 7, 7])
    np.testing.assert_array_equal(filled[2], np.fmax(filled[1], filled[3]))   # between: the farther
    assert hole.sum() == 12 - 3


def test_nothing_to_fill_from_and_bad_shapes() -> None:
    empty = np.full((2, 2), nan, np.float32)
    filled, hole = background_fill(empty)
    assert np.isnan(filled).all() and hole.all()
    full = np.ones((2, 2), np.float32)
    assert np.array_equal(background_fill(full)[0], full)
    with pytest.raises(ValueError):
        background_fill(np.ones(3))


def test_occlusion_fill_gives_an_occlusion_strip_the_background_depth() -> None:
    from ddl_core.fill import occlusion_fill
    focal_baseline = 100.0
    # One row: background at 10 m (disparity 10), a 4 px strip of the network's guesses, then a
    # foreground object at 5 m (disparity 20): the strip the object hides is 10 px wide at most.
    row = np.array([10, 10, 7, 6, 6, 7, 5, 5], np.float32)
    anchored = np.array([1, 1, 0, 0, 0, 0, 1, 1], bool)
    depth, replaced = occlusion_fill(row[None], anchored[None], focal_baseline)
    np.testing.assert_array_equal(depth[0], [10, 10, 10, 10, 10, 10, 5, 5])
    np.testing.assert_array_equal(replaced[0], ~anchored)
    # The mirror image (nearer on the left) is no occlusion of the left view: unchanged.
    mirrored, replaced = occlusion_fill(row[None, ::-1].copy(), anchored[None, ::-1].copy(), focal_baseline)
    np.testing.assert_array_equal(mirrored[0], row[::-1])
    assert not replaced.any()
    # As wide as the jump allows (fB/5 - fB/8 = 7.5 px, plus 1 px of slack): 8 px is, 9 px is not.
    for run, expected in ((8, True), (9, False)):
        values = np.array([8] + [6] * run + [5], np.float32)
        kept = np.zeros(values.shape, bool)
        kept[[0, -1]] = True
        out, replaced = occlusion_fill(values[None], kept[None], focal_baseline)
        assert replaced.sum() == (run if expected else 0)
        np.testing.assert_array_equal(out[0, 1:-1], 8 if expected else 6)
    # A hole inside a run, or an unbounded run, is left alone.
    holed = row.copy()
    holed[3] = np.nan
    left_open, right_open = anchored.copy(), anchored.copy()
    left_open[:2] = False
    right_open[6:] = False
    for values, anchors in ((holed, anchored), (row, left_open), (row, right_open)):
        out, replaced = occlusion_fill(values[None], anchors[None], focal_baseline)
        assert not replaced.any()
        np.testing.assert_array_equal(out[0], values)


def _occlusion_fill_per_pixel(depth: np.ndarray, anchored: np.ndarray, focal_baseline: float,
                              slack: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The definition, pixel by pixel: bounds are the nearest anchors left and right in the row."""
    out, replaced = depth.copy(), np.zeros(depth.shape, bool)
    present = np.isfinite(depth)
    anchors = anchored & present
    for row in range(depth.shape[0]):
        for column in np.flatnonzero(present[row] & ~anchors[row]):
            left = [c for c in range(column, -1, -1) if anchors[row, c]]
            right = [c for c in range(column, depth.shape[1]) if anchors[row, c]]
            if not left or not right or not present[row, left[0]:right[0] + 1].all():
                continue
            far, near = depth[row, left[0]], depth[row, right[0]]
            jump = focal_baseline / near - focal_baseline / far
            if far > near and right[0] - left[0] - 1 <= jump + slack:
                out[row, column], replaced[row, column] = far, True
    return out, replaced


def test_occlusion_fill_is_the_per_pixel_definition() -> None:
    from ddl_core.fill import occlusion_fill
    rng = np.random.default_rng(5)
    for _ in range(5):
        depth = rng.choice(np.array([2.0, 3.0, 10.0, 40.0], np.float32), size=(12, 40))
        depth[rng.random(depth.shape) < 0.05] = nan
        anchored = rng.random(depth.shape) < 0.5
        expected = _occlusion_fill_per_pixel(depth, anchored, 40.0)
        assert expected[1].sum() > 5                      # some strips replaced: the test has teeth
        filled, replaced = occlusion_fill(depth, anchored, 40.0)
        np.testing.assert_array_equal(replaced, expected[1])
        np.testing.assert_array_equal(filled, expected[0])

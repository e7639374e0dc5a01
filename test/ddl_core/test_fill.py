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

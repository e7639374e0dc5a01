"""Hole filling for depth maps: the row-wise background interpolation of the KITTI stereo devkit.

A stereo matcher leaves holes where it cannot match (occlusions, the left border whose match lies
outside the right image, textureless regions). KITTI scores sparse methods densely by filling each
hole along its row with the *farther* of its two neighbouring estimates (the background is what an
occlusion hides), extrapolating at the row ends, then filling what is left (rows with no estimate)
from the nearest filled row. The same fill serves as the dense output option of the estimator, so a
method's dense score and a user's dense map mean the same thing.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ['background_fill']


def _fill_rows(values: npt.NDArray[np.float32], valid: npt.NDArray[np.bool_]) -> npt.NDArray[np.float32]:
    """Fill invalid entries of each row with max(previous valid, next valid); rows without any stay NaN."""
    height, width = values.shape
    columns = np.broadcast_to(np.arange(width), (height, width))
    # Index of the last valid column at or before each column (-1: none), and the first at or after.
    previous = np.maximum.accumulate(np.where(valid, columns, -1), axis=1)
    following = np.minimum.accumulate(np.where(valid, columns, width)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(height)[:, None]
    before = np.where(previous >= 0, values[rows, np.clip(previous, 0, width - 1)], np.nan)
    after = np.where(following < width, values[rows, np.clip(following, 0, width - 1)], np.nan)
    background = np.fmax(before, after)          # fmax: a missing side gives way to the other
    return np.where(valid, values, background).astype(np.float32)


def background_fill(depth: npt.ArrayLike) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """(filled depth, was_hole) for a depth map (H, W) in metres with NaN/inf/<=0 = no estimate.

    Each hole takes the larger (farther) depth of its nearest estimates left and right in its row;
    at a row end, the one estimate it has. Rows with no estimate at all take the nearest filled row.
    An all-hole map is returned unchanged (nothing to fill from).
    """
    values = np.asarray(depth, dtype=np.float32)
    if values.ndim != 2:
        raise ValueError(f'depth must be (H, W), got shape {values.shape}')
    with np.errstate(invalid='ignore'):
        valid = np.isfinite(values) & (values > 0)
    hole = ~valid
    if valid.all() or not valid.any():
        return values.copy(), hole
    filled = _fill_rows(values, valid)
    row_has: npt.NDArray[np.bool_] = np.asarray(valid.any(axis=1))
    if not row_has.all():
        filled = _fill_rows(filled.T.copy(), np.broadcast_to(row_has[None, :], filled.T.shape)).T
    return np.ascontiguousarray(filled, dtype=np.float32), hole

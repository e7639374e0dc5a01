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

__all__ = ['OCCLUSION_SLACK', 'background_fill', 'occlusion_fill']

#: px beyond the disparity jump an occlusion run may be wide (``occlusion_fill``).
OCCLUSION_SLACK = 1.0


def _row_neighbours(marked: npt.NDArray[np.bool_]) -> tuple[npt.NDArray[np.int_], npt.NDArray[np.int_]]:
    """Per pixel, the column of the last ``marked`` pixel at or before it in its row (-1: none) and
    of the first at or after it (width: none)."""
    height, width = marked.shape
    columns = np.broadcast_to(np.arange(width), (height, width))
    previous = np.maximum.accumulate(np.where(marked, columns, -1), axis=1)
    following = np.minimum.accumulate(np.where(marked, columns, width)[:, ::-1], axis=1)[:, ::-1]
    return previous, following


def _fill_rows(values: npt.NDArray[np.float32], valid: npt.NDArray[np.bool_]) -> npt.NDArray[np.float32]:
    """Fill invalid entries of each row with max(previous valid, next valid); rows without any stay NaN."""
    height, width = values.shape
    previous, following = _row_neighbours(valid)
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


def occlusion_fill(depth: npt.ArrayLike, anchored: npt.ArrayLike, focal_baseline: float, *,
                   slack: float = OCCLUSION_SLACK) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """(depth, replaced): runs that look like occlusions take the background's depth.

    ``depth`` (H, W) metres, NaN = none; ``anchored`` (H, W) marks trusted estimates (e.g. kept
    stereo matches). In the left image the strip a foreground object hides from the right camera
    lies just left of the object's left edge, and is as wide as the jump in disparity there. So a
    run of unanchored estimates in a row, bounded by anchored ones, whose left bound is farther
    than its right and whose width is at most fB / z_right - fB / z_left + ``slack`` px, is
    such a strip: it takes the left (background) bound's depth. Nothing else changes; no hole is
    filled (a NaN inside a run disqualifies it).
    """
    values = np.asarray(depth, dtype=np.float32)
    anchors = np.asarray(anchored, dtype=bool)
    if values.ndim != 2 or anchors.shape != values.shape:
        raise ValueError(f'depth and anchored must be (H, W) of one size, got {values.shape} and {anchors.shape}')
    if not focal_baseline > 0 or slack < 0:
        raise ValueError(f'focal_baseline must be > 0 and slack >= 0, got {focal_baseline} and {slack}')
    height, width = values.shape
    present = np.isfinite(values)
    anchors = anchors & present
    # Per row, with a missing column at each end: 0 missing, 1 anchored, 2 a present unanchored
    # estimate. A candidate strip is a run of 2s with a 1 at each end (a 0 would be a gap).
    kind = np.zeros((height, width + 2), np.int8)
    kind[:, 1:-1] = np.where(anchors, 1, np.where(present, 2, 0))
    flat = kind.ravel()
    loose = flat == 2
    edges = np.diff(loose.view(np.int8))
    starts, ends = np.flatnonzero(edges == 1) + 1, np.flatnonzero(edges == -1)   # ends: the run's last
    replaced = np.zeros(flat.shape, bool)
    result = np.pad(values, ((0, 0), (1, 1)), constant_values=np.nan).ravel()
    if starts.size:
        bounded = (flat[starts - 1] == 1) & (flat[ends + 1] == 1)
        starts, ends = starts[bounded], ends[bounded]
        far, near = result[starts - 1], result[ends + 1]
        with np.errstate(divide='ignore', invalid='ignore'):
            jump = focal_baseline / near - focal_baseline / far
            strip = (far > near) & ((ends - starts + 1) <= jump + slack)
        starts, lengths, far = starts[strip], (ends - starts + 1)[strip], far[strip]
        offset = np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        pixels = np.repeat(starts, lengths) + offset
        replaced[pixels] = True
        result[pixels] = np.repeat(far, lengths)
    replaced_map = replaced.reshape(height, width + 2)[:, 1:-1]
    return np.ascontiguousarray(result.reshape(height, width + 2)[:, 1:-1], np.float32), np.ascontiguousarray(replaced_map)

"""The loops of ``ddl_core.temporal``: the forward warp and the fusion."""
from __future__ import annotations

import numba
import numpy as np

__all__ = ['fuse', 'warp']


@numba.njit(cache=True, nogil=True, error_model='numpy')
def warp(depth, sigma, ray_x, ray_y, rotation, translation, fx, fy, cx, cy, warped_depth, warped_sigma):  # type: ignore[no-untyped-def]
    """``ddl_core.temporal.warp_depth``'s loop: each point z * ray moved to z * (R @ ray) + t and projected to its
    nearest pixel, z-buffered (the nearest stays)."""
    height, width = depth.shape
    r, t = rotation, translation
    for row in range(height):
        y = ray_y[row]
        for column in range(width):
            z = depth[row, column]
            s = sigma[row, column]
            if not (z > 0 and s < np.inf):         # NaN fails both
                continue
            x = ray_x[column]
            moved_z = z * (r[2, 0] * x + r[2, 1] * y + r[2, 2]) + t[2]
            if not moved_z > 1e-6:               # behind the new camera (or an infinite depth: NaN)
                continue
            u = (z * (r[0, 0] * x + r[0, 1] * y + r[0, 2]) + t[0]) / moved_z * fx + cx + 0.5
            v = (z * (r[1, 0] * x + r[1, 1] * y + r[1, 2]) + t[1]) / moved_z * fy + cy + 0.5
            if not (u >= 0 and u < width and v >= 0 and v < height):
                continue
            target_row, target_column = int(v), int(u)     # the nearest pixel (u, v >= 0 here)
            landed = np.float32(moved_z)
            there = warped_depth[target_row, target_column]
            if there == there and there < landed:
                continue                         # a nearer point is there (of equal ones, the last stays)
            warped_depth[target_row, target_column] = landed
            warped_sigma[target_row, target_column] = s


@numba.njit(cache=True, nogil=True, error_model='numpy')
def fuse(new, new_sigma, history, history_sigma, history_variance_per_z2, history_variance_added, low, high,  # type: ignore[no-untyped-def]
          gate, max_history_weight, max_relative_sigma, depth, sigma, fused, disagree):
    """Per pixel: ``new`` fused with ``history`` in inverse depth by inverse variance where the two
    agree within ``gate`` sigmas and both have a weight; ``new`` (and ``new_sigma``) elsewhere, also
    where either depth is missing (NaN). History outside [low, high] is none. History's depth
    variance is its sigma squared plus ``history_variance_per_z2`` x Z^2 (the motion's error) plus
    ``history_variance_added``; its weight is at most ``max_history_weight`` times the new value's (in
    inverse depth); a new value whose sigma is more than ``max_relative_sigma`` of its depth is not
    fused (the gate cannot check history against it). ``disagree``: where both depths and a finite
    new variance are there and the gate says no. Flat arrays."""
    for i in range(new.size):
        z_new, z_history = new[i], history[i]
        depth[i], sigma[i], fused[i], disagree[i] = z_new, new_sigma[i], False, False
        if not (z_history >= low and z_history <= high):      # NaN fails too
            continue
        q_new, q_history = 1.0 / z_new, 1.0 / z_history
        # Inverse-depth variance = depth variance / Z^4 (d(1/Z) = dZ / Z^2).
        q_new_squared, q_history_squared = q_new * q_new, q_history * q_history
        var_new = new_sigma[i] * new_sigma[i] * q_new_squared * q_new_squared
        history_variance = (history_sigma[i] * history_sigma[i] + history_variance_per_z2 * z_history * z_history
                            + history_variance_added)
        var_history = history_variance * q_history_squared * q_history_squared
        difference = (q_new - q_history) * (q_new - q_history)
        limit = (var_history + var_new) * gate * gate
        if difference > limit:
            disagree[i] = True
            continue
        if not (difference <= limit and var_new > 0 and var_new <= max_relative_sigma * max_relative_sigma * q_new_squared):
            continue                              # NaN, no weight, or too vague to check history against
        if max_history_weight < np.inf:
            var_history = max(var_history, var_new / max_history_weight) if max_history_weight > 0 else np.inf
        if not (var_history > 0 and var_history < np.inf):
            continue
        var_new = min(var_new, 1e30)              # an infinite sigma: history's value alone
        total = var_new + var_history
        # q = (q_new / var_new + q_history / var_history) / (1 / var_new + 1 / var_history), no reciprocals.
        fused_depth = total / (q_new * var_history + q_history * var_new)
        depth[i] = fused_depth
        sigma[i] = np.sqrt(var_new * var_history / total) * fused_depth * fused_depth
        fused[i] = True

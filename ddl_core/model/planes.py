"""Depth planes of the cost volume and the value space the network regresses in.

The network regresses a *value* per pixel: depth in metres (depth supervision, the paper) or
disparity in pixels without the cx offset, ``fB / depth`` (disparity supervision, the paper's
Baseline). Candidates are always compared at right-image columns ``x - (fB / depth + cx_offset)``.
"""
from __future__ import annotations

import torch
from torch import Tensor

__all__ = ['depth_to_value', 'make_depth_planes', 'soft_argmax', 'value_to_depth', 'value_to_disparity']


def make_depth_planes(min_depth: float | Tensor, max_depth: float | Tensor, num_planes: int, *,
                      sampling: str, focal_baseline: Tensor) -> Tensor:
    """(B, D) depths (m, ascending) of the cost volume's fronto-parallel planes, i = 0 .. D-1.

    * ``depth``: uniform in depth, the paper's sampling (Sec. 3.2).
    * ``disparity``: uniform in disparity between the disparities of d_min and d_max (the paper's
      Baseline), for each sample's ``focal_baseline``.

    Both ends are planes: d_0 = d_min and d_{D-1} = d_max, so spacing is range / (D - 1). (The paper
    writes range / D, which leaves d_max itself unsampled; including it makes the output range
    exactly [d_min, d_max].) ``min_depth``/``max_depth``: one range for the batch, or (B,) tensors,
    one range per sample; ``focal_baseline``: (B,) px*m.
    """
    if int(num_planes) != num_planes or num_planes < 2:
        raise ValueError(f'num_planes must be an integer >= 2, got {num_planes!r}')
    steps = torch.arange(num_planes, dtype=focal_baseline.dtype,
                         device=focal_baseline.device) / (num_planes - 1)
    batch = focal_baseline.shape[0]
    low = torch.as_tensor(min_depth, dtype=focal_baseline.dtype, device=focal_baseline.device).reshape(-1, 1)
    high = torch.as_tensor(max_depth, dtype=focal_baseline.dtype, device=focal_baseline.device).reshape(-1, 1)
    if not torch.jit.is_tracing() and not bool(((low > 0) & (high > low)).all()):
        raise ValueError(f'need 0 < min_depth < max_depth, got {min_depth}, {max_depth}')
    if sampling == 'depth':
        planes = low + steps.unsqueeze(0) * (high - low)
        return planes.expand(batch, num_planes)
    if sampling == 'disparity':
        # Uniform in disparity between the disparities of min_depth and max_depth.
        largest = focal_baseline.unsqueeze(1) / low
        smallest = focal_baseline.unsqueeze(1) / high
        return focal_baseline.unsqueeze(1) / (largest - steps * (largest - smallest))
    raise ValueError(f"sampling must be 'depth' or 'disparity', got {sampling!r}")


def depth_to_value(depth: Tensor, focal_baseline: Tensor, space: str) -> Tensor:
    """Depth (m) -> regression value. ``focal_baseline`` broadcasts against ``depth``."""
    return depth if space == 'depth' else focal_baseline / depth


def value_to_depth(value: Tensor, focal_baseline: Tensor, space: str) -> Tensor:
    return value if space == 'depth' else focal_baseline / value


def value_to_disparity(value: Tensor, focal_baseline: Tensor, space: str) -> Tensor:
    """Regression value -> disparity in px *without* the cx offset."""
    return focal_baseline / value if space == 'depth' else value


def soft_argmax(probability: Tensor, values: Tensor) -> Tensor:
    """The expectation sum_i value_i * p_i over dim 1 (paper eqs. 3 and 5): (B, N, H, W) -> (B, 1, H, W).

    ``values`` broadcasts against ``probability``: (B, N, 1, 1) plane values or (B, N, H, W) candidates.
    """
    return (probability * values).sum(1, keepdim=True)

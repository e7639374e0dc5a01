"""Depth planes of the cost volume and the value space the network regresses in.

The network regresses a *value* per pixel: depth in metres (depth supervision, the paper) or
disparity in pixels without the cx offset, ``fB / depth`` (disparity supervision, the paper's
Baseline). Candidates are always compared at right-image columns ``x - (fB / depth + cx_offset)``.
"""
from __future__ import annotations

import torch
from torch import Tensor

__all__ = ['make_depth_planes', 'value_to_depth', 'value_to_disparity', 'depth_to_value']


def make_depth_planes(min_depth: float | Tensor, max_depth: float | Tensor, num_planes: int, *,
                      sampling: str, focal_baseline: Tensor) -> Tensor:
    """(B, D) plane depths, ascending, both ends included (see ddl_core.geometry.depth_planes).

    ``min_depth``/``max_depth``: one range for the batch, or (B,) tensors, one range per sample.
    """
    steps = torch.arange(num_planes, dtype=focal_baseline.dtype,
                         device=focal_baseline.device) / (num_planes - 1)
    batch = focal_baseline.shape[0]
    low = torch.as_tensor(min_depth, dtype=focal_baseline.dtype, device=focal_baseline.device).reshape(-1, 1)
    high = torch.as_tensor(max_depth, dtype=focal_baseline.dtype, device=focal_baseline.device).reshape(-1, 1)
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

"""Sub-pixel sampling of right-image features at per-pixel columns (horizontal warping).

Rectified stereo only ever moves along rows, so instead of a generic 5-D ``grid_sample`` we gather
the two neighbouring integer columns and interpolate linearly. Columns outside the image read zero.
Gradients flow to the features and, through the interpolation weight, to the columns.
"""
from __future__ import annotations

import torch
from torch import Tensor

__all__ = ['candidate_columns', 'sample_columns']


def sample_columns(features: Tensor, columns: Tensor) -> Tensor:
    """Sample ``features`` (B, C, H, W) at ``columns`` (B, K, H or 1, W) -> (B, C, K, H, W).

    ``columns[b, k, y, x]`` is the (fractional) column of row y read for output pixel (y, x).
    """
    batch, channels, height, width = features.shape
    columns = columns.expand(batch, columns.shape[1], height, width)
    left_col = torch.floor(columns)
    right_weight = columns - left_col
    left_weight = 1.0 - right_weight
    left_index = left_col.long()
    right_index = left_index + 1
    # Zero weight for taps outside the image (and clamp their index to stay in bounds).
    left_weight = left_weight * ((left_index >= 0) & (left_index < width)).to(features.dtype)
    right_weight = right_weight * ((right_index >= 0) & (right_index < width)).to(features.dtype)
    left_index = left_index.clamp(0, width - 1)
    right_index = right_index.clamp(0, width - 1)
    count = columns.shape[1]
    source = features.unsqueeze(2).expand(batch, channels, count, height, width)
    shape = (batch, channels, count, height, width)
    left = torch.gather(source, 4, left_index.unsqueeze(1).expand(shape))
    right = torch.gather(source, 4, right_index.unsqueeze(1).expand(shape))
    return left * left_weight.unsqueeze(1) + right * right_weight.unsqueeze(1)


def candidate_columns(disparity: Tensor, width: int) -> Tensor:
    """Right-image columns ``x - disparity`` for disparities (B, K, H or 1, W or 1), x = 0..W-1."""
    x = torch.arange(width, device=disparity.device, dtype=disparity.dtype)
    return x - disparity

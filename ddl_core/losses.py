"""Training losses: L1 on depth (the paper) or on disparity (the Baseline), on both stages."""
from __future__ import annotations

import torch
from torch import Tensor

from ddl_core.model.ddlnet import DDLOutput

__all__ = ['masked_l1', 'stage_losses', 'valid_depth_mask']


def valid_depth_mask(depth: Tensor, *, min_depth: float | None = None,
                     max_depth: float | None = None) -> Tensor:
    """True where ground truth is a finite positive depth (0, NaN, +-inf never count), optionally in range."""
    mask = torch.isfinite(depth) & (depth > 0)
    if min_depth is not None:
        mask &= depth >= min_depth
    if max_depth is not None:
        mask &= depth <= max_depth
    return mask


def masked_l1(prediction: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean |prediction - target| over ``mask``; 0 (with gradient) when the mask is empty."""
    count = mask.sum()
    safe_target = torch.where(mask, target, torch.zeros_like(target))
    total = (torch.abs(prediction - safe_target) * mask).sum()
    return total / count.clamp(min=1)


def stage_losses(output: DDLOutput, depth_gt: Tensor, *, supervision: str,
                 focal_baseline: Tensor, min_depth: float | None = None,
                 max_depth: float | None = None) -> tuple[Tensor, Tensor]:
    """(final-stage, coarse-stage) L1 losses, in metres (depth) or pixels (disparity supervision).

    depth_gt: (B, H, W) metres; focal_baseline: (B,) px*m.
    """
    mask = valid_depth_mask(depth_gt, min_depth=min_depth, max_depth=max_depth)
    if supervision == 'depth':
        return (masked_l1(output.depth, depth_gt, mask), masked_l1(output.coarse_depth, depth_gt, mask))
    if supervision != 'disparity':
        raise ValueError(f"supervision must be 'depth' or 'disparity', got {supervision!r}")
    fb = focal_baseline.view(-1, 1, 1)
    target = fb / torch.where(mask, depth_gt, torch.ones_like(depth_gt))
    return (masked_l1(fb / output.depth, target, mask), masked_l1(fb / output.coarse_depth, target, mask))

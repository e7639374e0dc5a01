"""Hints inside the network (guided DDL-Net): pooled to each stage's resolution, a Gaussian over planes.

Guided Stereo Matching (Poggi et al., CVPR 2019) multiplies each disparity's cost features by
``(1 - v) + v k exp(-(d - h)^2 / (2 c^2))`` for a hint h with validity v. In a depth-plane volume
every plane has a known depth, so the same bump is a Gaussian over the planes around the hint's
depth, ``G_i = exp(-(z_h - z_i)^2 / (2 s_i^2))``, with ``s_i`` the local plane spacing (one plane:
whatever the range or count, the bump covers the planes next to the hint). Guided DDL-Net adds it
(never multiplies: a multiplied volume broke an untrained network) in three places, all zero or
identity at initialisation so a checkpoint without hints starts exactly where it was:

* the aggregation's features: a zero-initialised conv of ``v G`` (``Aggregation.hint_conv``);
* the coarse scores: ``gain * log(1 + 9 v G)`` (``CoarseDepthEstimation.hint_gain``, 1 at init: the
  probed untrained form);
* AGDR: SU sees ``[v, v (h - coarse)]`` (zero-initialised input channels) and the candidate scores
  get ``gain * log(1 + 9 v G_k)`` over the five candidates (``hint_gain`` 0 at init).
"""
from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ['PooledHints', 'hint_bump', 'plane_gaussian', 'pool_hints']

#: k - 1 of Guided Stereo's k = 10: the bump's height over the unguided score.
_BUMP = 9.0


class PooledHints(NamedTuple):
    depth: Tensor    # (B, 1, h, w) metres; 0 where there is no hint
    weight: Tensor   # (B, 1, h, w) in [0, 1]: the confidence-weighted share of the cell with a hint


def pool_hints(depth: Tensor, confidence: Tensor, stride: int, focal_baseline: Tensor) -> PooledHints:
    """Full-resolution hints (B, 1, H, W) -> cells of ``stride`` px (H, W multiples of it).

    A cell's hint is the confidence-weighted mean *disparity* of its hinted pixels (a mean of depths
    would lean to the far side), and its weight the mean confidence over the whole cell.
    ``depth`` may hold NaN or 0 where ``confidence`` is 0.
    """
    fb = focal_baseline.reshape(-1, 1, 1, 1)
    valid = (confidence > 0) & torch.isfinite(depth) & (depth > 0)
    weight = torch.where(valid, confidence, torch.zeros_like(confidence))
    inverse = torch.where(valid, fb / torch.where(valid, depth, torch.ones_like(depth)), torch.zeros_like(depth))
    if stride > 1:
        weighted = F.avg_pool2d(weight * inverse, stride)
        weight = F.avg_pool2d(weight, stride)
    else:
        weighted = weight * inverse
    has = weight > 1e-6
    pooled = torch.where(has, fb / torch.where(has, weighted / weight.clamp(min=1e-6), torch.ones_like(weight)),
                         torch.zeros_like(weight))
    return PooledHints(depth=pooled, weight=torch.where(has, weight, torch.zeros_like(weight)))


def plane_gaussian(hints: PooledHints, depth_planes: Tensor) -> Tensor:
    """``v G`` over the planes: (B, D, h, w), G_i = exp(-(z_h - z_i)^2 / (2 s_i^2)), s_i the spacing."""
    planes = depth_planes.unsqueeze(-1).unsqueeze(-1)                     # (B, D, 1, 1)
    gaps = planes[:, 1:] - planes[:, :-1]
    spacing = torch.cat((gaps[:, :1], 0.5 * (gaps[:, 1:] + gaps[:, :-1]), gaps[:, -1:]), 1)
    distance = (hints.depth - planes) / spacing
    return hints.weight * torch.exp(-0.5 * distance * distance)


def hint_bump(weighted_gaussian: Tensor) -> Tensor:
    """log(1 + 9 v G): a soft form of the log of Guided Stereo's factor (1 - v) + v k G that raises
    the planes near a hint and never vetoes the others (a wrong hint can be outvoted)."""
    return torch.log1p(_BUMP * weighted_gaussian)

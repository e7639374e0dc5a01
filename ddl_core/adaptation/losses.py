"""Self-supervised losses for adapting the network to a camera without ground truth.

* proxy labels: L1 in depth against a classical matcher's confident pixels (Tonioni et al.,
  TPAMI 2019), weighted by their confidence;
* photometric reconstruction: the right image warped to the left by the predicted depth, compared
  with SSIM + L1 (Monodepth-style, alpha 0.85), masked where the match leaves the right image and
  where the left pixel is occluded in the right view;
* edge-aware smoothness of inverse depth (mean-normalised), weaker across image edges.

All take (B, 3, H, W) images in [0, 1] and (B, H, W) depth in metres.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from ddl_core.model.warping import candidate_columns, sample_columns

__all__ = ['edge_aware_smoothness', 'occlusion_mask', 'photometric_loss', 'proxy_label_loss',
           'ssim_distance', 'warp_right_to_left']

SSIM_WEIGHT = 0.85     # Monodepth's mix of (1 - SSIM) / 2 and L1


def _disparity(depth: Tensor, focal_baseline: Tensor, cx_offset: Tensor) -> Tensor:
    """Column shift x_l - x_r of each left pixel (B, 1, H, W)."""
    return focal_baseline.view(-1, 1, 1, 1) / depth.unsqueeze(1) + cx_offset.view(-1, 1, 1, 1)


def warp_right_to_left(right: Tensor, depth: Tensor, focal_baseline: Tensor,
                       cx_offset: Tensor) -> tuple[Tensor, Tensor]:
    """(right image read at each left pixel's match (B, C, H, W), in-view mask (B, H, W))."""
    width = right.shape[-1]
    columns = candidate_columns(_disparity(depth, focal_baseline, cx_offset), width)
    warped = sample_columns(right, columns)[:, :, 0]
    in_view = (columns[:, 0] >= 0) & (columns[:, 0] <= width - 1)
    return warped, in_view


def occlusion_mask(depth: Tensor, focal_baseline: Tensor, cx_offset: Tensor) -> Tensor:
    """True where a left pixel is visible in the right view (B, H, W).

    Along a row, left pixel x lands at x_r = x - d(x). A pixel is occluded when a pixel to its
    right lands at (or left of) the same place with a larger disparity: it is nearer and covers it.
    So: visible iff x_r(x) < min over x' > x of x_r(x') (a running minimum from the right).
    """
    with torch.no_grad():
        width = depth.shape[-1]
        landing = candidate_columns(_disparity(depth, focal_baseline, cx_offset), width)[:, 0]
        flipped = torch.flip(landing, dims=[-1])
        running_min = torch.cummin(flipped, dim=-1).values
        # The minimum over pixels strictly to the right: shift by one, +inf for the last column.
        after = torch.cat((torch.full_like(running_min[..., :1], float('inf')), running_min[..., :-1]), -1)
        after = torch.flip(after, dims=[-1])
        return landing < after


def ssim_distance(x: Tensor, y: Tensor) -> Tensor:
    """(1 - SSIM) / 2 per pixel over 3x3 windows, averaged over channels: (B, H, W) in [0, 1]."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    pad = (1, 1, 1, 1)
    x, y = F.pad(x, pad, mode='reflect'), F.pad(y, pad, mode='reflect')
    mu_x, mu_y = F.avg_pool2d(x, 3, 1), F.avg_pool2d(y, 3, 1)
    sigma_x = F.avg_pool2d(x * x, 3, 1) - mu_x ** 2
    sigma_y = F.avg_pool2d(y * y, 3, 1) - mu_y ** 2
    sigma_xy = F.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    ssim = ((2 * mu_x * mu_y + c1) * (2 * sigma_xy + c2)) / ((mu_x ** 2 + mu_y ** 2 + c1) * (sigma_x + sigma_y + c2))
    return ((1 - ssim) / 2).clamp(0, 1).mean(1)


def photometric_loss(left: Tensor, right: Tensor, depth: Tensor, focal_baseline: Tensor,
                     cx_offset: Tensor) -> tuple[Tensor, Tensor]:
    """(mean SSIM+L1 reconstruction error over visible in-view pixels, that mask (B, H, W))."""
    warped, in_view = warp_right_to_left(right, depth, focal_baseline, cx_offset)
    mask = in_view & occlusion_mask(depth, focal_baseline, cx_offset)
    error = SSIM_WEIGHT * ssim_distance(left, warped) + (1 - SSIM_WEIGHT) * (left - warped).abs().mean(1)
    return (error * mask).sum() / mask.sum().clamp(min=1), mask


def proxy_label_loss(depth: Tensor, proxy_depth: Tensor, confidence: Tensor) -> Tensor:
    """Confidence-weighted mean |depth - proxy| over pixels with a proxy (finite, confidence > 0)."""
    valid = torch.isfinite(proxy_depth) & (confidence > 0)
    weight = torch.where(valid, confidence, torch.zeros_like(confidence))
    target = torch.where(valid, proxy_depth, depth.detach())
    return (weight * (depth - target).abs()).sum() / weight.sum().clamp(min=1e-6)


def edge_aware_smoothness(depth: Tensor, image: Tensor) -> Tensor:
    """Mean |grad(1/depth)| / mean(1/depth), down-weighted by exp(-|grad image|) (B, H, W) -> scalar."""
    inverse = 1.0 / depth.clamp(min=1e-3)
    inverse = inverse / inverse.mean(dim=(1, 2), keepdim=True).clamp(min=1e-6)
    grey = image.mean(1)
    dx = (inverse[:, :, 1:] - inverse[:, :, :-1]).abs() * torch.exp(-(grey[:, :, 1:] - grey[:, :, :-1]).abs() * 10)
    dy = (inverse[:, 1:] - inverse[:, :-1]).abs() * torch.exp(-(grey[:, 1:] - grey[:, :-1]).abs() * 10)
    return dx.mean() + dy.mean()

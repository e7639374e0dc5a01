"""Training losses: L1 on depth (the paper) or on disparity (the Baseline), on both stages."""
from __future__ import annotations

import torch
from torch import Tensor

from ddl_core.model.ddlnet import DDLOutput

__all__ = ['hint_trust_losses', 'hole_loss', 'masked_l1', 'stage_losses', 'uncertainty_loss', 'valid_depth_mask']


def valid_depth_mask(depth: Tensor, *, min_depth: float | Tensor | None = None,
                     max_depth: float | Tensor | None = None) -> Tensor:
    """True where ground truth is a finite positive depth (0, NaN, +-inf never count), optionally in range.

    depth: (B, H, W); a range is one number or (B,) tensors, one per sample.
    """
    mask = torch.isfinite(depth) & (depth > 0)
    if min_depth is not None:
        mask &= depth >= _per_sample(min_depth, depth)
    if max_depth is not None:
        mask &= depth <= _per_sample(max_depth, depth)
    return mask


def _per_sample(bound: float | Tensor, depth: Tensor) -> float | Tensor:
    return bound.view(-1, 1, 1) if isinstance(bound, Tensor) else bound


def masked_l1(prediction: Tensor, target: Tensor, mask: Tensor, *,
              sample_weight: Tensor | None = None) -> Tensor:
    """Mean |prediction - target| over ``mask`` (B, H, W), each sample's errors times its
    ``sample_weight`` (B,) if given; 0 (with gradient) when the mask is empty."""
    count = mask.sum()
    safe_target = torch.where(mask, target, torch.zeros_like(target))
    error = torch.abs(prediction - safe_target) * mask
    if sample_weight is not None:
        error = error * sample_weight.view(-1, 1, 1)
    return error.sum() / count.clamp(min=1)


def stage_losses(output: DDLOutput, depth_gt: Tensor, *, supervision: str,
                 focal_baseline: Tensor, min_depth: float | Tensor | None = None,
                 max_depth: float | Tensor | None = None,
                 sample_weight: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """(final-stage, coarse-stage) L1 losses, in metres (depth) or pixels (disparity supervision).

    depth_gt: (B, H, W) metres; focal_baseline: (B,) px*m; sample_weight: (B,) (depth only).
    """
    mask = valid_depth_mask(depth_gt, min_depth=min_depth, max_depth=max_depth)
    if supervision == 'depth':
        return (masked_l1(output.depth, depth_gt, mask, sample_weight=sample_weight),
                masked_l1(output.coarse_depth, depth_gt, mask, sample_weight=sample_weight))
    if supervision != 'disparity':
        raise ValueError(f"supervision must be 'depth' or 'disparity', got {supervision!r}")
    fb = focal_baseline.view(-1, 1, 1)
    target = fb / torch.where(mask, depth_gt, torch.ones_like(depth_gt))
    return (masked_l1(fb / output.depth, target, mask), masked_l1(fb / output.coarse_depth, target, mask))


def hole_loss(depth: Tensor, hint_depth: Tensor, hint_confidence: Tensor, depth_gt: Tensor, *,
              min_depth: float | Tensor | None = None, max_depth: float | Tensor | None = None,
              sample_weight: Tensor | None = None) -> Tensor:
    """L1 of the final depth where the ground truth is known and no hint is (the hint is NaN or has
    no confidence): the pixels whose published depth is the network's alone when every hint is
    kept. In metres, for depth supervision (the guided recipe's). depth, depth_gt: (B, H, W) m;
    hint_depth, hint_confidence: (B, 1, H, W)."""
    no_hint = ~torch.isfinite(hint_depth[:, 0]) | (hint_confidence[:, 0] <= 0)
    mask = valid_depth_mask(depth_gt, min_depth=min_depth, max_depth=max_depth) & no_hint
    return masked_l1(depth, depth_gt, mask, sample_weight=sample_weight)


def uncertainty_loss(output: DDLOutput, depth_gt: Tensor, *, min_depth: Tensor, max_depth: Tensor) -> tuple[Tensor, Tensor]:
    """(likelihood term, unknown term) that make the scale uncertainty mean something.

    * Where ground truth exists: the Laplace negative log-likelihood of the final depth's error with
      scale SU, ``|e| / SU + log SU``, with the error detached, so SU learns to match the error
      while the depth itself keeps the paper's plain L1.
    * Where no depth exists at all (sky; NaN in the ground truth): ``relu(log(span) - log SU)``,
      which pushes SU up to the depth range's span there: "unknown" instead of a confident guess.

    depth_gt: (B, H, W) metres, NaN where there is no depth; min/max_depth: (B,) the samples' ranges.
    """
    scale = output.scale_uncertainty.clamp(min=1e-3)
    known = valid_depth_mask(depth_gt, min_depth=min_depth, max_depth=max_depth)
    error = torch.abs(output.depth - torch.where(known, depth_gt, output.depth)).detach()
    nll = (error / scale + torch.log(scale)) * known
    likelihood = nll.sum() / known.sum().clamp(min=1)
    unknown = torch.isnan(depth_gt)
    span = (max_depth - min_depth).view(-1, 1, 1)
    push = torch.relu(torch.log(span) - torch.log(scale)) * unknown
    return likelihood, push.sum() / unknown.sum().clamp(min=1)


def hint_trust_losses(depth: Tensor, trust: Tensor, hint_depth: Tensor, depth_gt: Tensor, *,
                      min_depth: Tensor, max_depth: Tensor, focal_baseline: Tensor,
                      sample_weight: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """(L1 of the trust-weighted mix, weighted BCE of the trust) for a guided network.

    The mix ``trust * hint + (1 - trust) * depth`` is what the estimator publishes (hardened at
    ``hint_trust``). The BCE's target is 1 where the hint is within 1 px of disparity of the truth or
    at least as near as the network: a sub-pixel classical match is worth keeping even where a
    1/4-resolution network happens to be as close, so the head learns to reject outliers only. Each
    pixel's BCE weighs how much the choice matters: the two errors' difference over the depth, x20,
    in [0.1, 1]. A hint where the truth is the sky (+inf) has target 0 at full weight (SGBM's
    phantoms). depth, depth_gt: (B, H, W) m; trust, hint_depth: (B, 1, H, W) (NaN or 0 where no hint);
    focal_baseline: (B,) px m.
    """
    trust, hint = trust[:, 0], hint_depth[:, 0]
    known = valid_depth_mask(depth_gt, min_depth=min_depth, max_depth=max_depth)
    hinted = torch.isfinite(hint) & (hint > 0)
    safe_hint = torch.where(hinted, hint, depth.detach())
    mixed = torch.where(hinted, trust * safe_hint + (1.0 - trust) * depth, depth)
    target = torch.where(known, depth_gt, torch.ones_like(depth_gt))
    hint_error = torch.abs(safe_hint - target)
    network_error = torch.abs(depth.detach() - target)
    fb = focal_baseline.view(-1, 1, 1)
    within_a_pixel = torch.abs(fb / safe_hint - fb / target) <= 1.0
    keep = ((hint_error <= network_error) | within_a_pixel).to(trust.dtype)
    weight = (torch.abs(hint_error - network_error) / target * 20.0).clamp(0.1, 1.0)
    # A hint on the sky (no surface: +inf ground truth) is a phantom: distrust it, fully weighted.
    phantom = torch.isposinf(depth_gt) & hinted
    keep = torch.where(phantom, torch.zeros_like(keep), keep)
    weight = torch.where(phantom, torch.ones_like(weight), weight)
    scored = (known | phantom) & hinted
    bce = torch.nn.functional.binary_cross_entropy(trust.clamp(1e-4, 1 - 1e-4), keep, reduction='none') * weight
    return (masked_l1(mixed, depth_gt, known, sample_weight=sample_weight),
            (bce * scored).sum() / scored.sum().clamp(min=1))

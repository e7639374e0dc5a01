from __future__ import annotations

import pytest
import torch

from ddl_core.losses import hole_loss, masked_l1, uncertainty_loss
from ddl_core.model.ddlnet import DDLOutput


def output(depth: torch.Tensor, scale: torch.Tensor) -> DDLOutput:
    return DDLOutput(depth=depth, coarse_depth=depth, scale_uncertainty=scale, confidence=torch.ones_like(depth))


def test_likelihood_is_lowest_when_su_matches_the_error_and_sky_pushes_su_up() -> None:
    gt = torch.tensor([[[10.0, 20.0, float('nan')]]])
    depth = torch.tensor([[[12.0, 20.5, 5.0]]])
    low, high = torch.tensor([1.0]), torch.tensor([81.0])
    values = {}
    for su in (0.5, 1.0, 2.0, 4.0):
        scale = torch.tensor([[[su, su, 1.0]]], requires_grad=True)
        likelihood, unknown = uncertainty_loss(output(depth, scale), gt, min_depth=low, max_depth=high)
        values[su] = likelihood.item()
    # Mean error 1.25 m: the NLL is lower at SU 1 or 2 than at 0.5 or 4.
    assert min(values[1.0], values[2.0]) < min(values[0.5], values[4.0])
    scale = torch.tensor([[[1.0, 1.0, 1.0]]], requires_grad=True)
    likelihood, unknown = uncertainty_loss(output(depth, scale), gt, min_depth=low, max_depth=high)
    unknown.backward()
    assert scale.grad is not None and scale.grad[0, 0, 2] < 0 and scale.grad[0, 0, :2].eq(0).all()  # up, sky only
    wide = torch.tensor([[[1.0, 1.0, 90.0]]])
    assert uncertainty_loss(output(depth, wide), gt, min_depth=low, max_depth=high)[1].item() == 0.0
    # The depth gets no gradient from the likelihood (detached error): the paper's L1 alone trains it.
    depth_leaf = depth.clone().requires_grad_(True)
    likelihood, _ = uncertainty_loss(output(depth_leaf, torch.ones_like(depth)), gt, min_depth=low, max_depth=high)
    assert not likelihood.requires_grad


def test_sample_weights_scale_each_samples_errors() -> None:
    prediction = torch.tensor([[[1.0]], [[1.0]]])
    target = torch.tensor([[[2.0]], [[3.0]]])
    mask = torch.ones_like(prediction, dtype=torch.bool)
    assert masked_l1(prediction, target, mask).item() == 1.5
    assert masked_l1(prediction, target, mask, sample_weight=torch.tensor([2.0, 0.5])).item() == 1.5
    assert masked_l1(prediction, target, mask, sample_weight=torch.tensor([1.0, 0.0])).item() == 0.5


def test_hole_loss_scores_only_known_pixels_without_a_hint() -> None:
    truth = torch.full((1, 2, 3), 10.0)
    truth[0, 1, 2] = float('nan')                           # no ground truth there
    depth = torch.tensor([[[11.0, 14.0, 10.0], [10.0, 12.0, 99.0]]], requires_grad=True)
    hint = torch.full((1, 1, 2, 3), float('nan'))
    hint[0, 0, 0, 0] = 11.0                                  # a hint: not scored
    confidence = torch.isfinite(hint).float()
    confidence[0, 0, 0, 1] = 0.0                             # a value with no confidence is no hint
    hint[0, 0, 0, 1] = 14.0
    loss = hole_loss(depth, hint, confidence, truth)
    assert loss.item() == pytest.approx((4.0 + 0.0 + 0.0 + 2.0) / 4)
    loss.backward()
    assert depth.grad is not None and depth.grad[0, 0, 0] == 0 and depth.grad[0, 1, 2] == 0

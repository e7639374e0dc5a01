"""The hint-trust head and its losses."""
from __future__ import annotations

import pytest
import torch

from ddl_core.losses import hint_trust_losses
from ddl_core.model.trust import HintTrust, trust_features


def maps(value: float, shape=(1, 1, 8, 12)) -> torch.Tensor:
    return torch.full(shape, value)


def test_a_fresh_head_trusts_hints_and_gives_zero_without_one() -> None:
    torch.manual_seed(0)
    head = HintTrust()
    hint = maps(10.0)
    hint[..., :4] = float('nan')
    confidence = torch.where(torch.isnan(hint), 0.0, 1.0)
    trust = head(torch.rand(1, 3, 8, 12), maps(10.5), maps(0.5), hint, confidence, torch.tensor([500.0]))
    assert trust.shape == (1, 1, 8, 12)
    assert (trust[..., :4] == 0).all()
    assert torch.allclose(trust[..., 4:], torch.tensor(0.8808), atol=0.01)        # sigmoid(2)


def test_features_measure_the_disagreement_in_pixels() -> None:
    # fB 500: the network at 10 m is 50 px, the hint at 12.5 m is 40 px: 10 px apart -> 2.5 units of 4 px.
    features = trust_features(torch.zeros(1, 3, 4, 4), maps(10.0, (1, 1, 4, 4)), maps(0.2, (1, 1, 4, 4)),
                              maps(12.5, (1, 1, 4, 4)), maps(1.0, (1, 1, 4, 4)), torch.tensor([500.0]))
    assert features.shape == (1, 8, 4, 4)
    assert features[0, 1].unique().item() == pytest.approx(-2.0)            # signed, clipped at 2 units
    assert features[0, 2].unique().item() == pytest.approx(2.0)
    assert features[0, 3].unique().item() == pytest.approx(0.2 * 500 / 100 / 4)   # SU in px, in units


def test_losses_keep_hints_unless_they_are_outliers_the_network_beats() -> None:
    # fB 100: at 10 m one pixel of disparity is ~1 m of depth.
    truth = torch.full((1, 2, 3), 10.0)
    network = torch.tensor([[[10.0, 12.0, 10.0], [10.0, 10.0, 10.0]]])
    hint = torch.tensor([[[[14.0, 10.0, 10.5], [float('nan'), 10.0, 10.2]]]])
    trust = torch.full((1, 1, 2, 3), 0.5, requires_grad=True)
    mixed, bce = hint_trust_losses(network, trust, hint, truth, min_depth=torch.tensor([1.0]),
                                   max_depth=torch.tensor([80.0]), focal_baseline=torch.tensor([100.0]))
    # Mix errors: (14 + 10) / 2 -> 2; (10 + 12) / 2 -> 1; 0.25; no hint -> 0; 0; 0.1: mean 3.35 / 6.
    assert mixed.item() == pytest.approx(3.35 / 6)
    bce.backward()
    grad = trust.grad[0, 0]
    assert grad[0, 0] > 0                  # a 4 m outlier the network beats: distrust it
    assert grad[0, 1] < 0                  # the hint is right, the network off: trust it
    assert grad[0, 2] < 0                  # 0.5 px off but the network is exact: a sub-pixel match is kept
    assert grad[1, 0] == 0 and grad[1, 1] < 0
    assert abs(grad[1, 1]) < abs(grad[0, 1])   # a tie matters little (weight 0.1), a real difference fully


def test_losses_distrust_hints_on_the_sky() -> None:
    truth = torch.tensor([[[float('inf'), float('inf'), 10.0]]])
    network = torch.full((1, 1, 3), 70.0)
    hint = torch.tensor([[[[30.0, float('nan'), 10.0]]]])
    trust = torch.full((1, 1, 1, 3), 0.5, requires_grad=True)
    mixed, bce = hint_trust_losses(network, trust, hint, truth, min_depth=torch.tensor([1.0]),
                                   max_depth=torch.tensor([80.0]), focal_baseline=torch.tensor([100.0]))
    assert torch.isfinite(mixed) and torch.isfinite(bce)
    bce.backward()
    grad = trust.grad[0, 0, 0]
    assert grad[0] > 0                     # a hint 30 m away on the sky: distrust it
    assert grad[1] == 0                    # no hint: nothing to learn
    assert grad[2] < 0                     # a right hint: trust it

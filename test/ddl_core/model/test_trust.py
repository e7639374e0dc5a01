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


def test_losses_prefer_whichever_is_nearer_the_truth() -> None:
    truth = torch.full((1, 2, 2), 10.0)
    network = torch.tensor([[[10.0, 12.0], [10.0, 10.0]]])
    hint = torch.tensor([[[[14.0, 10.0], [float('nan'), 10.0]]]])
    trust = torch.full((1, 1, 2, 2), 0.5, requires_grad=True)
    mixed, bce = hint_trust_losses(network, trust, hint, truth, min_depth=torch.tensor([1.0]),
                                   max_depth=torch.tensor([80.0]))
    # Mix: (12 + 10) / 2 = 12 -> 2; (10 + 12) / 2 = 11 -> 1; no hint -> 0; 0 -> 0: mean 0.75.
    assert mixed.item() == pytest.approx(0.75)
    bce.backward()
    grad = trust.grad[0, 0]
    assert grad[0, 0] > 0 and grad[0, 1] < 0 and grad[1, 0] == 0     # distrust the bad hint, trust the good one
    assert grad[1, 1] < 0                                            # a tie counts for the hint

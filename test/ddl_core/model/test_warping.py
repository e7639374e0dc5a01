from __future__ import annotations

import torch

from ddl_core.model.warping import candidate_columns, sample_columns


def test_sample_columns_interpolates_and_zeroes_outside() -> None:
    row = torch.tensor([10.0, 20.0, 30.0, 40.0]).view(1, 1, 1, 4)
    columns = torch.tensor([[0.0, 1.25, 2.5, 3.0], [-0.5, -1.0, 3.5, 4.0]]).view(1, 2, 1, 4)
    out = sample_columns(row, columns)
    assert out.shape == (1, 1, 2, 1, 4)
    torch.testing.assert_close(out[0, 0, 0, 0], torch.tensor([10.0, 22.5, 35.0, 40.0]))
    # Half outside: only the inside tap counts (with its weight); fully outside reads zero.
    torch.testing.assert_close(out[0, 0, 1, 0], torch.tensor([5.0, 0.0, 20.0, 0.0]))


def test_candidate_columns_broadcast_over_rows() -> None:
    features = torch.arange(12.0).view(1, 1, 2, 6)          # two rows: 0..5 and 6..11
    disparity = torch.tensor([1.0, 2.0]).view(1, 2, 1, 1)
    out = sample_columns(features, candidate_columns(disparity, 6))
    torch.testing.assert_close(out[0, 0, 0, 1], torch.tensor([0.0, 6.0, 7.0, 8.0, 9.0, 10.0]))
    torch.testing.assert_close(out[0, 0, 1, 0], torch.tensor([0.0, 0.0, 0.0, 1.0, 2.0, 3.0]))


def test_gradient_reaches_features_and_columns() -> None:
    features = torch.rand(1, 3, 2, 8, requires_grad=True)
    columns = torch.full((1, 1, 2, 8), 3.3, requires_grad=True)
    sample_columns(features, columns).sum().backward()
    assert features.grad is not None and features.grad.abs().sum() > 0
    assert columns.grad is not None and columns.grad.abs().sum() > 0

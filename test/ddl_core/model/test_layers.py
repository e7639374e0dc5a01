"""Conv3d's plane-split CPU form and its concatenation shortcut equal the native conv3d."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from ddl_core.model.layers import Conv3d


def _relative_close(actual: torch.Tensor, expected: torch.Tensor, tolerance: float = 1e-5) -> None:
    scale = expected.abs().max().clamp_min(1e-12)
    assert ((actual - expected).abs().max() / scale).item() < tolerance


@pytest.mark.parametrize('stride', [1, 2])
@pytest.mark.parametrize('planes', [1, 2, 5, 8])
def test_plane_split_equals_native_conv3d_with_gradients(stride: int, planes: int) -> None:
    torch.manual_seed(planes + 10 * stride)
    conv = Conv3d(4, 6, 3, stride=stride, padding=1, bias=True)
    x = torch.randn(2, 4, planes, 9, 11, requires_grad=True)
    ours = conv(x)
    native = F.conv3d(x, conv.weight, conv.bias, stride, 1)
    assert ours.shape == native.shape
    _relative_close(ours, native)
    # Gradients through the in-place shifted adds equal the native ones too.
    weights = torch.randn_like(native)
    grads = torch.autograd.grad((ours * weights).sum(), (x, conv.weight, conv.bias))
    expected = torch.autograd.grad((native * weights).sum(), (x, conv.weight, conv.bias))
    for got, want in zip(grads, expected, strict=True):
        _relative_close(got, want)


def test_plane_split_output_is_channels_last_3d() -> None:
    conv = Conv3d(3, 5, 3, padding=1)
    y = conv(torch.randn(1, 3, 4, 6, 7))
    assert y.is_contiguous(memory_format=torch.channels_last_3d)


@pytest.mark.parametrize('planes', [1, 2, 6])
def test_forward_concat_equals_conv_of_the_concatenated_volume(planes: int) -> None:
    torch.manual_seed(planes)
    conv = Conv3d(10, 4, 3, padding=1, bias=True)
    constant = torch.randn(2, 3, 8, 9, requires_grad=True)
    volume = torch.randn(2, 7, planes, 8, 9, requires_grad=True)
    ours = conv.forward_concat(constant, volume)
    full = torch.cat((constant.unsqueeze(2).expand(-1, -1, planes, -1, -1), volume), 1)
    native = F.conv3d(full, conv.weight, conv.bias, 1, 1)
    _relative_close(ours, native)
    weights = torch.randn_like(native)
    grads = torch.autograd.grad((ours * weights).sum(), (constant, volume, conv.weight))
    expected = torch.autograd.grad((native * weights).sum(), (constant, volume, conv.weight))
    for got, want in zip(grads, expected, strict=True):
        _relative_close(got, want)


def test_forward_concat_refuses_strided_convs() -> None:
    conv = Conv3d(4, 4, 3, stride=2, padding=1)
    with pytest.raises(ValueError, match='stride-1'):
        conv.forward_concat(torch.zeros(1, 2, 4, 4), torch.zeros(1, 2, 3, 4, 4))


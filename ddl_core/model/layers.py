"""Small building blocks shared by the DDL-Net modules."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ['BasicBlock', 'Conv3d', 'conv2d_bn', 'conv3d_bn']


class Conv3d(nn.Conv3d):
    """A 3x3x3 Conv3d that trains fast on CPU.

    With autograd on, PyTorch's CPU Conv3d falls back to a slow im2col kernel (``slow_conv3d``);
    the same convolution written as one Conv2d over the three neighbouring planes stacked along
    channels runs on oneDNN and trained ~4.7x faster here. Inference (no grad) keeps the native
    oneDNN Conv3d, which is faster still. Both paths are the same function of the same weights.
    """

    def forward(self, x: Tensor) -> Tensor:
        if not (torch.is_grad_enabled() and x.device.type == 'cpu' and self.kernel_size == (3, 3, 3)
                and self.padding == (1, 1, 1) and self.dilation == (1, 1, 1) and self.groups == 1):
            return super().forward(x)
        batch, channels, planes, _, _ = x.shape
        stride = self.stride[0]
        planes_out = (planes - 1) // stride + 1
        padded = F.pad(x, (0, 0, 0, 0, 1, 1))
        end = stride * (planes_out - 1) + 1
        stacked = torch.cat([padded[:, :, k:k + end:stride] for k in range(3)], 1)
        stacked = stacked.transpose(1, 2).reshape(batch * planes_out, 3 * channels, *x.shape[-2:])
        weight = self.weight.transpose(1, 2).reshape(self.out_channels, 3 * channels, 3, 3)
        y = F.conv2d(stacked, weight, self.bias, stride=self.stride[1:], padding=1)
        return y.reshape(batch, planes_out, self.out_channels, *y.shape[-2:]).transpose(1, 2)


def conv2d_bn(in_channels: int, out_channels: int, *, kernel: int = 3, stride: int = 1,
              dilation: int = 1, relu: bool = True) -> nn.Sequential:
    """Conv2d (no bias) + BatchNorm2d (+ ReLU), 'same' padding for odd kernels."""
    padding = dilation * (kernel - 1) // 2
    layers: list[nn.Module] = [
        nn.Conv2d(in_channels, out_channels, kernel, stride=stride, padding=padding,
                  dilation=dilation, bias=False),
        nn.BatchNorm2d(out_channels)]
    if relu:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def conv3d_bn(in_channels: int, out_channels: int, *, stride: int = 1,
              relu: bool = True) -> nn.Sequential:
    """3x3x3 Conv3d (no bias) + BatchNorm3d (+ ReLU)."""
    layers: list[nn.Module] = [
        Conv3d(in_channels, out_channels, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm3d(out_channels)]
    if relu:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class BasicBlock(nn.Module):
    """ResNet basic block (two 3x3 conv-BN, residual), as in PSMNet's feature extractor."""

    def __init__(self, in_channels: int, out_channels: int, *, stride: int = 1, dilation: int = 1):
        super().__init__()
        self.conv1 = conv2d_bn(in_channels, out_channels, stride=stride, dilation=dilation)
        self.conv2 = conv2d_bn(out_channels, out_channels, dilation=dilation, relu=False)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or in_channels != out_channels:
            self.shortcut = conv2d_bn(in_channels, out_channels, kernel=1, stride=stride, relu=False)

    def forward(self, x: Tensor) -> Tensor:
        return self.conv2(self.conv1(x)) + self.shortcut(x)

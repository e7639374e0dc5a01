"""Small building blocks shared by the DDL-Net modules."""
from __future__ import annotations

from torch import Tensor, nn

__all__ = ['BasicBlock', 'conv2d_bn', 'conv3d_bn']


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
        nn.Conv3d(in_channels, out_channels, 3, stride=stride, padding=1, bias=False),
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

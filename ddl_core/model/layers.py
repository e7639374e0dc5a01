"""Small building blocks shared by the DDL-Net modules."""
from __future__ import annotations

import time
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ['BasicBlock', 'Conv3d', 'conv2d_bn', 'conv3d_bn']


class Conv3d(nn.Conv3d):
    """A 3x3x3 Conv3d that is fast on CPU in training and in inference.

    Two equal ways to compute it: the native ``conv3d`` (channels-last-3d), and one ``conv2d`` over
    the three neighbouring planes stacked along channels ("stacked"). With autograd on, PyTorch's
    CPU conv3d falls back to a slow im2col kernel, so training always uses the stacked form (~4.7x
    faster here). Without autograd, which one wins depends on channels and sizes (oneDNN picks
    different kernels), so the first call per (layer shape, input shape) times both and keeps the
    faster, for every layer of that shape in the process (so equal models compute equally; the two
    forms agree to ~1e-6 relative, not bit for bit).
    """

    #: (in, out, stride, input shape) -> use the stacked form. Shared by all instances.
    _fastest: dict[tuple[int, ...], bool] = {}

    def _eligible(self, x: Tensor) -> bool:
        return (x.device.type == 'cpu' and self.kernel_size == (3, 3, 3) and self.padding == (1, 1, 1)
                and self.dilation == (1, 1, 1) and self.groups == 1
                and self.stride[0] == self.stride[1] == self.stride[2])

    def stacked(self, x: Tensor) -> Tensor:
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

    def native(self, x: Tensor) -> Tensor:
        layout = torch.channels_last_3d
        return F.conv3d(x.contiguous(memory_format=layout), self.weight.contiguous(memory_format=layout),
                        self.bias, self.stride, self.padding)

    def forward(self, x: Tensor) -> Tensor:
        exporting = torch.onnx.is_in_onnx_export() or torch.jit.is_tracing() or torch.compiler.is_compiling()
        if exporting or not self._eligible(x):
            return super().forward(x)
        if torch.is_grad_enabled():
            return self.stacked(x)
        key = (self.in_channels, self.out_channels, self.stride[0], *x.shape)
        if key not in self._fastest:
            self._fastest[key] = _time(self.stacked, x) < _time(self.native, x)
        return self.stacked(x) if self._fastest[key] else self.native(x)


def _time(function: Callable[[Tensor], Tensor], x: Tensor) -> float:
    function(x)                      # the first call builds oneDNN primitives
    start = time.perf_counter()
    function(x)
    return time.perf_counter() - start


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

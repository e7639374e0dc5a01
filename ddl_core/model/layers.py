"""Small building blocks shared by the DDL-Net modules."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ['BasicBlock', 'Conv3d', 'conv2d_bn', 'conv3d_bn']


class Conv3d(nn.Conv3d):
    """A 3x3x3 Conv3d computed as one Conv2d per volume on CPU ("plane-split").

    PyTorch's CPU conv3d is slow for the small channel counts of the cost volumes (a reference
    kernel for many shapes, a slow im2col one under autograd). The same convolution is
    ``y[d] = sum_k W_k * x[d + k - 1]``: one Conv2d over all planes at once with the three depth
    slices of the weight stacked as output channels (3 * out), then two shifted adds. The volume
    stays channels-last-3d, so each plane is a free channels-last 2-D view (no copies in between
    layers). Equal to the native conv3d to ~1e-6 relative (float summation order); tested.
    ONNX export, tracing, torch.compile and non-CPU devices use the native operator.
    """

    def _eligible(self, x: Tensor) -> bool:
        return (x.device.type == 'cpu' and self.kernel_size == (3, 3, 3) and self.padding == (1, 1, 1)
                and self.dilation == (1, 1, 1) and self.groups == 1
                and self.stride[0] == self.stride[1] == self.stride[2])

    def plane_split(self, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
        """The conv of ``x`` with ``weight`` (out, C, 3, 3, 3) and ``bias`` as one Conv2d."""
        batch, channels, planes, height, width = x.shape
        stride, out = self.stride[0], self.out_channels
        x_cl = x.contiguous(memory_format=torch.channels_last_3d)
        flat = x_cl.permute(0, 2, 1, 3, 4).reshape(batch * planes, channels, height, width)
        stacked = weight.permute(2, 0, 1, 3, 4).reshape(3 * out, channels, 3, 3)
        if bias is not None:                 # added once, with the centre slice
            zeros = torch.zeros_like(bias)
            bias = torch.cat((zeros, bias, zeros))
        y = F.conv2d(flat, stacked.contiguous(memory_format=torch.channels_last), bias,
                     stride=stride, padding=1)                           # (B*D, 3*out, h', w')
        y = y.permute(0, 2, 3, 1).reshape(batch, planes, *y.shape[-2:], 3, out)
        planes_out = (planes - 1) // stride + 1
        # Output plane j sees input planes s*j - 1, s*j, s*j + 1 (zero outside) through W_0, W_1, W_2;
        # summed in place into the centre slice (no padded copies).
        result = y[:, 0:stride * (planes_out - 1) + 1:stride, :, :, 1]
        before = y[:, stride - 1:planes - 1:stride, :, :, 0]             # for j >= 1
        after = y[:, 1::stride, :, :, 2][:, :planes_out]                 # while s*j + 1 < D
        result[:, 1:1 + before.shape[1]] += before
        result[:, :after.shape[1]] += after
        return result.permute(0, 4, 1, 2, 3).contiguous(memory_format=torch.channels_last_3d)

    def _volume(self, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
        exporting = torch.onnx.is_in_onnx_export() or torch.jit.is_tracing() or torch.compiler.is_compiling()
        if exporting or not self._eligible(x):
            return F.conv3d(x, weight, bias, self.stride, self.padding, self.dilation, self.groups)
        return self.plane_split(x, weight, bias)

    def forward(self, x: Tensor) -> Tensor:
        return self._volume(x, self.weight, self.bias)

    def forward_concat(self, constant: Tensor, volume: Tensor) -> Tensor:
        """``self(cat((constant expanded over D), volume), 1))`` without building the concatenation.

        constant: (B, C1, h, w), the same for every plane (the left features of a cost volume);
        volume: (B, C2, D, h, w), C1 + C2 = in_channels; stride 1 only. Over a constant input the
        3-D conv is a 2-D conv with the depth taps summed (only the two end planes, next to the zero
        padding, miss one tap), so that half of the work is done once instead of D times.
        """
        if self.stride != (1, 1, 1) or self.kernel_size != (3, 3, 3) or self.padding != (1, 1, 1):
            raise ValueError('forward_concat needs a stride-1 3x3x3 conv with padding 1')
        split = constant.shape[1]
        planes = volume.shape[2]
        result = self._volume(volume, self.weight[:, split:], None)       # (B, out, D, h, w)
        taps = self.weight[:, :split]                                    # (out, C1, 3, 3, 3)
        per_tap = F.conv2d(constant, taps.permute(2, 0, 1, 3, 4).reshape(-1, split, 3, 3),
                           padding=1).unflatten(1, (3, self.out_channels))  # (B, 3, out, h, w)
        first, centre, last = per_tap.unbind(1)
        interior = first + centre + last
        if self.bias is not None:
            interior = interior + self.bias.view(1, -1, 1, 1)
        result = result + interior.unsqueeze(2)
        # Plane 0's tap 0 and plane D-1's tap 2 read the zero padding (both apply when D = 1).
        result[:, :, 0] -= first
        result[:, :, planes - 1] -= last
        return result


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

"""Feature extraction (paper Sec. 3.1): PSMNet-style ResNet giving f_c (cost volume) and f_o (AGDR)."""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ddl_core.config import DDLConfig
from ddl_core.model.layers import BasicBlock, conv2d_bn

__all__ = ['FeatureExtraction']


def _layer(in_channels: int, out_channels: int, blocks: int, *, stride: int,
           dilation: int) -> nn.Sequential:
    layers = [BasicBlock(in_channels, out_channels, stride=stride, dilation=dilation)]
    layers += [BasicBlock(out_channels, out_channels, dilation=dilation) for _ in range(blocks - 1)]
    return nn.Sequential(*layers)


class FeatureExtraction(nn.Module):
    """First-conv (1/s) -> layer1 (1/2s) -> layer2 (1/4s) -> layer3 -> dilated layer4 (1/4s).

    s is ``first_conv_stride``: 1 as in the paper, or 2 (its first conv strided), so that nothing
    runs at full resolution and the cost volume is built at 1/8.

    * ``f_c`` = CL1_4(layer4): (B, coarse_feature_channels, H/4s, W/4s)
    * ``f_o`` = CL1_1([up(layer4), up(layer2), first-conv]): (B, fine_feature_channels, H/r, W/r)
      with r = ``refinement_stride`` (the first-conv output average-pooled from 1/s to 1/r).

    CL1_1 starts with a 1x1 conv over the concatenation; it is computed as the sum of one 1x1 conv
    per branch, with the 1/4s-resolution branches projected *before* upsampling (a 1x1 conv and
    bilinear upsampling commute), so 32 instead of c4 + c2 channels are upsampled: the same
    function, a fraction of the memory traffic.
    """

    def __init__(self, config: DDLConfig):
        super().__init__()
        c0 = config.first_conv_channels
        c1, c2, c3, c4 = config.layer_channels
        n1, n2, n3, n4 = config.layer_blocks
        first = [conv2d_bn(3, c0, stride=config.first_conv_stride)]
        first += [conv2d_bn(c0, c0) for _ in range(config.first_conv_layers - 1)]
        self.first_conv = nn.Sequential(*first)
        self.layer1 = _layer(c0, c1, n1, stride=2, dilation=1)
        self.layer2 = _layer(c1, c2, n2, stride=2, dilation=1)
        self.layer3 = _layer(c2, c3, n3, stride=1, dilation=1)
        self.layer4 = _layer(c3, c4, n4, stride=1, dilation=2)
        self.compress_coarse = nn.Sequential(   # CL1_4
            conv2d_bn(c4, config.coarse_feature_channels),
            nn.Conv2d(config.coarse_feature_channels, config.coarse_feature_channels, 1))
        fine = config.fine_feature_channels
        self.fine_pooling = config.refinement_stride // config.first_conv_stride
        # CL1_1 = [1x1 conv over the concatenation] -> BN -> ReLU -> 1x1 conv, split per branch.
        self.project_quarter = nn.Conv2d(c4 + c2, fine, 1, bias=False)
        self.project_first = nn.Conv2d(c0, fine, 1, bias=False)
        self.compress_fine = nn.Sequential(
            nn.BatchNorm2d(fine), nn.ReLU(inplace=True), nn.Conv2d(fine, fine, 1))
        self.normalise = config.feature_normalisation == 'l2'

    def forward(self, image: Tensor) -> tuple[Tensor, Tensor]:
        """image (B, 3, H, W), normalised -> (f_c, f_o)."""
        first = self.first_conv(image)
        quarter2 = self.layer2(self.layer1(first))
        quarter4 = self.layer4(self.layer3(quarter2))
        coarse = self.compress_coarse(quarter4)
        if self.fine_pooling > 1:
            first = F.avg_pool2d(first, self.fine_pooling, ceil_mode=True)
        projected = F.interpolate(self.project_quarter(torch.cat((quarter4, quarter2), 1)),
                                  size=first.shape[-2:], mode='bilinear', align_corners=False)
        fine = self.compress_fine(projected + self.project_first(first))
        if self.normalise:
            coarse = _unit_rms(coarse)
            fine = _unit_rms(fine)
        return coarse, fine


def _unit_rms(features: Tensor) -> Tensor:
    """Each pixel's feature vector scaled to unit RMS over channels (L2 norm sqrt(C))."""
    return F.normalize(features, dim=1, eps=1e-6) * math.sqrt(features.shape[1])

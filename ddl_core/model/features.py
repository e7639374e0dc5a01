"""Feature extraction (paper Sec. 3.1): PSMNet-style ResNet giving f_c (1/4) and f_o (full res)."""
from __future__ import annotations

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
    """First-conv (full res) -> layer1 (1/2) -> layer2 (1/4) -> layer3 -> dilated layer4 (1/4).

    * ``f_c`` = CL1_4(layer4): (B, coarse_feature_channels, ceil(H/4), ceil(W/4))
    * ``f_o`` = CL1_1([up(layer4), up(layer2), first-conv]): (B, fine_feature_channels, H, W)
    """

    def __init__(self, config: DDLConfig):
        super().__init__()
        c0 = config.first_conv_channels
        c1, c2, c3, c4 = config.layer_channels
        n1, n2, n3, n4 = config.layer_blocks
        first = [conv2d_bn(3, c0)] + [conv2d_bn(c0, c0) for _ in range(config.first_conv_layers - 1)]
        self.first_conv = nn.Sequential(*first)
        self.layer1 = _layer(c0, c1, n1, stride=2, dilation=1)
        self.layer2 = _layer(c1, c2, n2, stride=2, dilation=1)
        self.layer3 = _layer(c2, c3, n3, stride=1, dilation=1)
        self.layer4 = _layer(c3, c4, n4, stride=1, dilation=2)
        self.compress_coarse = nn.Sequential(   # CL1_4
            conv2d_bn(c4, config.coarse_feature_channels),
            nn.Conv2d(config.coarse_feature_channels, config.coarse_feature_channels, 1))
        self.compress_fine = nn.Sequential(     # CL1_1
            conv2d_bn(c4 + c2 + c0, config.fine_feature_channels, kernel=1),
            nn.Conv2d(config.fine_feature_channels, config.fine_feature_channels, 1))

    def forward(self, image: Tensor) -> tuple[Tensor, Tensor]:
        """image (B, 3, H, W), normalised -> (f_c, f_o)."""
        height, width = image.shape[-2:]
        first = self.first_conv(image)
        quarter2 = self.layer2(self.layer1(first))
        quarter4 = self.layer4(self.layer3(quarter2))
        coarse = self.compress_coarse(quarter4)
        upsampled = F.interpolate(torch.cat((quarter4, quarter2), 1), size=(height, width),
                                  mode='bilinear', align_corners=False)
        fine = self.compress_fine(torch.cat((upsampled, first), 1))
        return coarse, fine

"""Hint trust: per pixel, whether a hint's own value is better than the network's depth.

The network, having seen the hints, gives a depth everywhere; where a hint exists the question is
which of the two to publish. A classical match is more precise than a 1/4-resolution network where
it is right, and far worse where it is wrong (a repetitive texture, an occlusion edge, a confident
sky): 1.5 % of SGBM's pixels on the outside road scenes are off by more than 2 px and carry a third
of its error. A small full-resolution head looks at the disagreement between the two (in pixels of
disparity, signed and absolute), the network's own scale uncertainty, the hint's confidence, how
many hints surround the pixel (holes gather at occlusions), and the left image, and gives
``trust`` in [0, 1]. Training supervises it with which of the two was nearer the truth, and the
published depth is the soft mix (training) or the hint wherever trust > 0.5 (inference).

The last layer starts at trust 0.88 everywhere (bias 2): a fresh head keeps the hints, which is
what a guided network from an unguided checkpoint does best (docs/benchmarks.md).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ['HintTrust', 'trust_features']

#: Disagreements are measured in units of this many pixels (and clipped at twice that).
_PIXEL_SCALE = 4.0
_FEATURES = 8


def trust_features(left: Tensor, depth: Tensor, scale_uncertainty: Tensor, hint_depth: Tensor,
                   hint_confidence: Tensor, focal_baseline: Tensor) -> Tensor:
    """(B, 8, H, W) inputs of the trust head; every map (B, 1, H, W) at the input resolution.

    left: (B, 3, H, W) RGB in [0, 1]; depth and SU of the network (m); hints (m, NaN or 0 = none)
    and their confidence; focal_baseline (B,) px m.
    """
    fb = focal_baseline.reshape(-1, 1, 1, 1)
    valid = (hint_confidence > 0) & torch.isfinite(hint_depth) & (hint_depth > 0)
    weight = torch.where(valid, hint_confidence, torch.zeros_like(hint_confidence))
    network_disparity = fb / depth.clamp(min=1e-3)
    hint_disparity = torch.where(valid, fb / torch.where(valid, hint_depth, torch.ones_like(hint_depth)),
                                 network_disparity)
    gap = ((hint_disparity - network_disparity) / _PIXEL_SCALE).clamp(-2.0, 2.0) * (weight > 0)
    scale_px = (scale_uncertainty * fb / depth.clamp(min=1e-3) ** 2 / _PIXEL_SCALE).clamp(0.0, 2.0)
    grey = left.mean(1, keepdim=True)
    surrounding = F.avg_pool2d(weight, 9, stride=1, padding=4, count_include_pad=False)
    return torch.cat((weight, gap, gap.abs(), scale_px, (network_disparity / 64.0).clamp(0.0, 2.0),
                      (grey - 0.45) / 0.25, surrounding, weight * (grey - 0.45) / 0.25), 1)


class HintTrust(nn.Module):
    """Three dilated 3x3 convs and a 1x1 at full resolution: trust (B, 1, H, W) in [0, 1], 0 without a hint."""

    def __init__(self, channels: int = 12):
        super().__init__()
        self.layers = nn.Sequential(
            nn.Conv2d(_FEATURES, channels, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, padding=2, dilation=2), nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, padding=4, dilation=4), nn.ReLU(inplace=True),
            nn.Conv2d(channels, 1, 1))
        head = self.layers[-1]
        assert isinstance(head, nn.Conv2d) and head.bias is not None
        nn.init.normal_(head.weight, std=1e-3)
        nn.init.constant_(head.bias, 2.0)

    def forward(self, left: Tensor, depth: Tensor, scale_uncertainty: Tensor, hint_depth: Tensor,
                hint_confidence: Tensor, focal_baseline: Tensor) -> Tensor:
        """See ``trust_features`` for the inputs; returns trust logits' sigmoid, zero without a hint."""
        features = trust_features(left, depth, scale_uncertainty, hint_depth, hint_confidence, focal_baseline)
        trust = torch.sigmoid(self.layers(features))
        return trust * (features[:, :1] > 0)

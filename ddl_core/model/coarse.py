"""Coarse Depth Estimation (paper Sec. 3.2): depth-plane cost volume, 3-D aggregation, soft-argmax."""
from __future__ import annotations

from typing import NamedTuple, cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ddl_core.config import DDLConfig
from ddl_core.model.guidance import hint_bump
from ddl_core.model.layers import Conv3d, conv3d_bn
from ddl_core.model.planes import soft_argmax
from ddl_core.model.warping import candidate_columns, sample_columns

__all__ = ['Aggregation', 'CoarseDepthEstimation', 'CoarseOutput', 'Hourglass', 'build_cost_volume',
           'warp_right_features']


def warp_right_features(right: Tensor, plane_disparity: Tensor) -> Tensor:
    """The right half of the concatenation cost volume (eq. 2): right features at every plane.

    right: (B, C, h, w); plane_disparity: (B, D) column shift of each plane *at the features'
    resolution* (fB / d_i + cx offset, divided by the feature stride). Returns (B, C, D, h, w);
    right features that fall outside the image are zero.
    """
    batch, _, _, width = right.shape
    planes = plane_disparity.shape[1]
    columns = candidate_columns(plane_disparity.reshape(batch, planes, 1, 1), width)
    return sample_columns(right, columns)


def build_cost_volume(left: Tensor, right: Tensor, plane_disparity: Tensor) -> Tensor:
    """Concatenation cost volume (eq. 2): (B, 2C, D, h, w) = [left at every plane, warped right].

    The network never materialises it (``Aggregation`` takes the two halves); kept as the
    reference definition.
    """
    warped = warp_right_features(right, plane_disparity)
    return torch.cat((left.unsqueeze(2).expand_as(warped), warped), 1)


class Hourglass(nn.Module):
    """3-D encoder-decoder (PSMNet style) with skip connections.

    Each decoder step convolves at the coarser level and then upsamples (trilinear, so any D, h, w
    works), like PSMNet's transposed convolutions: the decoder's convs run on 1/8 and 1/64 of the
    voxels instead of the full volume.
    """

    def __init__(self, channels: int):
        super().__init__()
        wide = 2 * channels
        self.down1 = nn.Sequential(conv3d_bn(channels, wide, stride=2), conv3d_bn(wide, wide))
        self.down2 = nn.Sequential(conv3d_bn(wide, wide, stride=2), conv3d_bn(wide, wide))
        self.up1 = conv3d_bn(wide, wide, relu=False)
        self.up2 = conv3d_bn(wide, channels, relu=False)

    def forward(self, x: Tensor) -> Tensor:
        half = self.down1(x)
        quarter = self.down2(half)
        half_up = F.relu(F.interpolate(self.up1(quarter), size=half.shape[2:], mode='trilinear',
                                       align_corners=False) + half)
        return F.relu(F.interpolate(self.up2(half_up), size=x.shape[2:], mode='trilinear',
                                    align_corners=False) + x)


class Aggregation(nn.Module):
    """Cost aggregation: concatenation volume [left, warped right] -> matching scores (B, D, h, w).

    Two entry convs, ``blocks`` residual pairs (PSMNet: 1), the hourglasses, a two-conv classifier.
    The first conv takes the volume's two halves (``Conv3d.forward_concat``, the same function).
    """

    def __init__(self, in_channels: int, channels: int, hourglasses: int, *, blocks: int = 1,
                 guided: bool = False):
        super().__init__()
        self.entry = nn.Sequential(conv3d_bn(in_channels, channels), conv3d_bn(channels, channels))
        # Guided: the hint volume v G (B, 1, D, h, w) joins after the entry; zero init = unguided.
        self.hint_conv: Conv3d | None = None
        if guided:
            self.hint_conv = Conv3d(1, channels, 3, padding=1, bias=False)
            nn.init.zeros_(self.hint_conv.weight)
        self.residuals = nn.ModuleList(
            nn.Sequential(conv3d_bn(channels, channels), conv3d_bn(channels, channels, relu=False))
            for _ in range(blocks))
        self.hourglasses = nn.ModuleList(Hourglass(channels) for _ in range(hourglasses))
        self.classifier = nn.Sequential(conv3d_bn(channels, channels),
                                        Conv3d(channels, 1, 3, padding=1, bias=False))

    def forward(self, left: Tensor, warped_right: Tensor, hint_volume: Tensor | None = None) -> Tensor:
        """left (B, C, h, w), warped_right (B, C, D, h, w), hint_volume (B, 1, D, h, w) or None
        -> scores (B, D, h, w)."""
        first = cast(nn.Sequential, self.entry[0])                       # conv -> BN -> ReLU
        x = first[1:](cast(Conv3d, first[0]).forward_concat(left, warped_right))
        x = self.entry[1](x)
        if self.hint_conv is not None and hint_volume is not None:
            x = x + self.hint_conv(hint_volume)
        for residual in self.residuals:
            x = F.relu(residual(x) + x)
        for hourglass in self.hourglasses:
            x = hourglass(x)
        return self.classifier(x).squeeze(1)


class CoarseOutput(NamedTuple):
    value: Tensor          # (B, 1, H, W) coarse regression value (depth m, or disparity px)
    probability: Tensor    # (B, D, H, W) P_c, softmax over planes
    confidence: Tensor     # (B, 1, H, W) probability mass of the peak plane and its neighbours


class CoarseDepthEstimation(nn.Module):
    """f_c pair + planes -> coarse value = sum_i v_i P_c(i) at full resolution (eq. 3)."""

    def __init__(self, config: DDLConfig):
        super().__init__()
        guided = config.guidance == 'hints'
        self.aggregation = Aggregation(2 * config.coarse_feature_channels,
                                       config.aggregation_channels, config.hourglasses,
                                       blocks=config.aggregation_blocks, guided=guided)
        # Weight of log(1 + 9 v G) on the scores; 1 at init, the form that helped untrained weights.
        self.hint_gain = nn.Parameter(torch.ones(())) if guided else None

    def forward(self, left: Tensor, right: Tensor, plane_disparity: Tensor, plane_values: Tensor,
                output_size: tuple[int, int], hint_gaussian: Tensor | None = None,
                view_scores: Tensor | None = None) -> CoarseOutput:
        """plane_disparity at the resolution of f_c (B, D); plane_values (B, D) in the regression space;
        hint_gaussian (B, D, h, w) ``v G`` at the resolution of f_c (guided networks), or None;
        view_scores (B, D, h, w): other views' plane scores added to the stereo pair's (a probe of
        depth from motion in the cost volume, ``bench.motion_network``), or None."""
        if self.hint_gain is None:
            hint_gaussian = None
        volume = None if hint_gaussian is None else hint_gaussian.unsqueeze(1)
        scores = self.aggregation(left, warp_right_features(right, plane_disparity), volume)
        if view_scores is not None:
            scores = scores + view_scores
        if self.hint_gain is not None and hint_gaussian is not None:
            scores = scores + self.hint_gain * hint_bump(hint_gaussian)
        # Upsample the score volume spatially (planes stay exact), then normalise over planes.
        scores = F.interpolate(scores, size=output_size, mode='bilinear', align_corners=False)
        probability = torch.softmax(scores, dim=1)
        value = soft_argmax(probability, plane_values[:, :, None, None])                  # eq. 3
        peak = probability.argmax(1, keepdim=True)
        planes = probability.shape[1]
        window = torch.cat((peak - 1, peak, peak + 1), 1).clamp(0, planes - 1)
        near_peak = torch.gather(probability, 1, window)
        # Neighbours clamped at the ends are counted once.
        unique = torch.ones_like(near_peak)
        unique[:, 0:1] = (peak > 0).to(unique.dtype)
        unique[:, 2:3] = (peak < planes - 1).to(unique.dtype)
        confidence = (near_peak * unique).sum(1, keepdim=True)
        return CoarseOutput(value=value, probability=probability, confidence=confidence)

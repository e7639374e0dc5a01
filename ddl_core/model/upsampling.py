"""Learned convex upsampling of the refined depth from the refinement's resolution to the input's.

Below full resolution (``refinement_stride`` > 1) the depth is estimated on a grid r times coarser
than the image. Bilinear upsampling then blends the two sides of every depth edge into a ramp r
pixels wide that belongs to neither surface; on real images those ramps carry most of the error.
As in RAFT-Stereo (Lipson et al., 3DV 2021; RAFT, Teed & Deng, ECCV 2020), each full-resolution
pixel instead takes a convex combination of the 3x3 coarse depths around its cell, with weights
predicted per pixel from the left image and f_o, so an edge pixel can take one side only. The
image enters through space-to-depth (each r x r cell's pixels as channels), so the weights can
follow edges inside a cell.

The last layer starts at zero weight and a bias that reproduces bilinear upsampling (its weights'
logarithms), so a network trained with bilinear upsampling starts from the same output.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ['ConvexUpsampler', 'bilinear_logits']


def bilinear_logits(factor: int, *, floor: float = 1e-4) -> Tensor:
    """(9 * factor^2,) logits whose softmax over the 9 neighbours is bilinear upsampling.

    Order: neighbour k = 3 * (dy + 1) + (dx + 1) major, sub-pixel s = factor * i + j minor, the
    layout :class:`ConvexUpsampler` reads. Pixel-centre convention (``align_corners=False``).
    """
    offsets = (torch.arange(factor, dtype=torch.float64) + 0.5) / factor - 0.5     # in coarse pixels
    # 1-D weights of the neighbours -1, 0, +1 for each sub-pixel offset t in (-0.5, 0.5).
    weights_1d = torch.stack((torch.clamp(-offsets, min=0), 1 - offsets.abs(), torch.clamp(offsets, min=0)))
    weights = weights_1d[:, None, :, None] * weights_1d[None, :, None, :]          # (3, 3, f, f)
    logits = torch.log(weights.reshape(9, factor * factor) + floor)
    return logits.reshape(-1).float()


class ConvexUpsampler(nn.Module):
    """Upsample (B, 1, h, w) by ``factor`` with per-pixel convex weights over 3x3 neighbours."""

    def __init__(self, *, factor: int, feature_channels: int, hidden_channels: int = 32):
        super().__init__()
        self.factor = factor
        image_channels = 3 * factor * factor
        self.mask_head = nn.Sequential(
            nn.Conv2d(image_channels + feature_channels + 1, hidden_channels, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden_channels, 9 * factor * factor, 1))
        last = self.mask_head[2]
        assert isinstance(last, nn.Conv2d) and last.bias is not None
        nn.init.zeros_(last.weight)
        with torch.no_grad():
            last.bias.copy_(bilinear_logits(factor))

    def forward(self, value: Tensor, image: Tensor, features: Tensor) -> Tensor:
        """value: (B, 1, h, w) map to upsample; image: (B, 3, h*f, w*f) normalised left image;
        features: (B, C, h, w) f_o of the left view. Returns (B, 1, h*f, w*f)."""
        batch, _, height, width = value.shape
        factor = self.factor
        # Log-value, centred per image: a scale-free cue to where the depth edges are.
        log_value = torch.log(value.clamp(min=1e-3))
        log_value = log_value - log_value.mean(dim=(2, 3), keepdim=True)
        cells = F.pixel_unshuffle(image, factor)                              # (B, 3 f^2, h, w)
        logits = self.mask_head(torch.cat((cells, features, log_value), 1))
        weights = torch.softmax(logits.view(batch, 9, factor * factor, height, width), dim=1)
        padded = F.pad(value, (1, 1, 1, 1), mode='replicate')
        # The 3x3 neighbours as slices (exports to ONNX as plain slicing).
        neighbours = torch.stack([padded[:, 0, dy:dy + height, dx:dx + width]
                                  for dy in range(3) for dx in range(3)], 1)   # (B, 9, h, w)
        upsampled = (weights * neighbours.unsqueeze(2)).sum(1)               # (B, f^2, h, w)
        return F.pixel_shuffle(upsampled, factor)


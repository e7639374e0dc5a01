"""DDL-Net: feature extraction -> coarse depth estimation -> adaptive-grained depth refinement."""
from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ddl_core.config import DDLConfig
from ddl_core.model.coarse import CoarseDepthEstimation
from ddl_core.model.features import FeatureExtraction
from ddl_core.model.guidance import PooledHints, plane_gaussian, pool_hints
from ddl_core.model.planes import depth_to_value, make_depth_planes, value_to_depth
from ddl_core.model.refinement import AdaptiveGrainedRefinement
from ddl_core.model.trust import HintTrust
from ddl_core.model.upsampling import ConvexUpsampler

__all__ = ['DDLNet', 'DDLOutput']


class DDLOutput(NamedTuple):
    """All maps are (B, H, W) at the input resolution."""

    depth: Tensor               # final depth, metres
    coarse_depth: Tensor        # CDE depth, metres
    scale_uncertainty: Tensor   # SU in metres (converted from px for disparity supervision)
    confidence: Tensor          # peak probability mass of the coarse plane distribution, [0, 1]


class DDLNet(nn.Module):
    """Direct Depth Learning Network (Zhang et al., CVPR 2021), and its ablation variants."""

    mean: Tensor
    std: Tensor

    def __init__(self, config: DDLConfig):
        super().__init__()
        self.config = config
        self.features = FeatureExtraction(config)
        self.coarse = CoarseDepthEstimation(config)
        self.refinement = (AdaptiveGrainedRefinement(config)
                           if config.refinement != 'none' else None)
        self.upsampler = (ConvexUpsampler(factor=config.refinement_stride,
                                          feature_channels=config.fine_feature_channels)
                          if config.upsampling == 'convex' and config.refinement_stride > 1 else None)
        # Guided: which of hint and network to publish per pixel (not part of forward: the trainer
        # and the estimator call ``hint_trust`` on forward's output).
        self.trust = HintTrust() if config.guidance == 'hints' else None
        self.register_buffer('mean', torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1),
                             persistent=False)
        self.register_buffer('std', torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1),
                             persistent=False)

    def default_planes(self, focal_baseline: Tensor) -> Tensor:
        """(B, D) plane depths from the config's range, count and sampling."""
        cfg = self.config
        return make_depth_planes(cfg.min_depth, cfg.max_depth, cfg.num_planes,
                                 sampling=cfg.plane_sampling, focal_baseline=focal_baseline)

    @property
    def guided(self) -> bool:
        """True when the network takes depth hints (``config.guidance == 'hints'``)."""
        return self.config.guidance == 'hints'

    def hint_trust(self, left: Tensor, output: DDLOutput, hint_depth: Tensor, hint_confidence: Tensor,
                   focal_baseline: Tensor) -> Tensor:
        """(B, 1, H, W) trust in [0, 1] of each hint against ``output`` (``ddl_core.model.trust``);
        left: (B, 3, H, W) RGB in [0, 1], hints (B, 1, H, W) as for ``forward``."""
        if self.trust is None:
            raise ValueError('hint_trust needs a guided network (config guidance: hints)')
        return self.trust(left, output.depth.unsqueeze(1), output.scale_uncertainty.unsqueeze(1),
                          hint_depth, hint_confidence, focal_baseline.to(left.dtype).reshape(-1))

    def forward(self, left: Tensor, right: Tensor, focal_baseline: Tensor, cx_offset: Tensor,
                depth_planes: Tensor | None = None, hint_depth: Tensor | None = None,
                hint_confidence: Tensor | None = None) -> DDLOutput:
        """Depth of the left view.

        left, right: (B, 3, H, W) RGB in [0, 1]. focal_baseline: (B,) fx*B in px*m and
        cx_offset: (B,) cx_left - cx_right in px, both at the input resolution. depth_planes:
        (B, D) or (D,) ascending plane depths in metres (default: the config's). hint_depth,
        hint_confidence: (B, 1, H, W) depth hints in metres (NaN or 0 where none) and their
        confidence in [0, 1] (guided networks; ignored otherwise; None = no hints).
        """
        space = self.config.supervision
        batch = left.shape[0]
        height, width = left.shape[-2:]
        focal_baseline = focal_baseline.to(left.dtype).reshape(batch)
        cx_offset = cx_offset.to(left.dtype).reshape(batch)
        if depth_planes is None:
            depth_planes = self.default_planes(focal_baseline)
        depth_planes = depth_planes.to(left.dtype).expand(batch, -1)

        both = (torch.cat((left, right), 0) - self.mean) / self.std
        coarse_features, fine_features = self.features(both)
        left_coarse, right_coarse = coarse_features[:batch], coarse_features[batch:]
        left_fine, right_fine = fine_features[:batch], fine_features[batch:]

        # Refinement (and the coarse output it starts from) run at the resolution of f_o; below
        # full size (refinement_stride > 1) disparities (and fB, cx offset) scale by
        # the width ratio exactly (pixel-centre convention), and the maps are upsampled at the end.
        fine_size = (left_fine.shape[-2], left_fine.shape[-1])
        ratio = fine_size[1] / width
        fb = focal_baseline.view(batch, 1) * ratio
        plane_values = depth_to_value(depth_planes, fb, space)
        coarse_ratio = left_coarse.shape[-1] / width          # 1 / cost_volume_stride
        plane_disparity = (focal_baseline.view(batch, 1) / depth_planes
                           + cx_offset.view(batch, 1)) * coarse_ratio
        fb_map = fb.view(batch, 1, 1, 1)
        coarse_hints: Tensor | None = None
        fine_hints: PooledHints | None = None
        if self.guided and hint_depth is not None:
            if hint_confidence is None:
                hint_confidence = torch.isfinite(hint_depth).to(left.dtype)
            pooled = pool_hints(hint_depth, hint_confidence, height // left_coarse.shape[-2], focal_baseline)
            coarse_hints = plane_gaussian(pooled, depth_planes)
            fine = pool_hints(hint_depth, hint_confidence, height // fine_size[0], focal_baseline)
            has = fine.weight > 0
            fine_value = depth_to_value(torch.where(has, fine.depth, torch.ones_like(fine.depth)), fb_map, space)
            fine_hints = PooledHints(depth=torch.where(has, fine_value, torch.zeros_like(fine_value)),
                                     weight=fine.weight)
        coarse = self.coarse(left_coarse, right_coarse, plane_disparity, plane_values, fine_size, coarse_hints)
        value_range = torch.stack((plane_values.amin(1), plane_values.amax(1)), 1)
        if self.refinement is not None:
            refined = self.refinement(left_fine, right_fine, coarse.value, fb.view(batch),
                                      cx_offset * ratio, value_range, fine_hints)
            value, scale = refined.value, refined.scale_uncertainty
        else:
            value, scale = coarse.value, torch.zeros_like(coarse.value)
        depth = value_to_depth(value, fb_map, space)
        coarse_depth = value_to_depth(coarse.value, fb_map, space)
        if space == 'disparity':
            # d(depth)/d(disparity) = depth^2 / fB: SU in px -> metres at this depth.
            scale = scale * depth * depth / fb_map
        maps = torch.cat((depth, coarse_depth, scale, coarse.confidence), 1)
        if fine_size != (height, width):
            maps = F.interpolate(maps, size=(height, width), mode='bilinear', align_corners=False)
            if self.upsampler is not None:
                depth = self.upsampler(depth, both[:batch], left_fine)
                maps = torch.cat((depth, maps[:, 1:]), 1)
        return DDLOutput(depth=maps[:, 0], coarse_depth=maps[:, 1], scale_uncertainty=maps[:, 2],
                         confidence=maps[:, 3])

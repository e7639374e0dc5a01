"""Adaptive-Grained Depth Refinement (paper Sec. 3.3), guided by Scale and Feature Uncertainty.

Five candidates at ``coarse + i * SU`` (i = -2..2) are each compared at their own right-image column.
SU (scale uncertainty) sets the search range per pixel; FU (feature uncertainty, 1 / sigma^2 of
eq. 7) weights the unfolded similarity features. With SU/FU not learned, SU is a constant and FU = 1
(the paper's phase-1 setting).
"""
from __future__ import annotations

import math
from typing import NamedTuple, cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ddl_core.config import DDLConfig
from ddl_core.model.guidance import PooledHints, hint_bump
from ddl_core.model.layers import Conv3d, conv2d_bn, conv3d_bn
from ddl_core.model.planes import soft_argmax, value_to_disparity
from ddl_core.model.warping import candidate_columns, sample_columns

__all__ = ['AdaptiveGrainedRefinement', 'FeatureUncertainty', 'RefinementOutput',
           'ScaleUncertainty', 'SimilarityEstimation', 'CANDIDATE_STEPS']

#: Candidate offsets in units of SU (eq. 5).
CANDIDATE_STEPS = (-2.0, -1.0, 0.0, 1.0, 2.0)
_LN2 = math.log(2.0)
#: |log FU| bound: FU in [e^-8, e^8].
_LOG_PRECISION_LIMIT = 8.0


def _positive_unit(x: Tensor) -> Tensor:
    """softplus(x) / ln 2: positive, equal to 1 at x = 0 (so a near-zero init starts at the fixed SU)."""
    return F.softplus(x) / _LN2


def _three_convs(in_channels: int, channels: int, out_channels: int) -> nn.Sequential:
    head = nn.Conv2d(channels, out_channels, 3, padding=1)
    nn.init.normal_(head.weight, std=1e-3)     # start close to the fixed SU / FU of phase 1
    assert head.bias is not None
    nn.init.zeros_(head.bias)
    return nn.Sequential(conv2d_bn(in_channels, channels), conv2d_bn(channels, channels), head)


class ScaleUncertainty(nn.Module):
    """SU layer: [f_u, coarse / value scale (, hint weight, hint weight * (hint - coarse) / value scale)]
    -> SU > 0 in regression units (m or px). A guided network's two hint channels start with zero
    weights (``ddl_core.training.trainer.load_initial_weights`` pads an unguided checkpoint so)."""

    def __init__(self, feature_channels: int, channels: int, fixed_value: float, *, hint_channels: int = 0):
        super().__init__()
        self.fixed_value = fixed_value
        self.layers = _three_convs(feature_channels + 1 + hint_channels, channels, 1)
        if hint_channels:
            first = cast(nn.Sequential, self.layers[0])[0]
            assert isinstance(first, nn.Conv2d)
            with torch.no_grad():
                first.weight[:, feature_channels + 1:] = 0.0

    def forward(self, uncertainty_feature: Tensor, normalised_coarse: Tensor,
                hint_channels: Tensor | None = None) -> Tensor:
        inputs = [uncertainty_feature, normalised_coarse] + ([] if hint_channels is None else [hint_channels])
        x = self.layers(torch.cat(inputs, 1))
        return self.fixed_value * _positive_unit(x)


class FeatureUncertainty(nn.Module):
    """FU layer: [f_u, SU / value scale] -> FU > 0 of shape (B, 3C, 5, H, W).

    FU is a precision 1 / sigma^2 (eq. 7), predicted as its logarithm (clamped for stability):
    exp(0) = 1 is the phase-1 value, and exp is several times cheaper than softplus on this
    3C * 5-channel map (the largest the refinement computes).
    """

    def __init__(self, feature_channels: int, channels: int):
        super().__init__()
        self.feature_channels = feature_channels
        self.layers = _three_convs(feature_channels + 1, channels,
                                   3 * feature_channels * len(CANDIDATE_STEPS))

    def forward(self, uncertainty_feature: Tensor, normalised_scale: Tensor) -> Tensor:
        x = self.layers(torch.cat((uncertainty_feature, normalised_scale), 1))
        batch, _, height, width = x.shape
        precision = torch.exp(x.clamp(-_LOG_PRECISION_LIMIT, _LOG_PRECISION_LIMIT))
        return precision.view(batch, 3 * self.feature_channels, len(CANDIDATE_STEPS), height, width)


class SimilarityEstimation(nn.Module):
    """Similarity features f_l - f_r(candidate) -> score volume s over the 5 candidates."""

    def __init__(self, channels: int):
        super().__init__()
        self.context = nn.Sequential(conv3d_bn(channels, channels), conv3d_bn(channels, channels))
        self.compress = nn.Sequential(conv3d_bn(3 * channels, channels),
                                      Conv3d(channels, channels, 3, padding=1, bias=False))

    @staticmethod
    def unfold(volume: Tensor) -> Tensor:
        """(B, C, K, H, W) -> (B, 3C, K, H, W): each candidate with its two neighbours (zero-padded)."""
        padded = F.pad(volume, (0, 0, 0, 0, 1, 1))
        count = volume.shape[2]
        return torch.cat((padded[:, :, 0:count], padded[:, :, 1:count + 1],
                          padded[:, :, 2:count + 2]), 1)

    def forward(self, similarity: Tensor, feature_uncertainty: Tensor | None,
                score_bias: Tensor | None = None) -> Tensor:
        """``score_bias`` (B, K, H, W), added to the scores before the softmax (the hints' bump)."""
        unfolded = self.unfold(self.context(similarity))
        if feature_uncertainty is not None:
            unfolded = unfolded * feature_uncertainty
        scores = self.compress(unfolded).sum(1)
        if score_bias is not None:
            scores = scores + score_bias
        return torch.softmax(scores, dim=1)   # (B, K, H, W)


class RefinementOutput(NamedTuple):
    value: Tensor              # (B, 1, H, W) refined regression value
    scale_uncertainty: Tensor  # (B, 1, H, W) SU in regression units
    scores: Tensor             # (B, 5, H, W) s over the candidates


class AdaptiveGrainedRefinement(nn.Module):
    """coarse value + f_o pair -> refined value = sum_i candidate_i * s_i (eq. 4-5)."""

    def __init__(self, config: DDLConfig):
        super().__init__()
        channels = config.fine_feature_channels
        self.space = config.supervision
        self.fixed_scale_uncertainty = config.fixed_scale_uncertainty
        # Depth supervision: SU is in metres, so it scales with the depth range the planes cover
        # (1 at the config's range; 5 m over 1-80 m is 0.28 m over 1.5-6 m), which keeps the
        # refinement's reach the same fraction of the range whatever range a user sets.
        self.reference_span = (config.max_depth - config.min_depth) if self.space == 'depth' else None
        self.scale_layer: ScaleUncertainty | None = None
        self.feature_layer: FeatureUncertainty | None = None
        guided = config.guidance == 'hints'
        if config.refinement == 'gu':
            self.scale_layer = ScaleUncertainty(channels, config.uncertainty_channels,
                                                config.fixed_scale_uncertainty, hint_channels=2 * guided)
            self.feature_layer = FeatureUncertainty(channels, config.uncertainty_channels)
        self.similarity = SimilarityEstimation(channels)
        # Weight of log(1 + 9 v G_k) on the candidates' scores (G_k: the hint within one SU of
        # candidate k); 0 at init, so a fine-tune starts from the unguided refinement.
        self.hint_gain = nn.Parameter(torch.zeros(())) if guided else None
        # Training phases switch these (paper: phase 1 fixed SU and FU, phase 2 learned SU).
        self.learn_scale_uncertainty = self.scale_layer is not None
        self.learn_feature_uncertainty = self.feature_layer is not None
        self.register_buffer('steps', torch.tensor(CANDIDATE_STEPS).view(1, -1, 1, 1),
                             persistent=False)

    def forward(self, left: Tensor, right: Tensor, coarse_value: Tensor, focal_baseline: Tensor,
                cx_offset: Tensor, value_range: Tensor, hints: PooledHints | None = None) -> RefinementOutput:
        """left/right f_o (B, C, H, W); focal_baseline, cx_offset (B,); value_range (B, 2) lo, hi;
        hints at f_o's resolution with ``depth`` *in the regression space* (guided networks)."""
        width = left.shape[-1]
        fb = focal_baseline.view(-1, 1, 1, 1)
        offset = cx_offset.view(-1, 1, 1, 1)
        low, high = value_range[:, 0].view(-1, 1, 1, 1), value_range[:, 1].view(-1, 1, 1, 1)
        span_ratio = (high - low) / self.reference_span if self.reference_span is not None else 1.0

        def columns(values: Tensor) -> Tensor:
            return candidate_columns(value_to_disparity(values, fb, self.space) + offset, width)

        warped = sample_columns(right, columns(coarse_value))[:, :, 0]
        uncertainty_feature = left - warped                                   # f_u
        if self.hint_gain is None:
            hints = None
        elif hints is None:        # a guided network run without hints: their channels are zero
            zeros = torch.zeros_like(coarse_value)
            hints = PooledHints(depth=zeros, weight=zeros)
        hint_channels = None
        if hints is not None and self.scale_layer is not None:
            hint_channels = torch.cat((hints.weight, hints.weight * (hints.depth - coarse_value) / high), 1)
        if self.scale_layer is not None and self.learn_scale_uncertainty:
            scale = self.scale_layer(uncertainty_feature, coarse_value / high, hint_channels) * span_ratio
        else:
            scale = torch.full_like(coarse_value, self.fixed_scale_uncertainty) * span_ratio
        # Candidates stay inside the value range (both ends are planes), so every column is
        # well defined and the output never leaves the configured range.
        candidates = torch.minimum(torch.maximum(coarse_value + self.steps * scale, low), high)
        similarity = left.unsqueeze(2) - sample_columns(right, columns(candidates))
        feature_uncertainty = None
        if self.feature_layer is not None and self.learn_feature_uncertainty:
            feature_uncertainty = self.feature_layer(uncertainty_feature, scale / high)
        score_bias = None
        if hints is not None and self.hint_gain is not None:
            distance = (candidates - hints.depth) / scale
            score_bias = self.hint_gain * hint_bump(hints.weight * torch.exp(-0.5 * distance * distance))
        scores = self.similarity(similarity, feature_uncertainty, score_bias)
        value = soft_argmax(scores, candidates)                                            # eq. 5
        return RefinementOutput(value=value, scale_uncertainty=scale, scores=scores)

"""DepthNetwork: what DepthEstimator runs, whether PyTorch (DDLNet) or an exported graph (OnnxDDLNet)."""
from __future__ import annotations

from typing import Protocol

from torch import Tensor

from ddl_core.config import DDLConfig
from ddl_core.model.ddlnet import DDLOutput

__all__ = ['DepthNetwork']


class DepthNetwork(Protocol):
    """DDL-Net's calling convention.

    left/right: (B, 3, H, W) RGB in [0, 1], H and W multiples of ``config.size_multiple``;
    focal_baseline, cx_offset: (B,) px*m and px; depth_planes: (B, D) or (D,) metres;
    hint_depth, hint_confidence: (B, 1, H, W) depth hints and their confidence (guided networks).
    """

    config: DDLConfig

    def __call__(self, left: Tensor, right: Tensor, focal_baseline: Tensor, cx_offset: Tensor,
                 depth_planes: Tensor, hint_depth: Tensor | None = None,
                 hint_confidence: Tensor | None = None) -> DDLOutput: ...

"""Self-supervised adaptation to a user's camera from unlabeled stereo (``ddl-adapt``, the node)."""
from __future__ import annotations

from ddl_core.adaptation.adapter import AdaptConfig, Adapter, StepLosses
from ddl_core.adaptation.losses import (
                                        edge_aware_smoothness,
                                        occlusion_mask,
                                        photometric_loss,
                                        proxy_label_loss,
                                        ssim_distance,
                                        warp_right_to_left,
)
from ddl_core.adaptation.proxy import sgbm_proxy

__all__ = ['AdaptConfig', 'Adapter', 'StepLosses', 'edge_aware_smoothness', 'occlusion_mask',
           'photometric_loss', 'proxy_label_loss', 'sgbm_proxy', 'ssim_distance', 'warp_right_to_left']

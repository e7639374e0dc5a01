"""Inference-only rewrites that leave the network's function unchanged (to float tolerance)."""
from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from ddl_core.model.ddlnet import DDLNet

__all__ = ['fold_batch_norms', 'optimise_for_inference']

_CONVS = (nn.Conv2d, nn.Conv3d)
_NORMS = (nn.BatchNorm2d, nn.BatchNorm3d)


def fold_batch_norms(module: nn.Module) -> int:
    """Fold every BatchNorm that directly follows a conv in an nn.Sequential; returns the count."""
    folded = 0
    for child in module.modules():
        if not isinstance(child, nn.Sequential):
            continue
        for index in range(len(child) - 1):
            conv, norm = child[index], child[index + 1]
            if isinstance(conv, _CONVS) and isinstance(norm, _NORMS) and norm.track_running_stats:
                # w' = w * g / s, b' = (b - mean) * g / s + beta, s = sqrt(var + eps); a copy of the
                # conv (its class kept, e.g. the plane-split Conv3d), so fold in eval mode only.
                child[index] = fuse_conv_bn_eval(conv.eval(), norm.eval())
                child[index + 1] = nn.Identity()
                folded += 1
    return folded


def optimise_for_inference(model: DDLNet) -> DDLNet:
    """A copy of ``model`` in eval mode with BatchNorm folded into the convolutions.

    2-D conv weights are made channels-last, so oneDNN runs the 2-D layers in NHWC (faster
    here; the 3-D layers are channels-last already). Same function, to float tolerance.
    """
    optimised = copy.deepcopy(model).eval()
    fold_batch_norms(optimised)
    for module in optimised.modules():
        if isinstance(module, nn.Conv2d):
            module.weight.data = module.weight.data.contiguous(memory_format=torch.channels_last)
    for parameter in optimised.parameters():
        parameter.requires_grad_(False)
    return optimised

"""Inference-only rewrites must not change the network's function."""
from __future__ import annotations

import torch
from torch import nn

from ddl_core.config import preset
from ddl_core.model import DDLNet
from ddl_core.model.fusion import fold_batch_norms, optimise_for_inference


def trained_like(config=None) -> tuple[DDLNet, tuple]:
    config = config or preset('fast').replace(num_planes=8)
    torch.manual_seed(0)
    net = DDLNet(config).train()
    x = (torch.rand(1, 3, 48, 80), torch.rand(1, 3, 48, 80), torch.tensor([90.0]), torch.tensor([2.0]))
    with torch.no_grad():
        for _ in range(3):                 # non-trivial BatchNorm running statistics
            net(*x)
        for module in net.modules():       # and non-trivial affine parameters
            if isinstance(module, (nn.BatchNorm2d, nn.BatchNorm3d)):
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.2, 0.2)
    return net.eval(), x


def test_folding_batch_norm_keeps_the_outputs() -> None:
    net, x = trained_like()
    optimised = optimise_for_inference(net)
    assert not any(isinstance(m, (nn.BatchNorm2d, nn.BatchNorm3d)) for m in optimised.modules()
                   if m is not optimised.features.compress_fine[0])
    with torch.no_grad():
        reference, folded = net(*x), optimised(*x)
    for name, a, b in zip(reference._fields, reference, folded, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-4, msg=name)


def test_folding_counts_every_conv_bn_pair() -> None:
    net, _ = trained_like()
    pairs = sum(1 for m in net.modules() if isinstance(m, (nn.BatchNorm2d, nn.BatchNorm3d)))
    # The only BatchNorm not directly after a conv is CL1_1's, which follows a sum of two convs.
    assert fold_batch_norms(net) == pairs - 1

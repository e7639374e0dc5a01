"""The whole path learns: the fast preset overfits one small rendered pair (256x128)."""
from __future__ import annotations

import numpy as np
import torch

from ddl_core.config import preset
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.losses import stage_losses
from ddl_core.model import DDLNet


def test_fast_preset_overfits_one_pair() -> None:
    torch.manual_seed(0)
    camera = DRIVINGSTEREO_HALF.resized(256, 128)     # the cost volume is at 1/8: 32x16
    sample = render_random_pair(3, camera)
    left = torch.from_numpy(sample.left).permute(2, 0, 1)[None].float() / 255
    right = torch.from_numpy(sample.right).permute(2, 0, 1)[None].float() / 255
    depth = torch.from_numpy(sample.depth)[None]
    fb, offset = torch.tensor([camera.focal_baseline]), torch.tensor([camera.cx_offset])
    config = preset('fast')
    net = DDLNet(config).train()
    optimiser = torch.optim.Adam(net.parameters(), lr=2e-3)
    history = []
    for _ in range(150):
        out = net(left, right, fb, offset)
        final, coarse = stage_losses(out, depth, supervision='depth', focal_baseline=fb,
                                     min_depth=config.min_depth, max_depth=config.max_depth)
        optimiser.zero_grad()
        (final + coarse).backward()
        optimiser.step()
        history.append(final.item())
    start, end = history[0], float(np.mean(history[-5:]))
    assert end < start / 8, (start, end)
    assert end < 2.0        # metres of mean absolute error on the training pair

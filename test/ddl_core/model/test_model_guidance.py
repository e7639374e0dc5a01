"""Guided DDL-Net: hints pooled per stage, the Gaussian over planes, and a start from unguided weights."""
from __future__ import annotations

import math

import pytest
import torch

from ddl_core.checkpoint import load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, random_street_scene, render_pair
from ddl_core.model import DDLNet
from ddl_core.model.guidance import PooledHints, plane_gaussian, pool_hints
from ddl_core.training.trainer import load_initial_weights


def test_pooling_averages_disparity_and_weighs_by_confidence() -> None:
    depth = torch.tensor([[[[10.0, 20.0], [float('nan'), 5.0]]]])
    confidence = torch.tensor([[[[1.0, 1.0], [0.0, 0.5]]]])
    pooled = pool_hints(depth, confidence, 2, torch.tensor([100.0]))
    # Disparities 10 and 5 (weight 1 each), 20 (weight 0.5): mean 8.0 -> depth 12.5 m.
    assert pooled.depth.item() == pytest.approx(100.0 / ((10 + 5 + 0.5 * 20) / 2.5))
    assert pooled.weight.item() == pytest.approx(2.5 / 4)
    empty = pool_hints(torch.full((1, 1, 2, 2), float('nan')), torch.zeros(1, 1, 2, 2), 2, torch.tensor([100.0]))
    assert empty.depth.item() == 0.0 and empty.weight.item() == 0.0


def test_the_gaussian_peaks_at_the_hinted_plane_and_is_zero_without_a_hint() -> None:
    planes = torch.linspace(1.0, 80.0, 24).unsqueeze(0)
    hints = PooledHints(depth=torch.tensor([[[[planes[0, 7].item(), 30.0]]]]), weight=torch.tensor([[[[1.0, 0.0]]]]))
    bump = plane_gaussian(hints, planes)
    assert bump.shape == (1, 24, 1, 2)
    assert bump[0, :, 0, 0].argmax().item() == 7 and bump[0, 7, 0, 0].item() == pytest.approx(1.0)
    assert bump[0, 6, 0, 0].item() == pytest.approx(math.exp(-0.5), rel=1e-4)   # one spacing away
    assert (bump[0, :, 0, 1] == 0).all()


@pytest.fixture(scope='module')
def networks() -> tuple[DDLNet, DDLNet]:
    shipped, _ = load_checkpoint('ddl_core/weights/ddlnet_fast.pt')
    guided = DDLNet(shipped.config.replace(guidance='hints'))
    load_initial_weights(guided, shipped.state_dict())
    return shipped.eval(), guided.eval()


@pytest.fixture(scope='module')
def pair():
    camera = DRIVINGSTEREO_HALF.resized(448, 192)
    sample = render_pair(random_street_scene(11), camera, noise_std=1.0, seed=11)
    def tensor(image):
        return torch.from_numpy(image).permute(2, 0, 1).float().unsqueeze(0).contiguous() / 255.0
    return (tensor(sample.left), tensor(sample.right), torch.tensor([camera.focal_baseline]),
            torch.tensor([camera.cx_offset]), torch.from_numpy(sample.depth))


def test_unguided_weights_in_a_guided_network_give_the_same_depth_without_hints(networks, pair) -> None:
    shipped, guided = networks
    left, right, fb, offset, _ = pair
    with torch.no_grad():
        before, after = shipped(left, right, fb, offset), guided(left, right, fb, offset)
        nothing = guided(left, right, fb, offset, None, torch.full((1, 1, 192, 448), float('nan')),
                         torch.zeros(1, 1, 192, 448))
    torch.testing.assert_close(after.depth, before.depth)
    torch.testing.assert_close(nothing.depth, before.depth)


def test_true_hints_pull_the_untrained_guided_network_to_the_truth(networks, pair) -> None:
    shipped, guided = networks
    left, right, fb, offset, truth = pair
    known = torch.isfinite(truth) & (truth < 80)
    sparse = torch.where(known & (torch.rand(truth.shape, generator=torch.Generator().manual_seed(0)) < 0.2),
                         truth, torch.tensor(float('nan')))
    with torch.no_grad():
        plain = shipped(left, right, fb, offset).depth[0]
        hinted = guided(left, right, fb, offset, None, sparse[None, None], torch.isfinite(sparse)[None, None].float()).depth[0]
    plain_error = (plain - truth).abs()[known].mean()
    hinted_error = (hinted - truth).abs()[known].mean()
    assert hinted_error < 0.95 * plain_error      # 2.56 -> 2.37 m with these weights


def test_every_hint_parameter_learns(pair) -> None:
    torch.manual_seed(0)
    shipped, _ = load_checkpoint('ddl_core/weights/ddlnet_fast.pt')
    guided = DDLNet(shipped.config.replace(guidance='hints')).train()
    load_initial_weights(guided, shipped.state_dict())
    left, right, fb, offset, truth = pair
    out = guided(left, right, fb, offset, None, truth[None, None], torch.ones(1, 1, 192, 448))
    known = torch.isfinite(truth) & (truth < 80)
    (out.depth[0] - truth).abs()[known].mean().backward()
    for name in ('coarse.aggregation.hint_conv.weight', 'coarse.hint_gain', 'refinement.hint_gain'):
        parameter = dict(guided.named_parameters())[name]
        assert parameter.grad is not None and parameter.grad.abs().sum() > 0, name
    first = guided.refinement.scale_layer.layers[0][0].weight.grad     # the widened SU input
    assert first is not None and first[:, -2:].abs().sum() > 0

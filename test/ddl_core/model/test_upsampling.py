"""The convex upsampler: bilinear at initialisation, a convex combination always, able to keep edges."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from ddl_core.config import preset
from ddl_core.model import DDLNet
from ddl_core.model.upsampling import ConvexUpsampler
from ddl_core.training.trainer import load_initial_weights


@pytest.mark.parametrize('factor', [2, 4])
def test_fresh_upsampler_is_bilinear_upsampling(factor: int) -> None:
    torch.manual_seed(0)
    value = torch.rand(2, 1, 6, 9) * 50 + 1
    upsampler = ConvexUpsampler(factor=factor, feature_channels=5)
    out = upsampler(value, torch.randn(2, 3, 6 * factor, 9 * factor), torch.randn(2, 5, 6, 9))
    expected = F.interpolate(value, scale_factor=factor, mode='bilinear', align_corners=False)
    assert out.shape == expected.shape
    # The bilinear weights' zeros are 1e-4 in the logits: at most ~1e-3 of the local range apart.
    assert torch.allclose(out, expected, atol=1e-3 * 50)


def test_any_weights_give_a_convex_combination_of_the_neighbours() -> None:
    torch.manual_seed(1)
    upsampler = ConvexUpsampler(factor=4, feature_channels=3)
    for parameter in upsampler.parameters():
        parameter.data.normal_(0, 2.0)
    value = torch.rand(1, 1, 5, 7) * 10
    out = upsampler(value, torch.randn(1, 3, 20, 28), torch.randn(1, 3, 5, 7))
    padded = F.pad(value, (1, 1, 1, 1), mode='replicate')
    low = -F.max_pool2d(-padded, 3, stride=1)
    high = F.max_pool2d(padded, 3, stride=1)
    repeat = lambda m: m.repeat_interleave(4, 2).repeat_interleave(4, 3)  # noqa: E731
    assert (out >= repeat(low) - 1e-5).all() and (out <= repeat(high) + 1e-5).all()
    assert not torch.allclose(out, F.interpolate(value, scale_factor=4, mode='bilinear'), atol=0.1)


def test_an_edge_can_be_kept_sharp_where_bilinear_blends_it() -> None:
    # A step between depth 2 and 20 m inside coarse column 3; weights trained for a few steps on the
    # full-resolution step learn to pick a side, which bilinear upsampling cannot.
    torch.manual_seed(2)
    coarse = torch.full((1, 1, 4, 8), 20.0)
    coarse[..., :3] = 2.0
    truth = torch.full((1, 1, 16, 32), 20.0)
    truth[..., :13] = 2.0                                  # the edge at full-res column 13 (coarse 3.25)
    image = (truth - 11) / 9                               # the image shows the edge
    image = image.expand(1, 3, 16, 32)
    upsampler = ConvexUpsampler(factor=4, feature_channels=1)
    features = torch.zeros(1, 1, 4, 8)
    bilinear_error = (F.interpolate(coarse, scale_factor=4, mode='bilinear') - truth).abs().mean()
    optimiser = torch.optim.Adam(upsampler.parameters(), lr=0.05)
    for _ in range(150):
        optimiser.zero_grad()
        loss = (upsampler(coarse, image, features) - truth).abs().mean()
        loss.backward()
        optimiser.step()
    assert loss.item() < 0.3 * bilinear_error.item()


def test_a_bilinear_checkpoint_initialises_a_convex_model_to_the_same_output() -> None:
    fast = preset('fast').replace(num_planes=8)
    torch.manual_seed(3)
    bilinear = DDLNet(fast).eval()
    convex = DDLNet(fast.replace(upsampling='convex')).eval()
    load_initial_weights(convex, bilinear.state_dict())
    left, right = torch.rand(1, 3, 64, 128), torch.rand(1, 3, 64, 128)
    inputs = (left, right, torch.tensor([50.0]), torch.tensor([0.0]))
    with torch.no_grad():
        a, b = bilinear(*inputs), convex(*inputs)
    assert torch.allclose(a.depth, b.depth, rtol=2e-3, atol=1e-2)
    assert torch.equal(a.scale_uncertainty, b.scale_uncertainty)
    # Only the upsampler may be missing: other mismatches are refused.
    state = bilinear.state_dict()
    state.pop(next(key for key in state if key.startswith('coarse.')))
    with pytest.raises(RuntimeError, match='coarse'):
        load_initial_weights(convex, state)


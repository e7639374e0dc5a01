from __future__ import annotations

import pytest
import torch

from ddl_core.config import preset
from ddl_core.model import DDLNet
from ddl_core.model.coarse import build_cost_volume
from ddl_core.model.planes import make_depth_planes

# A tiny network: fast widths, few planes, for speed.
TINY = preset('fast').replace(num_planes=8, min_depth=2.0, max_depth=40.0)


def inputs(height: int = 37, width: int = 70, batch: int = 1, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    left = torch.rand(batch, 3, height, width, generator=generator)
    right = torch.rand(batch, 3, height, width, generator=generator)
    return left, right, torch.full((batch,), 120.0), torch.full((batch,), 1.5)


@pytest.mark.parametrize(('height', 'width'), [(37, 70), (32, 64), (45, 33)])
def test_output_shapes_on_odd_sizes(height: int, width: int) -> None:
    net = DDLNet(TINY).eval()
    with torch.no_grad():
        out = net(*inputs(height, width, batch=2))
    for name in out._fields:
        assert getattr(out, name).shape == (2, height, width), name
        assert torch.isfinite(getattr(out, name)).all(), name


def test_gradients_reach_every_parameter() -> None:
    torch.manual_seed(0)
    net = DDLNet(TINY).train()
    out = net(*inputs())
    (out.depth.mean() + out.coarse_depth.mean()).backward()
    missing = [name for name, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert missing == []


def test_forward_is_deterministic() -> None:
    torch.manual_seed(1)
    net = DDLNet(TINY).eval()
    with torch.no_grad():
        a, b = net(*inputs()), net(*inputs())
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)


@pytest.mark.parametrize('sampling', ['depth', 'disparity'])
@pytest.mark.parametrize('refinement', ['gu', 'fixed-su', 'none'])
@pytest.mark.parametrize('supervision', ['depth', 'disparity'])
def test_every_variant_runs_inside_the_configured_range(sampling: str, refinement: str,
                                                        supervision: str) -> None:
    config = TINY.replace(plane_sampling=sampling, refinement=refinement, supervision=supervision,
                          fixed_scale_uncertainty=3.0 if supervision == 'depth' else 1.0)
    torch.manual_seed(2)
    net = DDLNet(config).eval()
    with torch.no_grad():
        out = net(*inputs())
    tolerance = 1e-3
    for depth in (out.depth, out.coarse_depth):
        assert depth.min() >= config.min_depth - tolerance
        assert depth.max() <= config.max_depth + tolerance
    assert (out.scale_uncertainty >= 0).all()
    if refinement == 'none':
        assert torch.equal(out.depth, out.coarse_depth)
    else:
        # The refined depth stays within the SU reach of the coarse one (2 SU each way).
        assert ((out.depth - out.coarse_depth).abs() <= 2 * out.scale_uncertainty + 1e-3).all()
    assert ((out.confidence >= 0) & (out.confidence <= 1 + 1e-6)).all()


def test_plane_count_and_range_are_runtime_inputs() -> None:
    net = DDLNet(TINY).eval()
    left, right, fb, offset = inputs()
    planes = make_depth_planes(5.0, 20.0, 12, sampling='depth', focal_baseline=fb)
    with torch.no_grad():
        out = net(left, right, fb, offset, planes)
    assert out.depth.min() >= 5.0 - 1e-3 and out.depth.max() <= 20.0 + 1e-3


def test_cost_volume_columns_follow_the_plane_disparity() -> None:
    # Right features = column index; plane shifting by 2.5 columns reads x - 2.5.
    right = torch.arange(8.0).view(1, 1, 1, 8).expand(1, 1, 2, 8)
    left = torch.zeros_like(right)
    volume = build_cost_volume(left, right, torch.tensor([[0.0, 2.5]]))
    assert volume.shape == (1, 2, 2, 2, 8)
    torch.testing.assert_close(volume[0, 1, 0, 0], torch.arange(8.0))
    torch.testing.assert_close(volume[0, 1, 1, 0, 3:], torch.arange(5.0) + 0.5)
    assert (volume[0, 1, 1, 0, :2] == 0).all()      # x - 2.5 < 0: outside the right image


def test_depth_planes_give_uniform_depth_steps() -> None:
    fb = torch.tensor([100.0])
    planes = make_depth_planes(1.0, 5.0, 5, sampling='depth', focal_baseline=fb)
    torch.testing.assert_close(planes, torch.tensor([[1.0, 2.0, 3.0, 4.0, 5.0]]))
    disparity = 100.0 / make_depth_planes(1.0, 5.0, 5, sampling='disparity', focal_baseline=fb)
    steps = disparity[0, :-1] - disparity[0, 1:]
    torch.testing.assert_close(steps, steps[0].expand(4))



def test_per_sample_ranges_equal_one_range_per_call() -> None:
    fb = torch.tensor([100.0, 100.0])
    planes = make_depth_planes(torch.tensor([1.0, 2.0]), torch.tensor([5.0, 10.0]), 5, sampling='depth',
                               focal_baseline=fb)
    torch.testing.assert_close(planes[1], make_depth_planes(2.0, 10.0, 5, sampling='depth',
                                                            focal_baseline=fb[:1])[0])
    disparity = make_depth_planes(torch.tensor([1.0, 2.0]), torch.tensor([5.0, 10.0]), 5, sampling='disparity',
                                  focal_baseline=fb)
    torch.testing.assert_close(disparity[1], make_depth_planes(2.0, 10.0, 5, sampling='disparity',
                                                               focal_baseline=fb[:1])[0])


def test_fixed_scale_uncertainty_scales_with_the_depth_range() -> None:
    net = DDLNet(TINY.replace(refinement='fixed-su')).eval()
    left, right, fb, offset = inputs()
    with torch.no_grad():
        default = net(left, right, fb, offset)
        narrow = net(left, right, fb, offset, make_depth_planes(2.0, 2.0 + 38.0 / 10, 8, sampling='depth',
                                                                 focal_baseline=fb))
    torch.testing.assert_close(default.scale_uncertainty, torch.full_like(default.scale_uncertainty, 5.0))
    torch.testing.assert_close(narrow.scale_uncertainty, torch.full_like(narrow.scale_uncertainty, 0.5))


def test_l2_feature_normalisation_gives_unit_rms_features() -> None:
    torch.manual_seed(0)
    net = DDLNet(TINY.replace(feature_normalisation='l2')).eval()
    left, *_ = inputs()
    with torch.no_grad():
        coarse, fine = net.features(left)
    for features in (coarse, fine):
        torch.testing.assert_close(features.pow(2).mean(1), torch.ones_like(features[:, 0]), rtol=1e-4, atol=1e-4)
    plain = DDLNet(TINY)
    assert set(plain.state_dict()) == set(net.state_dict())     # parameter-free: same weights fit

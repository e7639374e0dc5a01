"""ONNX export matches PyTorch (when onnx and onnxruntime are installed; they are optional)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from ddl_core.config import preset
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.inference import DepthEstimator
from ddl_core.model import DDLNet

pytest.importorskip('onnx')
pytest.importorskip('onnxruntime')

from ddl_core.onnx_backend import compare, export_onnx


def test_onnx_matches_pytorch_and_runs_as_an_estimator_backend(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = DDLNet(preset('fast').replace(num_planes=16))
    path = export_onnx(model, tmp_path / 'fast.onnx', height=64, width=128)
    differences = compare(model, path, height=64, width=128)
    assert max(differences.values()) < 1e-3, differences
    camera = DRIVINGSTEREO_HALF.resized(120, 60)          # padded up to the exported 128x64
    sample = render_random_pair(4, camera)
    onnx_result = DepthEstimator.from_onnx(path).predict(sample.left, sample.right, camera)
    torch_result = DepthEstimator(model).predict(sample.left, sample.right, camera)
    # Same padding (128x64) in both: equal up to float differences.
    torch_padded = DepthEstimator(model)
    torch_padded.fixed_input_size = (64, 128)
    padded = torch_padded.predict(sample.left, sample.right, camera)
    np.testing.assert_allclose(onnx_result.coarse_depth, padded.coarse_depth, rtol=1e-3, atol=1e-3)
    assert onnx_result.depth.shape == torch_result.depth.shape == (60, 120)
    with pytest.raises(ValueError, match='larger than the ONNX model'):
        DepthEstimator.from_onnx(path).predict(*(np.zeros((70, 130, 3), np.uint8),) * 2,
                                               DRIVINGSTEREO_HALF.resized(130, 70))


def test_convex_upsampling_exports(tmp_path: Path) -> None:
    torch.manual_seed(1)
    model = DDLNet(preset('fast').replace(num_planes=8, upsampling='convex'))
    assert model.upsampler is not None
    for parameter in model.upsampler.parameters():     # weights that are not bilinear
        parameter.data.normal_(0, 0.5)
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        path = export_onnx(model, tmp_path / 'convex.onnx', height=64, width=128)
    # Issue 40: ddl-export printed pages of TracerWarnings (a fixed-size export's shapes, by design).
    assert not [w for w in caught if issubclass(w.category, torch.jit.TracerWarning) or 'Constant folding' in str(w.message)]
    differences = compare(model, path, height=64, width=128)
    assert max(differences.values()) < 1e-3, differences


@pytest.mark.parametrize('name', ['ddlnet_fast_unguided.pt', 'ddlnet_fast.pt'])
def test_the_shipped_checkpoints_export_within_the_documented_figures(tmp_path: Path, name: str) -> None:
    """docs/library.md's figures (issue 30: once "< 1e-3 m", while the shipped network gave 9e-3 m)."""
    from ddl_core.checkpoint import load_checkpoint
    model, _ = load_checkpoint(Path(__file__).resolve().parents[2] / 'ddl_core' / 'weights' / name)
    path = export_onnx(model, tmp_path / 'shipped.onnx', height=128, width=256)
    differences = compare(model, path, height=128, width=256)
    assert differences['depth p99'] < 1e-3 and differences['depth relative'] < 5e-3, differences
    assert differences['coarse_depth relative'] < 1e-4 and differences['confidence'] < 1e-4, differences


def test_a_guided_export_takes_the_hints_and_matches_pytorch(tmp_path: Path) -> None:
    """The guided network exports with its hint inputs; as an estimator backend it publishes the
    same depth as the PyTorch one from the same SGBM hints (every hint kept: no trust head)."""
    torch.manual_seed(0)
    model = DDLNet(preset('fast').replace(num_planes=16, guidance='hints'))
    path = export_onnx(model, tmp_path / 'guided.onnx', height=64, width=128)
    differences = compare(model, path, height=64, width=128)       # with sparse hints as inputs
    assert max(differences.values()) < 1e-3, differences
    camera = DRIVINGSTEREO_HALF.resized(128, 64)
    sample = render_random_pair(5, camera)
    onnx_estimator = DepthEstimator.from_onnx(path, guidance='sgbm')
    assert onnx_estimator.model.guided
    onnx_result = onnx_estimator.predict(sample.left, sample.right, camera)
    torch_result = DepthEstimator(model, guidance='sgbm').predict(sample.left, sample.right, camera)
    assert onnx_result.hint_density > 0.3 and onnx_result.hinted is not None and onnx_result.hinted.any()
    np.testing.assert_array_equal(onnx_result.hinted, torch_result.hinted)
    both = np.isfinite(onnx_result.depth) & np.isfinite(torch_result.depth)
    assert both.mean() > 0.5
    np.testing.assert_allclose(onnx_result.depth[both], torch_result.depth[both], rtol=1e-3, atol=1e-3)
    # Without hints the guided graph still runs (an empty hint map); the trust head is not there.
    assert np.isfinite(DepthEstimator.from_onnx(path, guidance='none').predict(
        sample.left, sample.right, camera).coarse_depth).all()
    with pytest.raises(ValueError, match='trust head'):
        DepthEstimator.from_onnx(path, guidance='sgbm', hint_trust=0.5).predict(sample.left, sample.right, camera)

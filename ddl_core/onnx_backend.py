"""ONNX export of DDL-Net and the onnxruntime backend for DepthEstimator (``ddl-export`` is the command).

The exported graph is the BatchNorm-folded network with inputs (left, right, focal_baseline,
cx_offset, depth_planes) and outputs (depth, coarse_depth, scale_uncertainty, confidence), exactly
as ``DDLNet.forward``; the model config travels in the file's metadata. onnxruntime is optional.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ddl_core.config import DDLConfig
from ddl_core.errors import DDLError
from ddl_core.model import DDLNet, DDLOutput
from ddl_core.model.fusion import optimise_for_inference

__all__ = ['INPUT_NAMES', 'OUTPUT_NAMES', 'OnnxDDLNet', 'compare', 'export_onnx']

INPUT_NAMES = ('left', 'right', 'focal_baseline', 'cx_offset', 'depth_planes')
OUTPUT_NAMES = ('depth', 'coarse_depth', 'scale_uncertainty', 'confidence')


def _example(model: DDLNet, height: int, width: int) -> tuple[torch.Tensor, ...]:
    generator = torch.Generator().manual_seed(0)
    focal_baseline = torch.tensor([546.0])
    return (torch.rand(1, 3, height, width, generator=generator),
            torch.rand(1, 3, height, width, generator=generator),
            focal_baseline, torch.tensor([0.0]), model.default_planes(focal_baseline))


def export_onnx(model: DDLNet, path: str | Path, *, height: int, width: int, opset: int = 17) -> Path:
    """Export at a fixed input size (pad/resize to it, as DepthEstimator does). Returns the path."""
    import onnx
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    optimised = optimise_for_inference(model)
    with torch.no_grad():
        torch.onnx.export(optimised, _example(optimised, height, width), str(path),
                          input_names=list(INPUT_NAMES), output_names=list(OUTPUT_NAMES),
                          opset_version=opset, dynamo=False)
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = 'ddl_config', json.dumps(model.config.to_dict())
    onnx.save(proto, str(path))
    return path


class OnnxDDLNet:
    """A DepthNetwork backed by onnxruntime: DDLNet's inputs, a DDLOutput of tensors."""

    def __init__(self, path: str | Path, *, num_threads: int | None = None):
        import onnxruntime
        options = onnxruntime.SessionOptions()
        if num_threads:
            options.intra_op_num_threads = num_threads
        self.session = onnxruntime.InferenceSession(str(path), options, providers=['CPUExecutionProvider'])
        metadata = self.session.get_modelmeta().custom_metadata_map
        if 'ddl_config' not in metadata:
            raise DDLError(f'{path} has no ddl_config metadata: not exported by ddl-export')
        self.config = DDLConfig.from_dict(json.loads(metadata['ddl_config']))
        shape = self.session.get_inputs()[0].shape
        self.input_size = (int(shape[2]), int(shape[3]))   # (height, width) it was exported for

    def __call__(self, left: torch.Tensor, right: torch.Tensor, focal_baseline: torch.Tensor,
                 cx_offset: torch.Tensor, depth_planes: torch.Tensor) -> DDLOutput:
        if tuple(left.shape[-2:]) != self.input_size:
            raise DDLError(f'this ONNX model takes {self.input_size[1]}x{self.input_size[0]} inputs, '
                           f'got {left.shape[-1]}x{left.shape[-2]}')
        feeds = {name: np.ascontiguousarray(tensor.detach().cpu().numpy(), dtype=np.float32)
                 for name, tensor in zip(INPUT_NAMES, (left, right, focal_baseline, cx_offset, depth_planes), strict=True)}
        outputs = self.session.run(list(OUTPUT_NAMES), feeds)
        return DDLOutput(*(torch.from_numpy(o) for o in outputs))


def compare(model: DDLNet, path: str | Path, *, height: int, width: int) -> dict[str, Any]:
    """Max abs difference per output between onnxruntime and the PyTorch model, on random input;
    for the outputs in metres also relative to the value (``<name> relative``), and the depth's
    99th percentile (``depth p99``)."""
    optimised = optimise_for_inference(model)
    inputs = _example(optimised, height, width)
    with torch.no_grad():
        reference = optimised(*inputs)
    exported = OnnxDDLNet(path)(*inputs)
    report: dict[str, Any] = {}
    for name, a, b in zip(OUTPUT_NAMES, reference, exported, strict=True):
        report[name] = float((a - b).abs().max())
        if name != 'confidence':
            report[f'{name} relative'] = float(((a - b).abs() / a.abs().clamp(min=1e-6)).max())
        if name == 'depth':     # the refinement's few outliers aside (a candidate chosen otherwise)
            report['depth p99'] = float(torch.quantile((a - b).abs().flatten().double(), 0.99))
    return report

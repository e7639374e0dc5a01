"""ONNX export of DDL-Net and the onnxruntime backend for DepthEstimator (``ddl-export`` is the command).

The exported graph is the BatchNorm-folded network with inputs (left, right, focal_baseline,
cx_offset, depth_planes; a guided network also hint_depth and hint_confidence, (1, 1, H, W) each)
and outputs (depth, coarse_depth, scale_uncertainty, confidence), exactly as ``DDLNet.forward``;
the model config travels in the file's metadata. The hints' trust head is not exported: a guided
export keeps every hint (``hint_trust`` 0, the default). onnxruntime is optional.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ddl_core.config import DDLConfig
from ddl_core.errors import DDLError
from ddl_core.model import DDLNet, DDLOutput
from ddl_core.model.fusion import optimise_for_inference

__all__ = ['HINT_INPUT_NAMES', 'INPUT_NAMES', 'OUTPUT_NAMES', 'OnnxDDLNet', 'compare', 'export_onnx']

INPUT_NAMES = ('left', 'right', 'focal_baseline', 'cx_offset', 'depth_planes')
#: A guided network's further inputs: hint depth (m, NaN = none) and confidence in [0, 1].
HINT_INPUT_NAMES = ('hint_depth', 'hint_confidence')
OUTPUT_NAMES = ('depth', 'coarse_depth', 'scale_uncertainty', 'confidence')


def _example(model: DDLNet, height: int, width: int) -> tuple[torch.Tensor, ...]:
    generator = torch.Generator().manual_seed(0)
    focal_baseline = torch.tensor([546.0])
    inputs = (torch.rand(1, 3, height, width, generator=generator),
              torch.rand(1, 3, height, width, generator=generator),
              focal_baseline, torch.tensor([0.0]), model.default_planes(focal_baseline))
    if not model.guided:
        return inputs
    # Sparse hints (a fifth of the pixels) between 2 and 60 m, NaN elsewhere.
    hinted = torch.rand(1, 1, height, width, generator=generator) < 0.2
    depth = 2.0 + 58.0 * torch.rand(1, 1, height, width, generator=generator)
    return (*inputs, torch.where(hinted, depth, torch.full_like(depth, float('nan'))), hinted.float())


def export_onnx(model: DDLNet, path: str | Path, *, height: int, width: int, opset: int = 17) -> Path:
    """Export at a fixed input size (pad/resize to it, as DepthEstimator does). Returns the path."""
    import onnx
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    optimised = optimise_for_inference(model)
    with torch.no_grad(), warnings.catch_warnings():
        # The tracer warns at every shape turned into a constant: this export is of one fixed
        # size by design (the docstring), so the pages of TracerWarnings say nothing to the user.
        warnings.simplefilter('ignore', torch.jit.TracerWarning)
        # The exporter's own note that it folds no Slice with steps > 1 (opset >= 10): the graph is
        # right either way (test_export compares it with PyTorch).
        warnings.filterwarnings('ignore', message='Constant folding', category=UserWarning)
        torch.onnx.export(optimised, _example(optimised, height, width), str(path),
                          input_names=list(INPUT_NAMES + (HINT_INPUT_NAMES if model.guided else ())),
                          output_names=list(OUTPUT_NAMES),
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
        #: A guided export takes hints (and has no trust head: every hint is kept).
        self.guided = [i.name for i in self.session.get_inputs()][len(INPUT_NAMES):] == list(HINT_INPUT_NAMES)
        self.trust = None

    def __call__(self, left: torch.Tensor, right: torch.Tensor, focal_baseline: torch.Tensor,
                 cx_offset: torch.Tensor, depth_planes: torch.Tensor, hint_depth: torch.Tensor | None = None,
                 hint_confidence: torch.Tensor | None = None) -> DDLOutput:
        if tuple(left.shape[-2:]) != self.input_size:
            raise DDLError(f'this ONNX model takes {self.input_size[1]}x{self.input_size[0]} inputs, '
                           f'got {left.shape[-1]}x{left.shape[-2]}')
        tensors = [left, right, focal_baseline, cx_offset, depth_planes]
        names = list(INPUT_NAMES)
        if self.guided:      # no hints: an empty map (every confidence 0)
            empty = torch.zeros((1, 1, *self.input_size))
            tensors += [torch.full_like(empty, float('nan')) if hint_depth is None else hint_depth,
                        empty if hint_confidence is None else hint_confidence]
            names += HINT_INPUT_NAMES
        feeds = {name: np.ascontiguousarray(tensor.detach().cpu().numpy(), dtype=np.float32)
                 for name, tensor in zip(names, tensors, strict=True)}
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

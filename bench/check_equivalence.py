"""Accuracy of a fixed checkpoint with and without the inference-only speed-ups, on the same frames.

    python -m bench.check_equivalence [--checkpoint ddl_core/weights/ddlnet_fast.pt] [--seeds 2000000:20]

"optimised" is DepthEstimator as shipped (BatchNorm folded, channels-last 2-D convs, plane-split
Conv3d, the entry conv without the concatenation). "reference" is the same checkpoint run plainly:
BatchNorm as trained, PyTorch's native conv3d, the concatenation cost volume built and convolved.
Prints the PMAE table of both and the largest per-pixel depth difference.
"""
from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from pathlib import Path
from unittest import mock

import numpy as np
import torch

from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from ddl_core.data.cache import cache_path, render_cache
from ddl_core.data.datasets import CachedFrames
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
from ddl_core.inference import DepthEstimator
from ddl_core.metrics import DepthErrorAccumulator, format_pmae_table
from ddl_core.model.layers import Conv3d
from ddl_core.postprocess import PostProcessing


@contextlib.contextmanager
def reference_convolutions() -> Iterator[None]:
    """Native conv3d everywhere; the entry conv over the materialised concatenation."""
    def concat_then_conv(self: Conv3d, constant: torch.Tensor, volume: torch.Tensor) -> torch.Tensor:
        expanded = constant.unsqueeze(2).expand(-1, -1, volume.shape[2], -1, -1)
        return torch.nn.functional.conv3d(torch.cat((expanded, volume), 1), self.weight, self.bias,
                                          self.stride, self.padding)
    with mock.patch.object(Conv3d, '_eligible', lambda self, x: False), \
            mock.patch.object(Conv3d, 'forward_concat', concat_then_conv):
        yield


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument('--seeds', default='2000000:20')
    parser.add_argument('--cache-dir', type=Path, default=Path('out/cache/eval_synthetic'))
    args = parser.parse_args()
    first, _, count = args.seeds.partition(':')
    seeds = range(int(first), int(first) + int(count or 1))
    render_cache(args.cache_dir, seeds, camera=DRIVINGSTEREO_HALF, workers=2)
    frames = CachedFrames([cache_path(args.cache_dir, s) for s in seeds])
    model, _ = load_checkpoint(args.checkpoint)
    optimised = DepthEstimator(model, post=PostProcessing.bare())
    reference = DepthEstimator(model, post=PostProcessing.bare())
    reference.model = model.eval()              # as trained: no folding, default memory format
    accumulators = {'optimised': DepthErrorAccumulator(), 'reference': DepthErrorAccumulator()}
    largest = 0.0
    for index in range(len(frames)):
        left, right, depth, camera = frames.read(index)
        assert depth is not None
        fast = optimised.predict(left, right, camera).depth
        with reference_convolutions():
            plain = reference.predict(left, right, camera).depth
        accumulators['optimised'].update(fast, depth, focal_baseline=camera.focal_baseline)
        accumulators['reference'].update(plain, depth, focal_baseline=camera.focal_baseline)
        both = np.isfinite(fast) & np.isfinite(plain)
        largest = max(largest, float(np.abs(fast[both] - plain[both]).max()))
        if (np.isfinite(fast) != np.isfinite(plain)).any():
            print(f'frame {index}: {(np.isfinite(fast) != np.isfinite(plain)).sum()} pixels valid in one only')
    print(format_pmae_table({name: acc.result() for name, acc in accumulators.items()}))
    print(f'largest |optimised - reference| depth over {len(frames)} frames: {largest:.2e} m')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""The network's forward pass in each memory format, side by side on this CPU (issue 27).

The inference path runs the 2-D convolutions channels-last (``optimise_for_inference``) on a
channels-last input. Which format is faster depends on the CPU (oneDNN's kernels differ): this
times the shipped guided network, with its SGBM hints given, on a rendered 881x400 pair, in
interleaved runs, and prints each format's median and the largest depth difference to today's.

    python -m bench.memory_format [--runs 6] [--threads 2]
"""
from __future__ import annotations

import argparse
import copy
import statistics
import time

import torch
import torch.nn.functional as F
from torch import nn

from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.inference import DepthEstimator
from ddl_core.model.fusion import optimise_for_inference


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--runs', type=int, default=6)
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    channels_last = optimise_for_inference(model)
    contiguous = copy.deepcopy(channels_last)
    for module in contiguous.modules():
        if isinstance(module, nn.Conv2d):
            module.weight.data = module.weight.data.contiguous()
    camera = DRIVINGSTEREO_HALF
    sample = render_random_pair(1, camera)
    estimator = DepthEstimator(model)
    hints = estimator.make_hints(sample.left, sample.right, camera)
    multiple = model.config.size_multiple
    pad_h, pad_w = (-camera.height) % multiple, (-camera.width) % multiple

    def inputs(memory_format: torch.memory_format) -> tuple[torch.Tensor, ...]:
        pair = torch.stack([torch.from_numpy(image).permute(2, 0, 1).float() / 255.0
                            for image in (sample.left, sample.right)])
        pair = F.pad(pair, (0, pad_w, 0, pad_h), mode='replicate').contiguous(memory_format=memory_format)
        hint_depth = F.pad(torch.from_numpy(hints.depth)[None, None], (0, pad_w, 0, pad_h), value=float('nan'))
        hint_confidence = F.pad(torch.from_numpy(hints.confidence)[None, None], (0, pad_w, 0, pad_h), value=0.0)
        return pair[0:1], pair[1:2], hint_depth, hint_confidence

    focal_baseline = torch.tensor([camera.focal_baseline])
    cx_offset = torch.tensor([camera.cx_offset])
    planes = estimator.depth_planes(camera)
    variants = {'channels-last weights and input (today)': (channels_last, torch.channels_last),
                'NCHW weights and input': (contiguous, torch.contiguous_format),
                'channels-last weights, NCHW input': (channels_last, torch.contiguous_format)}
    times: dict[str, list[float]] = {name: [] for name in variants}
    depth: dict[str, torch.Tensor] = {}
    with torch.inference_mode():
        for name, (network, memory_format) in variants.items():         # warm-up (oneDNN primitives)
            left, right, hint_depth, hint_confidence = inputs(memory_format)
            depth[name] = network(left, right, focal_baseline, cx_offset, planes, hint_depth, hint_confidence).depth
        for _ in range(args.runs):
            for name, (network, memory_format) in variants.items():
                left, right, hint_depth, hint_confidence = inputs(memory_format)
                started = time.perf_counter()
                network(left, right, focal_baseline, cx_offset, planes, hint_depth, hint_confidence)
                times[name].append(time.perf_counter() - started)
    today = depth['channels-last weights and input (today)']
    print(f'| memory format ({args.threads} threads, 881x400, guided, hints given) | median ms | min ms | '
          'max |depth - today| m |')
    print('|---|---|---|---|')
    for name in variants:
        difference = float((depth[name] - today).abs().nan_to_num().max())
        print(f'| {name} | {statistics.median(times[name]) * 1000:.0f} | {min(times[name]) * 1000:.0f} | '
              f'{difference:.1e} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

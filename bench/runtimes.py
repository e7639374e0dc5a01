"""The guided network, hints included, in each runtime: torch (NCHW, channels-last), onnxruntime, OpenVINO.

    python -m bench.runtimes --threads 2 [--rounds 9]

For each depth mode's network input (881x400 at its ``input_scale``, padded to the size multiple)
the shipped checkpoint is exported with its hint inputs (``ddl_core.onnx_backend.export_onnx``) and
run on one rendered pair with its real SGBM hints (the mode's), interleaved round after round;
medians, their ratio to the faster torch format, and each output's largest and 99th-percentile
depth difference from torch NCHW. OpenVINO is optional (``pip install openvino==2026.4.0``); without
it its rows say so. The network alone: no hints' SGBM, no post-processing. OpenCV SGBM-128 (3-way,
grey, 128 disparities, unpadded, ``--threads`` threads) on the same 881x400 pair runs in every round
beside them, and each runtime's median is also given as a multiple of its.
"""
from __future__ import annotations

import argparse
import copy
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from ddl_core.baselines import sgbm_disparity
from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.depth_modes import DEPTH_MODES
from ddl_core.inference import DepthEstimator, _network_image, as_rgb_float
from ddl_core.model.fusion import optimise_for_inference
from ddl_core.onnx_backend import HINT_INPUT_NAMES, INPUT_NAMES, OUTPUT_NAMES, export_onnx
from ddl_core.search_window import SearchWindow


def network_inputs(estimator: DepthEstimator) -> tuple[torch.Tensor, ...]:
    """The network's inputs for a rendered 881x400 pair with the estimator's SGBM hints, padded."""
    sample = render_random_pair(0, DRIVINGSTEREO_HALF)
    camera = estimator.network_camera(sample.camera)
    hints = estimator.make_hints(sample.left, sample.right, sample.camera).resized(camera.width, camera.height)
    images = [_network_image(as_rgb_float(image), sample.camera, camera) for image in (sample.left, sample.right)]
    multiple = estimator.model.config.size_multiple
    pad = (0, (-camera.width) % multiple, 0, (-camera.height) % multiple)
    batch = F.pad(torch.stack(images), pad, mode='replicate')
    hint_depth = F.pad(torch.from_numpy(hints.depth)[None, None], pad, value=float('nan'))
    hint_confidence = F.pad(torch.from_numpy(hints.confidence)[None, None], pad, value=0.0)
    return (batch[0:1].contiguous(), batch[1:2].contiguous(),
            torch.tensor([camera.focal_baseline], dtype=torch.float32),
            torch.tensor([camera.cx_offset], dtype=torch.float32), estimator.depth_planes(camera),
            hint_depth, hint_confidence)


def runtimes(checkpoint: Path, inputs: tuple[torch.Tensor, ...], folder: Path,
             threads: int) -> dict[str, Callable[[], np.ndarray] | str]:
    """Per runtime: a call returning the depth (H, W), or why it cannot run here."""
    model, _ = load_checkpoint(checkpoint)
    nchw = optimise_for_inference(model).eval()
    channels_last = copy.deepcopy(nchw)
    for module in channels_last.modules():
        if isinstance(module, torch.nn.Conv2d):
            module.weight.data = module.weight.data.contiguous(memory_format=torch.channels_last)
    last_inputs = (*(t.contiguous(memory_format=torch.channels_last) for t in inputs[:2]), *inputs[2:])

    def torch_call(network: torch.nn.Module, arguments: tuple[torch.Tensor, ...]) -> Callable[[], np.ndarray]:
        def call() -> np.ndarray:
            with torch.inference_mode():
                return network(*arguments).depth[0].numpy()
        return call
    calls: dict[str, Callable[[], np.ndarray] | str] = {
        'torch, NCHW': torch_call(nchw, inputs), 'torch, channels-last': torch_call(channels_last, last_inputs)}
    height, width = inputs[0].shape[-2:]
    path = export_onnx(model, folder / f'guided_{width}x{height}.onnx', height=height, width=width)
    feeds = {name: tensor.numpy() for name, tensor in zip(INPUT_NAMES + HINT_INPUT_NAMES, inputs, strict=True)}
    import onnxruntime
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    session = onnxruntime.InferenceSession(str(path), options, providers=['CPUExecutionProvider'])
    calls['onnxruntime'] = lambda: np.asarray(session.run(['depth'], feeds)[0][0])
    try:
        import openvino
    except ImportError:
        calls['OpenVINO'] = 'not installed (pip install openvino==2026.4.0)'
        return calls
    compiled: Any = openvino.Core().compile_model(str(path), 'CPU', {'INFERENCE_NUM_THREADS': threads,
                                                                    'PERFORMANCE_HINT': 'LATENCY'})
    request = compiled.create_infer_request()
    depth_output = compiled.output(OUTPUT_NAMES.index('depth'))
    calls['OpenVINO'] = lambda: np.asarray(request.infer(feeds)[depth_output][0])
    return calls


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument('--rounds', type=int, default=9)
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--modes', nargs='+', default=list(DEPTH_MODES), choices=list(DEPTH_MODES))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    sample = render_random_pair(0, DRIVINGSTEREO_HALF)
    grey = [cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for image in (sample.left, sample.right)]
    window = SearchWindow(0, 128, DRIVINGSTEREO_HALF.width)
    print(f'{args.threads} threads, median of {args.rounds} interleaved rounds; the network alone, with its hints')
    print('| mode (network input) | runtime | ms | x SGBM-128 | x the faster torch '
          '| depth max / p99 diff from torch NCHW (m) |')
    print('|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as folder:
        for mode in args.modes:
            estimator = DepthEstimator.from_checkpoint(args.checkpoint, depth_mode=mode, min_depth=1.0, max_depth=80.0)
            inputs = network_inputs(estimator)
            calls = runtimes(args.checkpoint, inputs, Path(folder), args.threads)
            runnable = {name: call for name, call in calls.items() if not isinstance(call, str)}
            reference = runnable['torch, NCHW']()
            for call in runnable.values():       # warm-up
                call()
            seconds: dict[str, list[float]] = {name: [] for name in runnable}
            sgbm_seconds = []
            for _ in range(args.rounds):
                for name, call in runnable.items():
                    started = time.perf_counter()
                    call()
                    seconds[name].append(time.perf_counter() - started)
                started = time.perf_counter()
                sgbm_disparity(grey[0], grey[1], window, pad=False)
                sgbm_seconds.append(time.perf_counter() - started)
            medians = {name: statistics.median(values) for name, values in seconds.items()}
            sgbm = statistics.median(sgbm_seconds)
            fastest_torch = min(medians['torch, NCHW'], medians['torch, channels-last'])
            size = f'{inputs[0].shape[-1]}x{inputs[0].shape[-2]}'
            for name, call in calls.items():
                if isinstance(call, str):
                    print(f'| {mode} ({size}) | {name} | | | | {call} |')
                    continue
                difference = np.abs(call() - reference)
                print(f'| {mode} ({size}) | {name} | {1000 * medians[name]:.0f} | {medians[name] / sgbm:.2f} '
                      f'| {fastest_torch / medians[name]:.2f} | {difference.max():.1e} / '
                      f'{np.quantile(difference, 0.99):.1e} |', flush=True)
            print(f'| {mode} ({size}) | SGBM-128 (the same rounds) | {1000 * sgbm:.0f} | 1.00 | | |', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""Speed and peak memory of DepthEstimator.predict per preset vs OpenCV SGBM, on one rendered pair.

    python -m bench.bench_inference [--runs 5] [--presets fast paper] [--size 881x400] [--threads 2 1]

Every measurement runs in its own fresh process (so peak RSS is that method's alone), on the same
rendered DrivingStereo-size pair, in this one invocation; ratios are to SGBM with 128 disparities.
Weights do not change the speed; the shipped checkpoint is used for `fast` when present.
With several ``--threads`` values, one table per thread count (OpenCV's and PyTorch's threads both
set), each with its own SGBM reference.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def _worker(method: str, runs: int, size: tuple[int, int], threads: int, checkpoint: str = '') -> dict[str, float]:
    import cv2
    import torch

    from ddl_core.baselines import sgbm_depth, sgbm_disparity
    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.config import preset
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
    from ddl_core.inference import NODE_DEFAULTS, PRECISE_SUBPIXEL_RADIUS, DepthEstimator
    from ddl_core.model import DDLNet
    from ddl_core.postprocess import PostProcessing

    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    camera = DRIVINGSTEREO_HALF.resized(*size)
    sample = render_random_pair(1000, camera)
    baseline_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    if method.startswith('sgbm'):
        from ddl_core.search_window import SearchWindow

        def call() -> object:
            if method == 'sgbm-128':      # the speed reference: 128 disparities from 0
                return sgbm_disparity(sample.left, sample.right, SearchWindow(0, 128, camera.width))
            return sgbm_depth(sample.left, sample.right, camera, min_depth=1.0, max_depth=80.0)
    else:
        name, _, variant = method.partition(':')      # e.g. fast, fast:onnx, fast:half, fast:compile, fast:safe, fast:precise
        torch.manual_seed(0)
        model = DDLNet(preset(name))
        weights = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINT
        if name == 'fast' and weights.is_file():
            from ddl_core.checkpoint import load_checkpoint
            model, _ = load_checkpoint(weights)
        if variant == 'onnx':
            import tempfile

            from ddl_core.onnx_backend import export_onnx
            path = Path(tempfile.mkdtemp()) / 'model.onnx'
            multiple = model.config.size_multiple
            pad = lambda v: -(-v // multiple) * multiple  # noqa: E731
            export_onnx(model, path, height=pad(camera.height), width=pad(camera.width))
            estimator = DepthEstimator.from_onnx(path, num_threads=threads)
        else:
            # safe: the node's default "no estimate" tests (texture with margin and noise ratio);
            # precise: those and the sub-pixel refinement (subpixel_radius 3, off by default).
            options: dict[str, Any] = {}
            if variant == 'safe':
                options = {**NODE_DEFAULTS, 'guidance': 'none'}
            elif variant == 'precise':
                options = {**NODE_DEFAULTS, 'guidance': 'none', 'subpixel_radius': PRECISE_SUBPIXEL_RADIUS}
            estimator = DepthEstimator(model, input_scale=0.5 if variant == 'half' else 1.0,
                                       compile=variant == 'compile', post=PostProcessing.bare(), **options)

        def call() -> object:
            return estimator.predict(sample.left, sample.right, camera)
    call()                                   # warm-up (allocator, oneDNN primitive cache)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        call()
        times.append((time.perf_counter() - start) * 1000)
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {'ms': statistics.median(times), 'peak_mib': peak_kib / 1024,
            'import_mib': baseline_rss / 1024}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--presets', nargs='+', default=['fast', 'fast:safe', 'fast:precise', 'fast:onnx', 'fast:half', 'paper'],
                        help='PRESET[:onnx|:half|:compile|:safe|:precise] (half = input_scale 0.5; safe = the node\'s '
                        'default texture tests; precise = those and the sub-pixel refinement)')
    parser.add_argument('--size', default='881x400', help='WIDTHxHEIGHT')
    parser.add_argument('--threads', type=int, nargs='+', default=[2])
    parser.add_argument('--checkpoint', default='', help='weights for the fast presets (default: the shipped ones)')
    parser.add_argument('--worker', help=argparse.SUPPRESS)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split('x'))
    if args.worker:
        print(json.dumps(_worker(args.worker, args.runs, (width, height), args.threads[0], args.checkpoint)))
        return 0
    for threads in args.threads:
        _table(args, width, height, threads)
    return 0


def _table(args: argparse.Namespace, width: int, height: int, threads: int) -> None:
    methods = ['sgbm-128', 'sgbm-1m', *args.presets]
    results: dict[str, dict[str, float]] = {}
    for method in methods:
        runs = args.runs if not method.startswith('paper') else max(1, min(args.runs, 2))
        command = [sys.executable, str(Path(__file__).resolve()), '--worker', method,
                   '--runs', str(runs), '--size', args.size, '--threads', str(threads),
                   '--checkpoint', args.checkpoint]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            print(f'{method}: failed\n{done.stderr}', file=sys.stderr)
            continue
        results[method] = json.loads(done.stdout.strip().splitlines()[-1])
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
    from ddl_core.search_window import search_window
    reach = search_window(DRIVINGSTEREO_HALF.resized(width, height), min_depth=1.0, max_depth=80.0).num_disparities
    names = {'sgbm-128': 'OpenCV SGBM 3-way, 128 disp.', 'sgbm-1m': f'OpenCV SGBM 3-way, {reach} disp. (1-80 m)'}
    reference = results.get('sgbm-128', {}).get('ms')
    print(f'{width}x{height}, {threads} threads, median of {args.runs} runs (paper: <= 2)')
    print('| method | ms/frame | x SGBM-128 | peak RSS MiB |')
    print('|---|---|---|---|')
    for method, value in results.items():
        ratio = f'{value["ms"] / reference:.1f}' if reference else 'n/a'
        preset_name, _, variant = method.partition(':')
        how = {'onnx': 'onnxruntime', 'half': 'input_scale 0.5', 'compile': 'torch.compile',
               'safe': 'PyTorch + the node\'s default texture test',
               'precise': 'PyTorch + texture test + sub-pixel refinement (3 px)'}.get(variant, 'PyTorch')
        label = names.get(method, f'DDL-Net `{preset_name}`, {how} (DepthEstimator.predict)')
        print(f'| {label} | {value["ms"]:.0f} | {ratio} | {value["peak_mib"]:.0f} |')
    print()


if __name__ == '__main__':
    raise SystemExit(main())

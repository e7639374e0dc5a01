"""LiDAR-like hints completed along surfaces and fused with stereo (``ddl_core.completion``), against
the default's SGBM hints alone, on the road scenes of ``bench/heldout.py``.

Sets: ``road-7100000``, ``road-7200000`` (selection: the completion's defaults were chosen on these)
and ``road-7300000``, ``road-7500000`` (held out), 1-80 m; ``road-7900000`` and then ``road-8100000``
(3 new road scenes each) are the fresh held-out sets added after looks at the held-out sky counts
prompted ``unknown_gap_factor`` and then ``past_last``, and ``road-8300000`` after the image-guided edges
(docs/benchmarks.md, "LiDAR"). Per frame and density (``--densities``,
default 1, 2.9 and 5 % of the pixels), LiDAR-like hints (``ddl_core.guidance.lidar_like_hints``:
scan lines, 3 cm noise, 10 % dropout; seeded per frame and density) are given to the default
checkpoint alone (``guidance: topic``) and with SGBM's (``sgbm+topic``), each without and with the
completion (``hint_completion``). The reference is the default (``guidance: sgbm``) on the same frame.

Columns: the dense MAE (metres; every method's holes filled the same way, ``background_fill``) per
depth bin of the ground truth, with the reference's error over the method's ("x lower": > 1 is
better), and sky pixels published nearer than 40 m (phantom obstacles; the completion never fills
stereo's unknown). The completion's own time (``complete_and_fuse``, on the same post-processed
maps ``predict`` gives it) is timed beside SGBM-128 (OpenCV SGBM 3-way, grey, 128 disparities,
unpadded) on the same frames, interleaved: the ratio is what carries between CPUs.

    python -m bench.lidar --sets road-7100000 road-7200000      # selection
    python -m bench.lidar --sets road-7300000 road-7500000 road-7900000 road-8100000      # held out
    python -m bench.lidar --sets road-8300000       # the fresh held-out set of the image-guided edges
"""
from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from bench.heldout import load_set
from bench.outside_scenes import DEFAULT_PHOTOS
from ddl_core.baselines import sgbm_disparity
from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.fill import background_fill
from ddl_core.guidance import lidar_like_hints
from ddl_core.inference import DepthEstimator, as_rgb_float
from ddl_core.postprocess import complete_and_fuse
from ddl_core.search_window import SearchWindow

BINS = ((1.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 50.0), (50.0, 60.0), (60.0, 70.0), (70.0, 80.0))
FAR = (40.0, 80.0)
REFERENCE = 'SGBM hints alone (the default)'


@dataclass
class Errors:
    """Sums of absolute dense error and pixel counts per bin, and sky phantoms."""

    sums: dict[tuple[float, float], list[float]] = field(default_factory=dict)
    sky_near: int = 0

    def add(self, depth: np.ndarray, gt: np.ndarray) -> None:
        filled = background_fill(depth)[0]
        with np.errstate(invalid='ignore'):
            for low, high in (*BINS, FAR):
                scope = np.isfinite(gt) & (gt >= low) & (gt < high)
                total = self.sums.setdefault((low, high), [0.0, 0.0])
                total[0] += float(np.abs(filled - gt)[scope].sum())
                total[1] += float(scope.sum())
            self.sky_near += int((~np.isfinite(gt) & np.isfinite(depth) & (depth < 40.0)).sum())

    def mae(self, scope: tuple[float, float]) -> float:
        total, count = self.sums.get(scope, (0.0, 0.0))
        return total / count if count else float('nan')


def table(errors: dict[str, Errors]) -> str:
    scopes = [*BINS, FAR]
    head = '| method | ' + ' | '.join(f'[{low:g}, {high:g})' for low, high in scopes) + ' | sky < 40 m |'
    lines = [head, '|---|' + '---|' * (len(scopes) + 1)]
    reference = errors[REFERENCE]
    for name, e in errors.items():
        cells = []
        for scope in scopes:
            mae = e.mae(scope)
            cells.append(f'{mae:.3f}' if name == REFERENCE else f'{mae:.3f} ({reference.mae(scope) / mae:.2f}x)')
        lines.append(f'| {name} | ' + ' | '.join(cells) + f' | {e.sky_near} |')
    return '\n'.join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sets', nargs='+', default=['road-7300000', 'road-7500000', 'road-7900000', 'road-8100000'])
    parser.add_argument('--densities', type=float, nargs='+', default=[0.01, 0.029, 0.05])
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--frames', type=int, default=None, help='only the first N frames of each set')
    parser.add_argument('--out', type=Path, default=None, help='also write the tables to this Markdown file')
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    # depth_mode accurate: the default these tables were measured with (docs/benchmarks.md, "LiDAR").
    options = dict(min_depth=1.0, max_depth=80.0, hint_completion=False, depth_mode='accurate')
    estimators = {mode: DepthEstimator.from_checkpoint(args.checkpoint, guidance=mode, **options)  # type: ignore[arg-type]
                  for mode in ('sgbm', 'topic', 'sgbm+topic')}
    errors: dict[str, Errors] = {REFERENCE: Errors()}
    completion_ms: dict[float, list[float]] = {density: [] for density in args.densities}
    sgbm_ms: list[float] = []
    frames = 0
    for set_name in args.sets:
        scene_set = load_set(set_name, aloe=None, photos=args.photos)
        for index, (left, right, gt, camera) in enumerate(scene_set.frames[:args.frames]):
            frames += 1
            image = as_rgb_float(left)        # the [0, 1] left image predict's step 6 sees
            errors[REFERENCE].add(estimators['sgbm'].predict(left, right, camera).depth, gt)
            grey = [cv2.cvtColor(view, cv2.COLOR_RGB2GRAY) for view in (left, right)]
            for number, density in enumerate(args.densities):
                seed = 1000 * (int(set_name.partition('-')[2]) + index) + number
                hints = lidar_like_hints(gt, np.random.default_rng(seed), density=density, noise=0.03)
                for mode, named in (('topic', 'alone'), ('sgbm+topic', '+ SGBM')):
                    result = estimators[mode].predict(left, right, camera, hints=hints)
                    errors.setdefault(f'LiDAR {density:.1%} {named}', Errors()).add(result.depth, gt)
                    started = time.perf_counter()
                    # The post-processing's step 6 as predict runs it with hint_completion on.
                    estimator = estimators[mode]
                    depth, *_ = complete_and_fuse(result.depth, result.scale_uncertainty, hints, camera,
                                                  hinted=result.hinted, min_depth=estimator.min_depth,
                                                  max_depth=estimator.max_depth,
                                                  max_scale_uncertainty=estimator.post.max_scale_uncertainty,
                                                  image=image)
                    completion_ms[density].append(1000 * (time.perf_counter() - started))
                    started = time.perf_counter()
                    sgbm_disparity(grey[0], grey[1], SearchWindow(0, 128, camera.width), pad=False)
                    sgbm_ms.append(1000 * (time.perf_counter() - started))
                    errors.setdefault(f'LiDAR {density:.1%} {named}, completed', Errors()).add(depth, gt)
            print(f'{set_name} frame {index} done', flush=True)
    order = [REFERENCE] + sorted((name for name in errors if name != REFERENCE),
                                 key=lambda name: ('SGBM' not in name, float(name.split()[1].rstrip('%')), name))
    sgbm = statistics.median(sgbm_ms)
    # (The first call of a process compiles or loads the compiled loops: one sample of each median.)
    times = ', '.join(f'{density:.1%} {statistics.median(ms):.1f} ms ({statistics.median(ms) / sgbm:.2f}x)'
                      for density, ms in completion_ms.items())
    report = [f'Sets {", ".join(args.sets)} ({frames} frames, 881x400, 1-80 m): dense MAE in metres per ground-truth '
              f'bin (x lower than {REFERENCE.lower()})', '', table({name: errors[name] for name in order}), '',
              f'completion + fusion per frame (median of {2 * frames} per density; x SGBM-128, timed beside it on '
              f'the same frames: {sgbm:.1f} ms, {args.threads} threads): {times}']
    text = '\n'.join(report)
    print(text)
    if args.out:
        args.out.write_text(text + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

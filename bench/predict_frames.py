"""Run a checkout's default estimator on frames saved by ``bench/heldout.py --save-frames``.

It imports only what every release has (``DepthEstimator.from_checkpoint``, ``StereoCamera``), so an
older checkout can run it on the same frames: its depth maps then score beside today's
(``bench/heldout.py --method-dir NAME:DIR``), e.g. the default before a change:

    git worktree add /tmp/before <commit>
    (cd /tmp/before && PYTHONPATH=. python /path/to/bench/predict_frames.py FRAMES OUT)
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ddl_core.geometry import StereoCamera
from ddl_core.inference import DepthEstimator


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('frames', type=Path, help='a folder of <set>_<index>.npz (bench/heldout.py --save-frames)')
    parser.add_argument('out', type=Path, help='where <set>_<index>.npy depth maps go')
    parser.add_argument('--checkpoint', type=Path, default=Path('ddl_core/weights/ddlnet_fast.pt'))
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    estimators: dict[tuple[float, float], DepthEstimator] = {}
    for path in sorted(args.frames.glob('*.npz')):
        data = np.load(path)
        camera = StereoCamera(**json.loads(str(data['camera'])))
        low, high = (float(v) for v in data['depth_range'])
        if (low, high) not in estimators:
            estimators[low, high] = DepthEstimator.from_checkpoint(args.checkpoint, num_threads=args.threads,
                                                                   min_depth=low, max_depth=high)
        depth = estimators[low, high].predict(data['left'], data['right'], camera).depth
        np.save(args.out / f'{path.stem}.npy', depth.astype(np.float32))
        print(f'{path.stem}: {np.isfinite(depth).mean():.3f} dense', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

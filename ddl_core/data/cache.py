"""On-disk cache of rendered synthetic pairs, so CPU training is not bound by rendering."""
from __future__ import annotations

import json
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.geometry import StereoCamera

__all__ = ['cache_path', 'load_cached', 'render_cache']


def cache_path(folder: Path, seed: int) -> Path:
    return folder / f'pair_{seed:07d}.npz'


def _render_one(folder: Path, seed: int, camera: StereoCamera) -> Path:
    path = cache_path(folder, seed)
    if not path.is_file():
        sample = render_random_pair(seed, camera)
        tmp = path.with_name(path.stem + '.tmp.npz')
        np.savez(tmp, left=sample.left, right=sample.right, depth=sample.depth,
                 camera=json.dumps(asdict(camera)))
        tmp.replace(path)
    return path


def render_cache(folder: str | Path, seeds: Sequence[int], *, camera: StereoCamera = DRIVINGSTEREO_HALF,
                 workers: int = 1) -> list[Path]:
    """Render (only the missing) pairs for ``seeds`` into ``folder``; returns their paths in order."""
    target = Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    if workers <= 1:
        return [_render_one(target, seed, camera) for seed in seeds]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_render_one, [target] * len(seeds), seeds, [camera] * len(seeds),
                             chunksize=4))


def load_cached(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, StereoCamera]:
    """(left, right, depth, camera) of one cached pair."""
    with np.load(path) as data:
        camera = StereoCamera(**json.loads(str(data['camera'])))
        return data['left'], data['right'], data['depth'], camera

"""On-disk cache of rendered synthetic pairs, so CPU training is not bound by rendering.

Kinds of pair (each deterministic in its seed):

* ``street``: ``random_street_scene`` with procedural textures, DrivingStereo half-size camera;
* ``street_photo``: the same streets with photo textures on half the surfaces (needs ``photo_dir``);
* ``street_hazard``: photo streets plus what stereo finds hard: random skies, a repeating photo road,
  textureless and over-exposed boards (``random_street_scene(hazards=True)``);
* ``objects``: ``random_object_scene``: its own random camera and depth range, photo textures when
  ``photo_dir`` is given. Its depth range is stored with the pair (``load_cached_range``).
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ddl_core.data.objects import random_object_scene
from ddl_core.data.photos import photo_library
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, random_street_scene, render_pair, render_random_pair
from ddl_core.geometry import StereoCamera

__all__ = ['KINDS', 'cache_path', 'load_cached', 'load_cached_range', 'render_cache']

KINDS = ('street', 'street_photo', 'street_hazard', 'objects')


def cache_path(folder: Path, seed: int, kind: str = 'street', photo_dir: str | None = None) -> Path:
    if kind == 'street':
        return folder / f'pair_{seed:07d}.npz'
    # Another photo folder gives other pairs: its name is part of the file name.
    tag = hashlib.sha1(str(photo_dir or '').encode()).hexdigest()[:8]
    return folder / f'{kind}_{tag}_{seed:07d}.npz'


def _render_one(folder: Path, seed: int, camera: StereoCamera, kind: str = 'street',
                photo_dir: str | None = None) -> Path:
    path = cache_path(folder, seed, kind, photo_dir)
    if path.is_file():
        return path
    photos = photo_library(photo_dir) if photo_dir else None
    depth_range = None
    if kind == 'street':
        sample = render_random_pair(seed, camera)
    elif kind in ('street_photo', 'street_hazard'):
        if photos is None:
            raise ValueError(f'{kind} pairs need a photo folder')
        scene = random_street_scene(seed, photo_count=len(photos), hazards=kind == 'street_hazard')
        sample = render_pair(scene, camera, noise_std=1.0, seed=seed, photos=photos)
    elif kind == 'objects':
        made = random_object_scene(seed, photo_count=len(photos) if photos else 0)
        sample = render_pair(made.scene, made.camera, noise_std=1.0, seed=seed, photos=photos)
        depth_range = made.depth_range
    else:
        raise ValueError(f'unknown kind of pair {kind!r}; choose from {", ".join(KINDS)}')
    tmp = path.with_name(path.stem + '.tmp.npz')
    arrays: dict[str, Any] = {'left': sample.left, 'right': sample.right, 'depth': sample.depth,
                              'camera': json.dumps(asdict(sample.camera))}
    if depth_range is not None:
        arrays['depth_range'] = np.array(depth_range, np.float64)
    np.savez(tmp, **arrays)
    tmp.replace(path)
    return path


def render_cache(folder: str | Path, seeds: Sequence[int], *, camera: StereoCamera = DRIVINGSTEREO_HALF,
                 workers: int = 1, kind: str = 'street', photo_dir: str | None = None) -> list[Path]:
    """Render (only the missing) pairs for ``seeds`` into ``folder``; returns their paths in order."""
    if kind not in KINDS:
        raise ValueError(f'unknown kind of pair {kind!r}; choose from {", ".join(KINDS)}')
    target = Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    count = len(seeds)
    if workers <= 1:
        return [_render_one(target, seed, camera, kind, photo_dir) for seed in seeds]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_render_one, [target] * count, seeds, [camera] * count, [kind] * count,
                             [photo_dir] * count, chunksize=4))


def load_cached(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, StereoCamera]:
    """(left, right, depth, camera) of one cached pair."""
    with np.load(path) as data:
        camera = StereoCamera(**json.loads(str(data['camera'])))
        return data['left'], data['right'], data['depth'], camera


def load_cached_range(path: str | Path) -> tuple[float, float] | None:
    """The depth range a pair was made for (``objects``), or None (use the model's)."""
    with np.load(path) as data:
        if 'depth_range' not in data.files:
            return None
        low, high = data['depth_range']
        return float(low), float(high)

"""Real photographs as surface textures for the renderer (FlyingThings3D-style domain randomisation).

Procedural noise is one narrow family of textures; features trained only on it key on it. Mapping
real photographs onto rendered surfaces (Mayer et al., CVPR 2016) exposes the network to the
statistics of real images while depth stays exact. Textures are sampled through a mip pyramid,
with the level chosen from each pixel's footprint on the surface (trilinear filtering), so a far
surface is the band-limited image a camera would integrate and both views see the same colours.

Any folder of JPEG/PNG/WebP images works; Debian's wallpaper packages are one source
(``apt-get install plasma-workspace-wallpapers`` puts photos under ``/usr/share/wallpapers``).
"""
from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.errors import DDLError

__all__ = ['IMAGE_SUFFIXES', 'PhotoLibrary', 'photo_library']

Array = npt.NDArray[Any]
IMAGE_SUFFIXES = ('.jpg', '.jpeg', '.png', '.webp')


class PhotoLibrary:
    """Mip pyramids of the photos in ``folder`` (recursively), each resized to at most ``max_side``."""

    def __init__(self, folder: str | Path, *, max_side: int = 1024, min_side: int = 64):
        self.folder = Path(folder)
        self.pyramids: list[list[Array]] = []
        for path in _distinct_images(self.folder):
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None or min(image.shape[:2]) < min_side:
                continue           # unreadable or tiny (icons, thumbnails): not a texture
            scale = max_side / max(image.shape[:2])
            if scale < 1:
                image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            level: Array = cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0
            pyramid = [level]
            while min(level.shape[:2]) >= 8:
                level = cv2.pyrDown(level)
                pyramid.append(level)
            self.pyramids.append(pyramid)
        if not self.pyramids:
            raise DDLError(f'no usable photos ({", ".join(IMAGE_SUFFIXES)}, >= {min_side} px) under {self.folder}')

    def __len__(self) -> int:
        return len(self.pyramids)

    def sample(self, index: int, a: Array, b: Array, footprint: Array, *, texel: float) -> Array:
        """(N, 3) RGB of photo ``index`` tiled over the surface, ``texel`` metres per texel.

        a, b: (N,) surface coordinates in metres; footprint: (N,) metres per pixel there.
        """
        pyramid = self.pyramids[index % len(self.pyramids)]
        u = (a / texel).astype(np.float32)
        v = (b / texel).astype(np.float32)
        level = np.clip(np.log2(np.maximum(footprint / texel, 1e-6)), 0.0, len(pyramid) - 1.0)
        low = np.floor(level).astype(np.int64)
        weight = (level - low).astype(np.float32)[:, None]
        out = np.zeros((a.shape[0], 3), np.float32)
        for number in np.unique(low):
            members = np.nonzero(low == number)[0]
            colour = self._bilinear(pyramid, int(number), u[members], v[members])
            if number + 1 < len(pyramid):
                upper = self._bilinear(pyramid, int(number) + 1, u[members], v[members])
                colour = colour * (1 - weight[members]) + upper * weight[members]
            out[members] = colour
        return out

    @staticmethod
    def _bilinear(pyramid: list[Array], level: int, u: Array, v: Array) -> Array:
        image = pyramid[level]
        factor = np.float32(0.5 ** level)
        height, width = image.shape[:2]
        # Texel centres: level-0 texel (i + 0.5) sits at level-k coordinate (i + 0.5) / 2^k - 0.5.
        count = u.shape[0]
        rows = -(-count // _MAP_WIDTH)       # remap's maps must be < 32767 on a side: fold into rows
        maps = np.zeros((2, rows * _MAP_WIDTH), np.float32)
        maps[0, :count] = np.mod((u + 0.5) * factor - 0.5, width)
        maps[1, :count] = np.mod((v + 0.5) * factor - 0.5, height)
        sampled = cv2.remap(image, maps[0].reshape(rows, _MAP_WIDTH), maps[1].reshape(rows, _MAP_WIDTH),
                            cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        return sampled.reshape(-1, 3)[:count]


_MAP_WIDTH = 1024
_RESOLUTION_NAME = re.compile(r'^(\d+)x(\d+)$')


def _distinct_images(folder: Path) -> list[Path]:
    """Image files under ``folder``; of a set named by resolution (``1920x1080.jpg``, as wallpaper
    packages ship one picture in many sizes) only the largest."""
    by_folder: dict[Path, list[Path]] = {}
    for path in sorted(folder.rglob('*')):
        if path.suffix.lower() in IMAGE_SUFFIXES and path.is_file():
            by_folder.setdefault(path.parent, []).append(path)
    chosen: list[Path] = []
    for paths in by_folder.values():
        sizes = [_RESOLUTION_NAME.match(p.stem) for p in paths]
        if len(paths) > 1 and all(sizes):
            chosen.append(max(zip(paths, sizes, strict=True), key=lambda item: int(item[1].group(1)) * int(item[1].group(2)))[0])  # type: ignore[union-attr]
        else:
            chosen.extend(paths)
    return chosen


@lru_cache(maxsize=4)
def photo_library(folder: str) -> PhotoLibrary:
    """One library per folder and process (render workers load it once)."""
    return PhotoLibrary(folder)

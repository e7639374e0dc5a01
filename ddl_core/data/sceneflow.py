"""SceneFlow: PFM disparity files, and disparity -> depth with the paper's camera (f 1050 px, B 0.27 m)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ddl_core.data.images import read_rgb
from ddl_core.errors import DDLError
from ddl_core.geometry import StereoCamera, disparity_to_depth

__all__ = ['PFMError', 'SceneFlowFrames', 'read_pfm', 'write_pfm']

#: The paper's SceneFlow camera: f = 1050 px (450 for the 15 mm Driving scenes), B = 0.27 m.
FOCAL = 1050.0
FOCAL_DRIVING_15MM = 450.0
BASELINE = 0.27


class PFMError(DDLError, ValueError):
    """A PFM file is malformed; the message names it."""


def read_pfm(path: str | Path) -> npt.NDArray[np.float32]:
    """(H, W) or (H, W, 3) float32, rows top-down (PFM stores them bottom-up)."""
    path = Path(path)
    with path.open('rb') as stream:
        kind = stream.readline().strip()
        if kind not in (b'Pf', b'PF'):
            raise PFMError(f'{path}: not a PFM file (header {kind[:8]!r})')
        match = re.fullmatch(rb'\s*(\d+)\s+(\d+)\s*', stream.readline())
        if not match:
            raise PFMError(f'{path}: malformed PFM size line')
        width, height = int(match.group(1)), int(match.group(2))
        try:
            scale = float(stream.readline().strip())
        except ValueError as error:
            raise PFMError(f'{path}: malformed PFM scale line') from error
        channels = 3 if kind == b'PF' else 1
        dtype = np.dtype('<f4' if scale < 0 else '>f4')
        data = np.frombuffer(stream.read(), dtype=dtype)
    if data.size < width * height * channels:
        raise PFMError(f'{path}: truncated ({data.size} values, need {width * height * channels})')
    image = data[:width * height * channels].reshape(height, width, channels)[::-1]
    image = image.astype(np.float32)
    return image[..., 0].copy() if channels == 1 else image.copy()


def write_pfm(path: str | Path, image: npt.ArrayLike, *, little_endian: bool = True) -> None:
    values = np.asarray(image, dtype=np.float32)
    channels = 3 if values.ndim == 3 else 1
    header = b'PF\n' if channels == 3 else b'Pf\n'
    height, width = values.shape[:2]
    dtype = '<f4' if little_endian else '>f4'
    with Path(path).open('wb') as stream:
        stream.write(header + f'{width} {height}\n'.encode() + (b'-1.0\n' if little_endian else b'1.0\n'))
        stream.write(np.ascontiguousarray(values[::-1]).astype(dtype).tobytes())


class SceneFlowFrames:
    """Pairs from explicit folders: left/right PNGs and left-view PFM disparities of the same stem."""

    def __init__(self, *, left_dir: str | Path, right_dir: str | Path, disparity_dir: str | Path,
                 focal: float = FOCAL, baseline: float = BASELINE):
        self.left_paths = sorted(Path(left_dir).glob('*.png'))
        if not self.left_paths:
            raise DDLError(f'no PNG images in {left_dir}')
        self.right_dir, self.disparity_dir = Path(right_dir), Path(disparity_dir)
        self.focal, self.baseline = focal, baseline

    def __len__(self) -> int:
        return len(self.left_paths)

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, StereoCamera]:
        left_path = self.left_paths[index]
        right_path = self.right_dir / left_path.name
        images = [read_rgb(path) for path in (left_path, right_path)]
        disparity = read_pfm(self.disparity_dir / f'{left_path.stem}.pfm')
        height, width = disparity.shape
        camera = StereoCamera(fx=self.focal, fy=self.focal, cx_left=(width - 1) / 2, cx_right=(width - 1) / 2,
                              cy=(height - 1) / 2, baseline=self.baseline, width=width, height=height)
        depth = disparity_to_depth(disparity, camera.focal_baseline).astype(np.float32)
        return images[0], images[1], depth, camera

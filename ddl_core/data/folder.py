"""A user's own rectified pairs: ``left/`` and ``right/`` images of the same names, one camera YAML,
and optionally ``depth/`` ground truth (``.npy`` float32 metres, or 16-bit PNG millimetres, 0 = none)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from ddl_core.data.images import read_rgb
from ddl_core.errors import DDLError
from ddl_core.geometry import StereoCamera

__all__ = ['FolderFrames', 'read_camera_yaml']

_IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp')


def read_camera_yaml(path: str | Path) -> StereoCamera:
    """fx, fy, cx_left, cx_right, cy, baseline (m), width, height."""
    path = Path(path)
    try:
        values = yaml.safe_load(path.read_text())
        return StereoCamera(**{key: values[key] for key in
                               ('fx', 'fy', 'cx_left', 'cx_right', 'cy', 'baseline', 'width', 'height')})
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as error:
        raise DDLError(f'{path}: not a stereo camera file ({error})') from error


class FolderFrames:
    def __init__(self, *, left_dir: str | Path, right_dir: str | Path, camera: str | Path,
                 depth_dir: str | Path | None = None):
        self.camera = read_camera_yaml(camera)
        self.left_paths = sorted(p for p in Path(left_dir).iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
        if not self.left_paths:
            raise DDLError(f'no images in {left_dir}')
        self.right_dir = Path(right_dir)
        self.depth_dir = Path(depth_dir) if depth_dir is not None else None

    def __len__(self) -> int:
        return len(self.left_paths)

    def _depth(self, stem: str) -> np.ndarray | None:
        if self.depth_dir is None:
            return None
        npy, png = self.depth_dir / f'{stem}.npy', self.depth_dir / f'{stem}.png'
        if npy.is_file():
            return np.load(npy).astype(np.float32)
        raw = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint16:
            raise DDLError(f'no readable depth for {stem} ({npy} or 16-bit {png})')
        return np.where(raw > 0, raw.astype(np.float32) / 1000.0, np.float32(np.nan))

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, StereoCamera]:
        left_path = self.left_paths[index]
        size = (self.camera.width, self.camera.height)   # the camera file's
        images = [read_rgb(path, size=size, size_from='the camera file')
                  for path in (left_path, self.right_dir / left_path.name)]
        return images[0], images[1], self._depth(left_path.stem), self.camera

"""Pictures of depth and depth error (colour maps, NaN shown black)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

__all__ = ['colorize_depth', 'colorize_error', 'write_ply', 'write_png']


def _apply(values: npt.NDArray[np.floating], valid: npt.NDArray[np.bool_], colormap: int) -> npt.NDArray[np.uint8]:
    scaled = np.clip(np.nan_to_num(values, nan=0.0), 0.0, 1.0)
    bgr = cv2.applyColorMap((scaled * 255).astype(np.uint8), colormap)
    bgr[~valid] = 0
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def colorize_depth(depth: npt.ArrayLike, *, min_depth: float, max_depth: float) -> npt.NDArray[np.uint8]:
    """RGB picture of depth, coloured by inverse depth (near warm, far cool) so near and far both show."""
    z = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(z) & (z > 0)
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (1.0 / z - 1.0 / max_depth) / (1.0 / min_depth - 1.0 / max_depth)
    return _apply(t, valid, cv2.COLORMAP_TURBO)


def colorize_error(prediction: npt.ArrayLike, ground_truth: npt.ArrayLike, *,
                   max_relative_error: float = 0.1) -> npt.NDArray[np.uint8]:
    """RGB picture of |pred - gt| / gt, saturating at ``max_relative_error`` (black: no data)."""
    pred = np.asarray(prediction, dtype=np.float64)
    gt = np.asarray(ground_truth, dtype=np.float64)
    valid = np.isfinite(pred) & np.isfinite(gt) & (gt > 0)
    with np.errstate(divide='ignore', invalid='ignore'):
        relative = np.abs(pred - gt) / gt / max_relative_error
    return _apply(relative, valid, cv2.COLORMAP_INFERNO)


def write_png(path: str | Path, rgb: npt.NDArray[np.uint8]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR) if rgb.ndim == 3 else rgb
    if not cv2.imwrite(str(path), image):
        raise OSError(f'could not write {path}')
    return path


def write_ply(path: str | Path, points: npt.ArrayLike, colours: npt.ArrayLike | None = None) -> Path:
    """Binary little-endian PLY of (N, 3) points (non-finite rows dropped), optional (N, 3) uint8 RGB."""
    xyz = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    keep = np.isfinite(xyz).all(1)
    xyz = xyz[keep]
    fields = [('x', '<f4'), ('y', '<f4'), ('z', '<f4')]
    header = ['ply', 'format binary_little_endian 1.0', f'element vertex {len(xyz)}',
              'property float x', 'property float y', 'property float z']
    if colours is not None:
        rgb = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)[keep]
        fields += [('red', 'u1'), ('green', 'u1'), ('blue', 'u1')]
        header += ['property uchar red', 'property uchar green', 'property uchar blue']
    records = np.empty(len(xyz), dtype=fields)
    records['x'], records['y'], records['z'] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if colours is not None:
        records['red'], records['green'], records['blue'] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(('\n'.join(header) + '\nend_header\n').encode() + records.tobytes())
    return path

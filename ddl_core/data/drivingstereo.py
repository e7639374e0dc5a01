"""DrivingStereo (Yang et al., CVPR 2019): layout, calibration and ground-truth maps.

Layout (per split, per sequence): ``<split>-left-image/<seq>/<seq>_<time>.jpg``, ``<split>-right-image``,
``<split>-depth-map`` and ``<split>-disparity-map`` (uint16 PNG). Archives are per sequence and
users unpack them differently, so every reader also accepts explicit folders.

Calibration: one KITTI-style text file per sequence (``key: values``), half- or full-resolution.
Trap: in the half-size files ``P_rect_103[0, 3]`` is the *full*-resolution ``fx * B``, so
``-P[0,3] / fx`` gives twice the baseline; the baseline is taken as ``|T_103|`` (~0.5446 m).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.data.images import read_rgb
from ddl_core.errors import DDLError
from ddl_core.geometry import StereoCamera

__all__ = ['DrivingStereoError', 'DrivingStereoFrames', 'DrivingStereoFrame', 'read_calibration',
           'read_depth_png', 'read_disparity_png', 'sequence_folders']


class DrivingStereoError(DDLError, ValueError):
    """A DrivingStereo file is missing, unreadable or inconsistent; the message names it."""


def read_calibration(path: str | Path) -> StereoCamera:
    """The rectified stereo camera of one sequence's calibration file (half or full size)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise DrivingStereoError(f'cannot read calibration {path}: {error}') from error
    values: dict[str, np.ndarray] = {}
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip() or ':' not in line:
            continue
        key, _, rest = line.partition(':')
        if key.strip() == 'calib_time':
            continue
        try:
            values[key.strip()] = np.array([float(v) for v in rest.split()])
        except ValueError as error:
            raise DrivingStereoError(f'{path}:{number}: {key.strip()} is not numeric') from error
    for key, size in (('P_rect_101', 12), ('P_rect_103', 12), ('T_103', 3), ('S_rect_101', 2)):
        if key not in values or values[key].size != size:
            raise DrivingStereoError(f'{path}: missing or malformed {key} (need {size} numbers)')
    p_left, p_right = values['P_rect_101'].reshape(3, 4), values['P_rect_103'].reshape(3, 4)
    width, height = (int(round(v)) for v in values['S_rect_101'])
    baseline = float(np.linalg.norm(values['T_103']))
    try:
        return StereoCamera(fx=float(p_left[0, 0]), fy=float(p_left[1, 1]), cx_left=float(p_left[0, 2]),
                            cx_right=float(p_right[0, 2]), cy=float(p_left[1, 2]), baseline=baseline,
                            width=width, height=height)
    except ValueError as error:
        raise DrivingStereoError(f'{path}: {error}') from error


def _read_uint16_png(path: Path) -> npt.NDArray[Any]:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DrivingStereoError(f'cannot read {path} (missing or corrupt PNG)')
    if image.dtype != np.uint16 or image.ndim != 2:
        raise DrivingStereoError(f'{path} is not a single-channel 16-bit PNG ({image.dtype}, shape {image.shape})')
    return image


def read_depth_png(path: str | Path) -> npt.NDArray[np.float32]:
    """Depth map: uint16 / 256 metres, 0 -> NaN (no ground truth)."""
    raw = _read_uint16_png(Path(path))
    return np.where(raw > 0, raw.astype(np.float32) / 256.0, np.float32(np.nan))


def read_disparity_png(path: str | Path, *, size: str = 'half') -> npt.NDArray[np.float32]:
    """Disparity map in px: uint16 / 256 at half size, / 128 at full size; 0 -> NaN."""
    raw = _read_uint16_png(Path(path))
    scale = 256.0 if size == 'half' else 128.0
    return np.where(raw > 0, raw.astype(np.float32) / scale, np.float32(np.nan))


def sequence_folders(root: str | Path, sequence: str, *, split: str = 'train') -> dict[str, Path]:
    """Standard folders of one sequence under ``root`` (left, right, depth, disparity)."""
    root = Path(root)
    return {kind: root / f'{split}-{folder}' / sequence for kind, folder in
            (('left', 'left-image'), ('right', 'right-image'), ('depth', 'depth-map'),
             ('disparity', 'disparity-map'))}


@dataclass(frozen=True)
class DrivingStereoFrame:
    name: str                   # file stem, <seq>_<yyyy-mm-dd-hh-mm-ss-mmm>
    left: Path
    right: Path
    depth: Path | None

    @property
    def stamp_ns(self) -> int:
        """Nanoseconds since the epoch from the file name's time, e.g. 2018-07-09-16-11-56-502."""
        import datetime
        stamp = self.name.rsplit('_', 1)[-1]
        parts = stamp.split('-')
        if len(parts) != 7 or not all(p.isdigit() for p in parts):
            raise DrivingStereoError(f'{self.left}: cannot read a time from the file name {self.name!r}')
        year, month, day, hour, minute, second, milli = (int(p) for p in parts)
        moment = datetime.datetime(year, month, day, hour, minute, second, tzinfo=datetime.UTC)
        return int(moment.timestamp()) * 1_000_000_000 + milli * 1_000_000


class DrivingStereoFrames:
    """The frames of one sequence, from explicit folders; ``read(i)`` -> (left, right, depth, camera)."""

    def __init__(self, *, left_dir: str | Path, right_dir: str | Path, calibration: str | Path,
                 depth_dir: str | Path | None = None, skip_bad: bool = False):
        self.camera = read_calibration(calibration)
        left_dir, right_dir = Path(left_dir), Path(right_dir)
        if not left_dir.is_dir():
            raise DrivingStereoError(f'left image folder {left_dir} does not exist')
        self.skipped: list[str] = []
        frames = []
        for left in sorted(left_dir.glob('*.jpg')) + sorted(left_dir.glob('*.png')):
            right = right_dir / left.name
            depth = Path(depth_dir) / f'{left.stem}.png' if depth_dir is not None else None
            problem = None
            if not right.is_file():
                problem = f'missing right image {right}'
            elif depth is not None and not depth.is_file():
                problem = f'missing depth map {depth}'
            if problem:
                if not skip_bad:
                    raise DrivingStereoError(problem)
                self.skipped.append(problem)
                continue
            frames.append(DrivingStereoFrame(name=left.stem, left=left, right=right, depth=depth))
        if not frames:
            raise DrivingStereoError(f'no stereo frames found in {left_dir}')
        self.frames = frames

    def __len__(self) -> int:
        return len(self.frames)

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, StereoCamera]:
        frame = self.frames[index]
        size = (self.camera.width, self.camera.height)   # the calibration's
        images = [read_rgb(path, size=size, size_from='the calibration', error=DrivingStereoError)
                  for path in (frame.left, frame.right)]
        depth = None
        if frame.depth is not None:
            depth = read_depth_png(frame.depth)
            if depth.shape != (self.camera.height, self.camera.width):
                raise DrivingStereoError(f'{frame.depth} is {depth.shape[1]}x{depth.shape[0]} but the '
                                         f'calibration says {self.camera.width}x{self.camera.height}')
        return images[0], images[1], depth, self.camera

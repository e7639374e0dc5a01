"""A DrivingStereo sequence in the exact layout and calibration format, generated in tmp_path."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ddl_core.data.drivingstereo import sequence_folders

SEQ = '2018-07-09-16-11-56'
FX_HALF, B = 1003.556, 0.5446076


def write_calibration(path: Path, *, width: int = 64, height: int = 32) -> Path:
    """A half-size calibration file in DrivingStereo's format, with its baseline trap."""
    fx_full = 2 * FX_HALF
    path.write_text(
        'calib_time: 09-Jan-2018 15:01:42\n'
        'S_101: 1.762000e+03 8.000000e+02\n'
        'K_101: 2.0e+03 0 8.8e+02 0 2.0e+03 4.0e+02 0 0 1\n'
        'D_101: -3.7e-01 2.0e-01 0 0 0\n'
        'R_101: 1 0 0 0 1 0 0 0 1\n'
        'T_101: 0 0 0\n'
        f'S_rect_101: {width} {height}\n'
        'R_rect_101: 1 0 0 0 1 0 0 0 1\n'
        f'P_rect_101: {FX_HALF:e} 0 4.556890e+2 0 0 {FX_HALF:e} 1.976634e+2 0 0 0 1 0\n'
        'S_103: 1.762000e+03 8.000000e+02\n'
        'T_103: -5.446076e-01 -7.500610e-04 -2.395167e-03\n'
        f'S_rect_103: {width} {height}\n'
        # The trap: Tx here is the full-resolution fx * B.
        f'P_rect_103: {FX_HALF:e} 0 4.506890e+2 {-fx_full * B:e} 0 {FX_HALF:e} 1.976634e+2 0 0 0 1 0\n')
    return path


def make_sequence(root: Path, count: int = 3, *, width: int = 64, height: int = 32) -> dict[str, Path]:
    folders = sequence_folders(root, SEQ)
    for folder in folders.values():
        folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for index in range(count):
        name = f'{SEQ}_2018-07-09-16-11-56-{100 * index + 2:03d}'
        for side in ('left', 'right'):
            cv2.imwrite(str(folders[side] / f'{name}.jpg'), rng.integers(0, 255, (height, width, 3), np.uint8))
        depth = np.zeros((height, width), np.uint16)
        depth[5, 7] = int(12.5 * 256)        # 12.5 m
        depth[6, 8] = int(80.25 * 256)
        cv2.imwrite(str(folders['depth'] / f'{name}.png'), depth)
        disparity = np.zeros((height, width), np.uint16)
        disparity[5, 7] = int(43.75 * 256)    # px at half size
        cv2.imwrite(str(folders['disparity'] / f'{name}.png'), disparity)
    return folders

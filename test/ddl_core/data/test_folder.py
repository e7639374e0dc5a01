"""A user's own folder of pairs, through the one data-source factory."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from ddl_core.data.folder import FolderFrames
from ddl_core.data.sources import missing_fields, open_frames
from ddl_core.errors import ConfigError, DDLError


def make_folder(root: Path, *, width: int = 16, height: int = 8) -> dict[str, Path]:
    paths = {name: root / name for name in ('left', 'right', 'depth')}
    for folder in paths.values():
        folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for stem in ('000', '001'):
        cv2.imwrite(str(paths['left'] / f'{stem}.png'), rng.integers(0, 255, (height, width, 3), dtype=np.uint8))
        cv2.imwrite(str(paths['right'] / f'{stem}.png'), rng.integers(0, 255, (height, width, 3), dtype=np.uint8))
    np.save(paths['depth'] / '000.npy', np.full((height, width), 4.5, np.float32))
    millimetres = np.full((height, width), 2500, np.uint16)
    millimetres[0, 0] = 0                                   # 0 = no ground truth
    cv2.imwrite(str(paths['depth'] / '001.png'), millimetres)
    camera = root / 'camera.yaml'
    camera.write_text(yaml.safe_dump({'fx': 20.0, 'fy': 20.0, 'cx_left': 8.0, 'cx_right': 7.0, 'cy': 4.0,
                                      'baseline': 0.1, 'width': width, 'height': height}))
    return {'left_dir': paths['left'], 'right_dir': paths['right'], 'depth_dir': paths['depth'], 'camera_file': camera}


def test_folder_frames_read_images_depth_and_camera(tmp_path: Path) -> None:
    fields = make_folder(tmp_path)
    frames = open_frames('folder', **fields)
    assert isinstance(frames, FolderFrames) and len(frames) == 2
    left, right, depth, camera = frames.read(0)
    expected = cv2.cvtColor(cv2.imread(str(fields['left_dir'] / '000.png')), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(left, expected)                         # RGB, not OpenCV's BGR
    assert depth is not None and np.allclose(depth, 4.5) and camera.cx_offset == 1.0
    _, _, depth, _ = frames.read(1)
    assert depth is not None and np.isnan(depth[0, 0]) and np.allclose(depth[1:], 2.5)   # 16-bit mm


def test_folder_errors_name_the_file(tmp_path: Path) -> None:
    fields = make_folder(tmp_path)
    cv2.imwrite(str(fields['right_dir'] / '001.png'), np.zeros((8, 10, 3), np.uint8))
    frames = open_frames('folder', **fields)
    with pytest.raises(DDLError, match=r'001.png is 10x8, but the camera file says 16x8'):
        frames.read(1)
    (fields['depth_dir'] / '000.npy').unlink()
    with pytest.raises(DDLError, match='no readable depth for 000'):
        frames.read(0)
    assert missing_fields('folder', {'left_dir': 'L', 'right_dir': None}) == ['right_dir', 'depth_dir', 'camera_file']
    with pytest.raises(ConfigError, match='needs right_dir, depth_dir, camera_file'):
        open_frames('folder', left_dir=fields['left_dir'])
    with pytest.raises(ConfigError, match='unknown data source'):
        open_frames('kitti')


def test_adaptation_reads_a_folder_without_ground_truth(tmp_path: Path) -> None:
    fields = make_folder(tmp_path)
    frames = open_frames('folder', ground_truth=False, left_dir=fields['left_dir'], right_dir=fields['right_dir'],
                         camera_file=fields['camera_file'])
    left, _, depth, _ = frames.read(0)
    assert depth is None and left.shape == (8, 16, 3)

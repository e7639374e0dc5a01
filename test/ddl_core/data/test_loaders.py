from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from drivingstereo_fixture import FX_HALF, SEQ, write_calibration

from ddl_core.data.drivingstereo import DrivingStereoError, DrivingStereoFrames, read_calibration, read_disparity_png
from ddl_core.data.sceneflow import PFMError, SceneFlowFrames, read_pfm, write_pfm


def test_calibration_baseline_trap_and_camera(tmp_path: Path) -> None:
    camera = read_calibration(write_calibration(tmp_path / f'{SEQ}.txt'))
    assert camera.baseline == pytest.approx(np.linalg.norm([0.5446076, 0.00075006, 0.002395167]))
    assert camera.baseline == pytest.approx(0.5446, abs=1e-3)           # not the 1.09 m of -P/fx
    assert camera.fx == pytest.approx(FX_HALF) and camera.cx_offset == pytest.approx(5.0)
    assert (camera.width, camera.height) == (64, 32)


def test_frames_depth_values_and_stamps(drivingstereo) -> None:
    folders = drivingstereo.folders
    frames = DrivingStereoFrames(left_dir=folders['left'], right_dir=folders['right'],
                                 depth_dir=folders['depth'], calibration=drivingstereo.calibration)
    assert len(frames) == 3
    left, right, depth, camera = frames.read(1)
    assert left.shape == (32, 64, 3) and depth.shape == (32, 64)
    assert depth[5, 7] == 12.5 and depth[6, 8] == 80.25 and np.isnan(depth[0, 0])
    stamps = [frame.stamp_ns for frame in frames.frames]
    assert stamps == sorted(stamps) and stamps[1] - stamps[0] == 100_000_000


def test_bad_fixtures_name_the_file_or_are_skipped(drivingstereo, tmp_path: Path) -> None:
    folders, calibration = drivingstereo.folders, drivingstereo.calibration
    missing = sorted(folders['right'].glob('*.jpg'))[0]
    missing.unlink()
    with pytest.raises(DrivingStereoError, match=missing.name):
        DrivingStereoFrames(left_dir=folders['left'], right_dir=folders['right'], calibration=calibration)
    frames = DrivingStereoFrames(left_dir=folders['left'], right_dir=folders['right'], calibration=calibration,
                                 depth_dir=folders['depth'], skip_bad=True)
    assert len(frames) == 2 and len(frames.skipped) == 1
    # Wrong size against the calibration.
    wrong = write_calibration(tmp_path / 'wrong.txt', width=70)
    frames = DrivingStereoFrames(left_dir=folders['left'], right_dir=folders['right'], calibration=wrong,
                                 skip_bad=True)
    with pytest.raises(DrivingStereoError, match='calibration says 70x32'):
        frames.read(0)
    # Corrupt depth PNG.
    frames = DrivingStereoFrames(left_dir=folders['left'], right_dir=folders['right'],
                                 depth_dir=folders['depth'], calibration=calibration, skip_bad=True)
    frames.frames[0].depth.write_bytes(b'not a png')
    with pytest.raises(DrivingStereoError, match='corrupt PNG'):
        frames.read(0)
    partial = tmp_path / 'partial.txt'
    partial.write_text('S_rect_101: 1 1\nP_rect_101: 1 0 0 0 0 1 0 0 0 0 1 0\nT_103: 1 0 0\n')
    with pytest.raises(DrivingStereoError, match='P_rect_103'):
        read_calibration(partial)


def test_disparity_png_scales(tmp_path: Path) -> None:
    raw = np.array([[0, 256 * 3, 128]], np.uint16)
    cv2.imwrite(str(tmp_path / 'd.png'), raw)
    half = read_disparity_png(tmp_path / 'd.png')
    full = read_disparity_png(tmp_path / 'd.png', size='full')
    assert np.isnan(half[0, 0]) and half[0, 1] == 3.0 and full[0, 1] == 6.0 and full[0, 2] == 1.0


@pytest.mark.parametrize('little_endian', [True, False])
@pytest.mark.parametrize('channels', [1, 3])
def test_pfm_round_trip(tmp_path: Path, little_endian: bool, channels: int) -> None:
    rng = np.random.default_rng(1)
    image = rng.normal(size=(5, 7) if channels == 1 else (5, 7, 3)).astype(np.float32)
    write_pfm(tmp_path / 'x.pfm', image, little_endian=little_endian)
    np.testing.assert_array_equal(read_pfm(tmp_path / 'x.pfm'), image)
    raw = (tmp_path / 'x.pfm').read_bytes()
    assert raw.startswith(b'Pf\n' if channels == 1 else b'PF\n')
    (tmp_path / 'bad.pfm').write_bytes(b'P6\n1 1\n255\n\0\0\0')
    with pytest.raises(PFMError, match='not a PFM'):
        read_pfm(tmp_path / 'bad.pfm')


def test_pfm_rows_are_stored_bottom_up(tmp_path: Path) -> None:
    path = tmp_path / 'rows.pfm'
    path.write_bytes(b'Pf\n2 2\n-1.0\n' + np.array([1, 2, 3, 4], '<f4').tobytes())
    np.testing.assert_array_equal(read_pfm(path), [[3, 4], [1, 2]])


def test_sceneflow_disparity_to_depth(tmp_path: Path) -> None:
    for side in ('left', 'right', 'disparity'):
        (tmp_path / side).mkdir()
    image = np.zeros((4, 6, 3), np.uint8)
    cv2.imwrite(str(tmp_path / 'left' / '0006.png'), image)
    cv2.imwrite(str(tmp_path / 'right' / '0006.png'), image)
    disparity = np.full((4, 6), 28.35, np.float32)
    disparity[0, 0] = 0.0
    write_pfm(tmp_path / 'disparity' / '0006.pfm', disparity)
    frames = SceneFlowFrames(left_dir=tmp_path / 'left', right_dir=tmp_path / 'right',
                             disparity_dir=tmp_path / 'disparity')
    _, _, depth, camera = frames.read(0)
    assert camera.focal_baseline == pytest.approx(1050 * 0.27)
    assert depth[1, 1] == pytest.approx(1050 * 0.27 / 28.35) and np.isnan(depth[0, 0])

"""Test-wide settings and shared fixtures. Keeps any DDS traffic a test may start on loopback, even
under plain pytest."""
from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import pytest

_ROOT = Path(__file__).resolve().parents[1]

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', '87')
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(_ROOT / 'config' / 'fastdds_loopback.xml')


class DrivingStereoLayout(NamedTuple):
    root: Path                  # the dataset root (tmp_path)
    folders: dict[str, Path]    # left, right, depth, disparity folders of the sequence
    calibration: Path           # its half-size calibration file


@pytest.fixture
def drivingstereo(tmp_path: Path) -> DrivingStereoLayout:
    """A three-frame DrivingStereo sequence (test/drivingstereo_fixture.py) and its calibration, in tmp_path."""
    from drivingstereo_fixture import make_sequence, write_calibration
    folders = make_sequence(tmp_path)
    return DrivingStereoLayout(tmp_path, folders, write_calibration(tmp_path / 'calib.txt'))

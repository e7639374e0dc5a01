"""ddl-adapt on a bag: writes a checkpoint that loads, with provenance; bad input is one line, exit 1."""
from __future__ import annotations

from pathlib import Path

import pytest

from ddl_core.checkpoint import load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_sequence
from ddl_ros.adapt_cli import main
from ddl_ros.bag_frames import BagFrames
from ddl_ros.bagtools import StereoFrame, read_messages, write_raw_bag, write_stereo_bag

CAMERA = DRIVINGSTEREO_HALF.resized(320, 160)


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('bags') / 'street'
    frames = (StereoFrame(stamp_ns=(index + 1) * 100_000_000, left=s.left, right=s.right, camera=CAMERA, depth=s.depth)
              for index, s in enumerate(render_sequence(4, seed=3, camera=CAMERA)))
    write_stereo_bag(path, frames)
    return path


def test_bag_frames_pair_images_and_carry_ground_truth(bag: Path) -> None:
    frames = BagFrames(bag)
    assert len(frames) == 4 and frames.has_ground_truth
    left, right, depth, camera = frames.read(1)
    assert left.shape == (160, 320, 3) and depth is not None and depth.shape == (160, 320)
    assert camera.focal_baseline == pytest.approx(CAMERA.focal_baseline)
    assert len(BagFrames(bag, every=2)) == 2


def test_adapt_writes_a_loadable_checkpoint_with_provenance(bag: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / 'adapted.pt'
    assert main(['--bag', str(bag), '--out', str(out), '--steps', '3', '--crop', '128', '256',
                 '--held-out', '1']) == 0
    printed = capsys.readouterr().out
    assert '3 steps' in printed and 'agreement with confident SGBM' in printed and 'ground truth' in printed
    _, metadata = load_checkpoint(out)
    assert metadata['source'] == str(bag) and metadata['steps'] == 3 and metadata['pairs'] == 4
    assert metadata['adaptation']['proxy_weight'] == 1.0


def test_bad_input_is_one_line_and_exit_1(bag: Path, tmp_path: Path, capsys) -> None:
    assert main(['--bag', str(tmp_path / 'missing'), '--out', str(tmp_path / 'x.pt'), '--steps', '1']) == 1
    assert capsys.readouterr().err.strip().startswith('ddl-adapt: ')
    no_info = tmp_path / 'no_info'
    write_raw_bag(no_info, (m for m in read_messages(bag) if 'camera_info' not in m.topic))
    assert main(['--bag', str(no_info), '--out', str(tmp_path / 'x.pt'), '--steps', '1']) == 1
    error = capsys.readouterr().err.strip()
    assert 'CameraInfo' in error and len(error.splitlines()) == 1
    assert main(['--bag', str(bag), '--out', str(tmp_path / 'x.pt')]) == 1     # no budget
    assert not (tmp_path / 'x.pt').exists()


def test_bag_frames_read_compressed_images(tmp_path: Path) -> None:
    sample = next(iter(render_sequence(1, seed=4, camera=CAMERA)))
    path = tmp_path / 'compressed'
    write_stereo_bag(path, [StereoFrame(stamp_ns=10, left=sample.left, right=sample.right, camera=CAMERA)],
                     compressed='png')
    assert {m.topic for m in read_messages(path)} >= {'/left/image_rect/compressed', '/right/image_rect/compressed'}
    left, right, depth, _ = BagFrames(path).read(0)
    assert depth is None
    assert (left == sample.left).all() and (right == sample.right).all()

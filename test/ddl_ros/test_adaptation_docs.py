"""Every ddl-adapt command in docs/adaptation.md and ddl-adapt --help runs as written (a tiny budget),
including a near min_depth on an 881-wide camera; adapted weights are kept only when they help."""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from ddl_core.checkpoint import load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_sequence
from ddl_ros import adapt_cli
from ddl_ros.bagtools import StereoFrame, write_stereo_bag

ROOT = Path(__file__).resolve().parents[2]
#: 881 px wide, fB 546.5 px m: min_depth 0.3 m is 1822 px of disparity, more than the image can match.
WIDE = DRIVINGSTEREO_HALF
#: The documented commands' camera (fB 273 px m: their 0.5 m is 546 px, more than this image's 440 too).
SMALL = DRIVINGSTEREO_HALF.resized(440, 200)


def write_bag(path: Path, camera, count: int = 2) -> list:  # type: ignore[no-untyped-def]
    frames = list(render_sequence(count, seed=3, camera=camera))
    write_stereo_bag(path, (StereoFrame(stamp_ns=(index + 1) * 100_000_000, left=s.left, right=s.right,
                                        camera=camera, depth=s.depth) for index, s in enumerate(frames)))
    return frames


def documented_commands(text: str) -> list[str]:
    """The ddl-adapt command lines of a text (continuation lines joined, [optional] parts dropped)."""
    joined = re.sub(r'\\\n\s*', ' ', text)
    # A command line: at a line's start (after indentation), the program then its first option.
    commands = [match.group(1) for match in re.finditer(r'^\s*((?:\.venv/bin/)?ddl-adapt --[^\n`]*)', joined, re.M)]
    return [re.sub(r'\s*\[[^\]]*\]', '', command).strip() for command in commands]


def tiny_budget(command: str) -> list[str]:
    """The command's arguments with its budget cut to a few steps and 128x256 crops."""
    argv = shlex.split(command)[1:]
    for flag in ('--minutes', '--steps'):
        if flag in argv:
            index = argv.index(flag)
            del argv[index:index + 2]
    return [*argv, '--steps', '2', '--crop', '128', '256', '--threads', '1']


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> Path:
    """A folder with what the documented commands name: my_bag, L, R, cam.yaml, config/adapt.yaml."""
    root = tmp_path_factory.mktemp('docs')
    frames = write_bag(root / 'my_bag', SMALL)
    for side in ('L', 'R'):
        (root / side).mkdir()
    for index, sample in enumerate(frames):
        cv2.imwrite(str(root / 'L' / f'{index:03d}.png'), cv2.cvtColor(sample.left, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(root / 'R' / f'{index:03d}.png'), cv2.cvtColor(sample.right, cv2.COLOR_RGB2BGR))
    camera = {key: getattr(SMALL, key) for key in ('fx', 'fy', 'cx_left', 'cx_right', 'cy', 'baseline', 'width', 'height')}
    (root / 'cam.yaml').write_text(yaml.safe_dump(camera))
    (root / 'config').mkdir()
    (root / 'config' / 'adapt.yaml').write_text((ROOT / 'config' / 'adapt.yaml').read_text())
    return root


def commands() -> list[str]:
    found = documented_commands((ROOT / 'docs' / 'adaptation.md').read_text())
    found += documented_commands(adapt_cli.__doc__ or '')
    return found


def test_the_docs_name_the_commands_tested_here() -> None:
    found = commands()
    assert len(found) >= 4
    assert any('--bag my_bag' in c and '--min-depth 0.5' in c for c in found)
    assert any('--left-dir L' in c and '--camera-file cam.yaml' in c for c in found)


@pytest.mark.parametrize('command', commands())
def test_each_documented_command_runs(command: str, workspace: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(workspace)
    assert adapt_cli.main(tiny_budget(command)) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert 'held-out proxy error' in printed and 'wrote out/adapted.pt' in printed
    adapted, metadata = load_checkpoint(workspace / 'out' / 'adapted.pt')
    assert metadata['steps'] == 2
    # "Kept only when they help", whichever happened: kept, the held-out error fell; not kept, the
    # weights written are the input's, bit for bit.
    before, after = metadata['held_out_proxy_error']
    if metadata['adapted_weights_kept'] is True:
        assert after < before
    else:
        assert metadata['adapted_weights_kept'] is False
        original, _ = load_checkpoint(metadata['adapted_from'])
        for (name, value), kept in zip(original.state_dict().items(), adapted.state_dict().values(), strict=True):
            assert torch.equal(value, kept), name


def test_a_near_min_depth_on_a_wide_camera_adapts(workspace: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(workspace)
    write_bag(workspace / 'wide_bag', WIDE)
    argv = ['--bag', 'wide_bag', '--out', 'out/near.pt', '--min-depth', '0.3', '--max-depth', '10',
            '--steps', '2', '--crop', '128', '256', '--threads', '1']
    assert adapt_cli.main(argv) == 0, capsys.readouterr().err
    _, metadata = load_checkpoint(workspace / 'out' / 'near.pt')
    assert metadata['adaptation']['min_depth'] == 0.3
    assert np.isfinite(metadata['held_out_proxy_error'][0])

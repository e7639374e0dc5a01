"""The colcon path of the README: ``colcon build`` of a workspace holding this package installs the
ament layout ``ros2 run`` and ``ros2 launch`` look in, and the installed node runs from it."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ddl_ros.launching import loopback_environment

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).with_name('colcon')

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(not COLCON.is_file(), reason='colcon is not installed beside this Python')]


def tracked_files() -> list[str]:
    listed = subprocess.run(['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True, check=False)
    if listed.returncode != 0:
        pytest.skip('not a git checkout: the workspace copy takes the tracked files')
    return [name for name in listed.stdout.decode().split('\0') if name and (ROOT / name).is_file()]


def test_colcon_build_installs_a_runnable_node(tmp_path: Path) -> None:
    source = tmp_path / 'ws' / 'src' / 'ddl_ros'
    for name in tracked_files():
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, source / name)
    workspace = tmp_path / 'ws'
    built = subprocess.run([str(COLCON), 'build', '--packages-select', 'ddl_ros'], cwd=workspace,
                           capture_output=True, text=True, timeout=300, check=False)
    assert built.returncode == 0, built.stdout[-2000:] + built.stderr[-2000:]
    prefix = workspace / 'install' / 'ddl_ros'
    share = prefix / 'share' / 'ddl_ros'
    executable = prefix / 'lib' / 'ddl_ros' / 'stereo_depth_node'          # where `ros2 run` looks
    for path in (executable, prefix / 'lib' / 'ddl_ros' / 'stereo_depth_lifecycle_node', share / 'package.xml',
                 share / 'config' / 'stereo_depth.yaml', share / 'launch' / 'stereo_depth.launch.py',
                 prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'ddl_ros'):
        assert path.is_file(), f'{path.relative_to(workspace)} is not installed'
    packages = next((prefix / 'lib').glob('python3*/site-packages'))
    assert sorted(p.name for p in (packages / 'ddl_core' / 'weights').glob('*.pt')) == [
        'ddlnet_fast.pt', 'ddlnet_fast_unguided.pt']

    # As `source install/setup.bash` would: the installed packages first on the path, run from elsewhere.
    env = dict(os.environ, **loopback_environment(int(os.environ.get('ROS_DOMAIN_ID', '87'))),
               PYTHONPATH=os.pathsep.join([str(packages), os.environ.get('PYTHONPATH', '')]), PYTHONUNBUFFERED='1')
    where = subprocess.run([sys.executable, '-c', 'import ddl_ros; print(ddl_ros.__file__)'], env=env,
                           cwd=tmp_path, capture_output=True, text=True, check=True)
    assert Path(where.stdout.strip()).is_relative_to(packages)
    node = subprocess.Popen([sys.executable, str(executable), '--ros-args', '--params-file',
                             str(share / 'config' / 'stereo_depth.yaml')], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    # A reader thread: a node that hangs silently must not block the test past its deadline.
    reader = threading.Thread(target=lambda: lines.extend(iter(node.stdout.readline, '')), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not any('ready:' in line for line in lines) and node.poll() is None:
            time.sleep(0.2)
        assert any('ready: ddlnet_fast.pt' in line for line in lines), ''.join(lines)
    finally:
        node.send_signal(signal.SIGINT)
        code = node.wait(timeout=30)
    assert code == 0

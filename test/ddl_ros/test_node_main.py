"""The node's process entry: signals recorded from the first line, ignored once the node has stopped."""
from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from ddl_ros import node_main, stereo_depth_node


@pytest.fixture()
def restored_handlers() -> Iterator[None]:
    saved = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    yield
    for signum, handler in saved.items():
        signal.signal(signum, handler)


def test_signals_are_ignored_after_the_node_stops(monkeypatch: pytest.MonkeyPatch, restored_handlers: None) -> None:
    seen = {}

    def fake_main(argv: list[str], *, lifecycle: bool, stop) -> int:  # type: ignore[no-untyped-def]
        seen['handler'] = signal.getsignal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)          # recorded, not a KeyboardInterrupt
        seen['stopped'] = stop.is_set()
        return 0

    monkeypatch.setattr(stereo_depth_node, 'main', fake_main)
    assert node_main.main() == 0
    assert callable(seen['handler']) and seen['stopped']
    # Python's finalisation restores the default action of Python handlers; an ignored signal stays
    # ignored, so a second Ctrl-C while the process exits cannot kill it.
    assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN


@pytest.mark.parametrize('name', ['stereo_depth_node', 'stereo_depth_lifecycle_node'])
def test_help_prints_the_usage_and_exits_without_starting_a_node(name: str) -> None:
    """Issue 43: ``ros2 run ddl_ros stereo_depth_node --help`` started the node and ran until killed."""
    import subprocess
    import sys
    from pathlib import Path

    executable = Path(sys.executable).parent / name           # the console script pip installs
    for flag in ('--help', '-h'):
        done = subprocess.run([str(executable), flag], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert done.stdout.startswith(f'usage: {name} ') and 'left/image_rect' in done.stdout
        assert 'stereo_depth.yaml' in done.stdout and 'docs/node.md' in done.stdout
        assert ('stereo_depth_lifecycle_node configure' in done.stdout) == (name == 'stereo_depth_lifecycle_node')
    # After --ros-args the arguments are ROS's: '-h' there is not ours (nothing to check without a
    # node; the rule itself).
    assert node_main._wants_help(['x', '--help', '--ros-args']) and not node_main._wants_help(['x', '--ros-args', '-h'])


def test_the_lifecycle_executable_answers_to_its_documented_name_and_exits_after_shutdown(tmp_path, capsys) -> None:
    """Issue 40: README's ``ddl-ros lifecycle set stereo_depth_lifecycle_node configure`` found no
    such node (it registered as stereo_depth_node), and after ``shutdown`` the process ran on. Issue
    43: it logged nothing at its transitions. The documented commands, as documented."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_ros.launching import loopback_environment
    from ddl_ros.ros_cli import main as ddl_ros

    environment = {**os.environ, **loopback_environment(int(os.environ.get('ROS_DOMAIN_ID', '87')))}
    log = tmp_path / 'node.log'
    with open(log, 'w') as out:
        process = subprocess.Popen([str(Path(sys.executable).parent / 'stereo_depth_lifecycle_node'), '--ros-args',
                                    '-p', f'checkpoint:={DEFAULT_CHECKPOINT}', '-p', 'num_threads:=1'],
                                   stdout=out, stderr=subprocess.STDOUT, env=environment)
    try:
        for transition, state in (('configure', 'inactive'), ('activate', 'active'), ('deactivate', 'inactive'),
                                  ('shutdown', 'finalized')):
            assert ddl_ros(['--timeout', '60', 'lifecycle', 'set', 'stereo_depth_lifecycle_node', transition]) == 0, \
                (transition, log.read_text())
            assert capsys.readouterr().out.strip() == f'{transition}: now {state}'
        assert process.wait(timeout=30) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    text = log.read_text()
    for line in ('unconfigured: configure loads the model', 'configured (inactive)', 'ready:', 'deactivated (inactive)',
                 'shut down (finalized) from inactive'):
        assert line in text, (line, text)
    assert 'Traceback' not in text


"""Starting the node as a process on the loopback graph, and the replay/record pipeline around it.

The demo, the benchmarks and the graph tests start ``stereo_depth_node`` the same way, through
``node_command``; ``loopback_environment`` keeps their DDS traffic on this machine.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from rclpy.context import Context

from ddl_ros.bagtools import BagMessage
from ddl_ros.errors import DDLRosError

__all__ = ['RECORDED_TOPICS', 'config_file', 'loopback_environment', 'node_command', 'reliable_inputs',
           'run_pipeline']

_ROOT = Path(__file__).resolve().parents[1]
RECORDED_TOPICS = ('/depth/image', '/depth/camera_info', '/points', '/diagnostics')


def loopback_environment(domain_id: int = 87) -> dict[str, str]:
    """Environment that keeps DDS on this machine (LOCALHOST discovery, own domain, loopback profile)."""
    profile = _ROOT / 'config' / 'fastdds_loopback.xml'
    if not profile.is_file():
        from ament_index_python.packages import get_package_share_directory
        profile = Path(get_package_share_directory('ddl_ros')) / 'config' / 'fastdds_loopback.xml'
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': str(domain_id),
            'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile), 'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}


def config_file() -> Path:
    """The shipped parameter file (the source tree's, else the installed share folder's)."""
    local = _ROOT / 'config' / 'stereo_depth.yaml'
    if local.is_file():
        return local
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('ddl_ros')) / 'config' / 'stereo_depth.yaml'


def _accounted(messages: list[BagMessage]) -> int:
    """Stereo sets the node reports as published or dropped (superseded / bad input), from its
    newest /diagnostics message so far."""
    from ddl_ros.bagtools import decode
    latest = next((m for m in reversed(messages) if m.topic == '/diagnostics'), None)
    if latest is None:
        return 0
    values = {kv.key: kv.value for kv in decode(latest).status[0].values}
    return sum(int(v) for k, v in values.items()
               if k == 'published' or k == 'dropped_superseded' or k.startswith('dropped_error_'))


def node_command(parameters: Sequence[str] = (), *, params_file: Path | None = None,
                 extra: Sequence[str] = ()) -> list[str]:
    """argv that runs the node from this Python: the shipped parameter file (or ``params_file``),
    then ``parameters`` (``name:=value`` each) and ``extra`` ROS arguments."""
    command = [sys.executable, '-m', 'ddl_ros.node_main', '--ros-args',
               '--params-file', str(params_file or config_file())]
    for parameter in parameters:
        command += ['-p', parameter]
    return command + list(extra)


def reliable_inputs(namespace: str = '', *, depth: int = 100) -> list[str]:
    """``-p`` arguments overriding the node's input subscriptions (images, infos, odometry) to
    reliable, ``depth`` deep."""
    arguments = []
    for topic in ('left/image_rect', 'right/image_rect', 'left/camera_info', 'right/camera_info', 'odom'):
        name = f'{namespace}/{topic}'
        arguments += ['-p', f'qos_overrides.{name}.subscription.reliability:=reliable',
                      '-p', f'qos_overrides.{name}.subscription.depth:={depth}']
    return arguments


def run_pipeline(bag: Path, recorded: Path, *, checkpoint: Path, rate: float, node_log: Path,
                 extra_parameters: tuple[str, ...] = (), settle: float = 30.0) -> dict[str, int]:
    """Node process + replay + record. Returns counts (published input frames, recorded depth)."""
    from ddl_ros.bagtools import read_messages
    from ddl_ros.graph import Recorder, replay
    frames = sum(1 for m in read_messages(bag, topics=['/left/image_rect']))
    # A bag has nothing to lose: reliable inputs, so every replayed set reaches the node (best
    # effort may drop a large image under load, and the node cannot count what never arrived; a
    # deep queue rides out a stalled callback thread). Newest-wins processing still prevents any backlog.
    command = node_command([f'checkpoint:={checkpoint}', *extra_parameters], extra=reliable_inputs())
    node_log.parent.mkdir(parents=True, exist_ok=True)
    with node_log.open('w') as log:
        node = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ, PYTHONUNBUFFERED='1'))
    context = Context()
    rclpy.init(context=context)
    recorder = None
    try:
        types = {'/depth/image': 'sensor_msgs/msg/Image', '/depth/camera_info': 'sensor_msgs/msg/CameraInfo',
                 '/points': 'sensor_msgs/msg/PointCloud2', '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
        recorder = Recorder(RECORDED_TOPICS, context=context, types=types)
        deadline = time.monotonic() + 60
        while recorder.node.count_subscribers('/left/image_rect') == 0:
            if node.poll() is not None or time.monotonic() > deadline:
                raise DDLRosError(f'stereo_depth_node did not start; see {node_log}')
            recorder.spin(duration=0.2)
        # Matched (not just discovered) with the node's outputs before the first frame: a reliable
        # publisher drops what it sends before it has matched a subscriber.
        while not all(recorder.matched(topic) for topic in ('/depth/image', '/diagnostics')):
            if node.poll() is not None or time.monotonic() > deadline:
                raise DDLRosError(f'stereo_depth_node outputs never matched the recorder; see {node_log}')
            recorder.spin(duration=0.2)
        recorder.spin(duration=0.5)
        done = threading.Event()
        published: list[int] = []
        def play() -> None:
            published.append(replay(bag, rate=rate, context=context))
            done.set()

        thread = threading.Thread(target=play)
        thread.start()
        recorder.spin(stop=done)
        thread.join()
        # Wait until the node has accounted for every frame (published or counted as dropped), by
        # its own diagnostics, or until `settle` seconds pass.
        settle_end = time.monotonic() + settle
        while time.monotonic() < settle_end and _accounted(recorder.messages) < frames:
            recorder.spin(duration=0.5)
        recorder.spin(duration=1.2)
        recorder.save(recorded)
        return {'frames': frames, 'messages_published': published[0] if published else 0,
                'depth_recorded': sum(1 for m in recorder.messages if m.topic == '/depth/image')}
    finally:
        if recorder is not None:
            recorder.close()
        rclpy.try_shutdown(context=context)
        if node.poll() is None:
            node.send_signal(signal.SIGINT)
            try:
                node.wait(timeout=10)
            except subprocess.TimeoutExpired:
                node.kill()



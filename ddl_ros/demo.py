"""The main job, end to end on the live (loopback) graph:

render a synthetic sequence bag (reused when present) -> start stereo_depth_node with the shipped
checkpoint and config/stereo_depth.yaml -> replay the bag into it while recording its outputs ->
evaluate the recorded depth against the bag's ground truth -> print the PMAE table and the paths.

    python -m ddl_ros.demo --out out/demo
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.context import Context

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.errors import DDLError
from ddl_ros.bagtools import BagMessage
from ddl_ros.errors import DDLRosError

__all__ = ['loopback_environment', 'main', 'run_pipeline']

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


def _config_file() -> Path:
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


def reliable_inputs(namespace: str = '', *, depth: int = 100) -> list[str]:
    """``-p`` arguments overriding the node's four input subscriptions to reliable, ``depth`` deep."""
    arguments = []
    for topic in ('left/image_rect', 'right/image_rect', 'left/camera_info', 'right/camera_info'):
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
    command = [sys.executable, '-m', 'ddl_ros.stereo_depth_node', '--ros-args', '--params-file', str(_config_file()),
               '-p', f'checkpoint:={checkpoint}',
               # A bag has nothing to lose: reliable inputs, so every replayed set reaches the node
               # (best effort may drop a large image under load, and the node cannot count what
               # never arrived; a deep queue rides out a stalled callback thread). Newest-wins
               # processing still prevents any backlog.
               *reliable_inputs(), *[a for p in extra_parameters for a in ('-p', p)]]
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ddl-demo-bag', description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path('out/demo'))
    parser.add_argument('--frames', type=int, default=12)
    parser.add_argument('--width', type=int, default=881)
    parser.add_argument('--height', type=int, default=400)
    parser.add_argument('--rate', type=float, default=0.05,
                        help='replay speed factor (the bag is 10 Hz; 0.05 = one frame every 2 s, which the '
                             'fast preset keeps up with on 2 cores)')
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument('--bag', type=Path, default=None,
                        help='an existing bag with /depth_gt (e.g. from ddl-bag convert-drivingstereo) '
                             'instead of the synthetic one')
    args = parser.parse_args(argv)
    for key, value in loopback_environment(int(os.environ.get('ROS_DOMAIN_ID', '87'))).items():
        os.environ.setdefault(key, value)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        from ddl_ros.bag_cli import main as bag_main
        from ddl_ros.bag_eval import evaluate_bags
        if not args.checkpoint.is_file():
            raise DDLError(f'checkpoint {args.checkpoint} not found')
        bag = args.bag or args.out / f'synthetic_{args.frames}f_{args.width}x{args.height}'
        if args.bag is not None and not (bag / 'metadata.yaml').is_file():
            raise DDLError(f'{bag} is not a rosbag2 folder')
        if not (bag / 'metadata.yaml').is_file():
            if bag.exists():
                raise DDLError(f'{bag} exists but is not a bag; remove it')
            code = bag_main(['synth', '--frames', str(args.frames), '--out', str(bag),
                             '--width', str(args.width), '--height', str(args.height)])
            if code:
                return code
        else:
            print(f'reusing {bag}')
        stamp = time.strftime('%Y%m%d-%H%M%S')
        recorded = args.out / f'recorded_{stamp}'
        print(f'running stereo_depth_node on {bag} (replay x{args.rate:g}) ...', flush=True)
        run_pipeline(bag, recorded, checkpoint=args.checkpoint, rate=args.rate,
                              node_log=args.out / 'node.log')
        result = evaluate_bags(recorded, bag, args.out / 'eval')
        reasons = ', '.join(f'{k} {v}' for k, v in sorted(result.node_dropped.items()) if v)
        print(f'frames: {result.frames} replayed, {result.received} got a depth image, {result.missing} '
              f'dropped' + (f' (node: {reasons})' if reasons else ''))
        print(result.table)
        print(f'recorded outputs: {recorded}; node log: {args.out / "node.log"}')
        for path in result.paths:
            print(f'wrote {path}')
        return 0
    except (DDLError, DDLRosError, OSError, ValueError) as error:
        print(f'ddl-demo-bag: {error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    raise SystemExit(main())

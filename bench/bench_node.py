"""The node under a steady camera stream: output rate, end-to-end latency over time, drops, peak RSS.

    python -m bench.bench_node [--seconds 120] [--rate 10] [--width 881 --height 400] [--odometry]

Publishes rendered pairs (restamped with the current time) at --rate Hz to a stereo_depth_node
process with the shipped checkpoint, for --seconds, on loopback; measures left-stamp -> depth-received
latency per 30 s window (bounded = no backlog), rates, the node's drop counters and its peak RSS.
With --odometry each pair's ground-truth camera motion goes out on odom too (nav_msgs/Odometry,
base_link with the camera at the node's default temporal.camera_pose): for temporal.mode odometry.
The rendered drive restarts every --frames pairs, its poses with it (images and odometry agree).
"""
from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.memory import rss_mib, rss_trend
from ddl_ros.launching import loopback_environment, node_command

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Stream:
    """What one run of the node under a steady stream gave."""

    sent: int
    received: list[tuple[float, float]]        # (receive wall time, latency s)
    diagnostics: list[Any]                     # diagnostic_msgs/DiagnosticArray, as received
    rss: list[tuple[float, float]]             # (seconds since the first pair, node RSS MiB)
    peak_kib: int
    first_sent: float                          # wall time of the first pair sent
    end: float                                 # wall time the stream stopped


def stream(*, seconds: float, rate: float, width: int, height: int, frames: int, checkpoint: Path | None = None,
           parameters: Sequence[str] = (), window: float = 30.0, odometry: bool = False,
           prefix: Sequence[str] = (), log: Path | None = None) -> Stream | None:
    """Start the node (argv after ``prefix``, e.g. ``nice -n 10``), wait until it subscribes, publish
    rendered pairs at ``rate`` Hz for ``seconds``, stop it (its output to ``log``, if given). None when
    the node did not start."""
    os.environ.update(loopback_environment(int(os.environ.get('ROS_DOMAIN_ID', '89'))))

    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import Header

    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_drive
    from ddl_ros.bagtools import odometry_message
    from ddl_ros.conversions import array_to_image, camera_info_from_camera
    from ddl_ros.odometry import OPTICAL_IN_BASE, pose_matrix

    camera = DRIVINGSTEREO_HALF.resized(width, height)
    drive = list(render_drive(frames, seed=77, camera=camera))
    samples = [frame.sample for frame in drive]
    optical_in_base = pose_matrix(OPTICAL_IN_BASE[:3], OPTICAL_IN_BASE[3:])
    base_poses = [optical_in_base @ frame.pose @ np.linalg.inv(optical_in_base) for frame in drive]
    command = [*prefix, *node_command([f'checkpoint:={checkpoint or DEFAULT_CHECKPOINT}', *parameters])]
    output = subprocess.DEVNULL if log is None else log.open('w')
    node_process = subprocess.Popen(command, stdout=output, stderr=subprocess.STDOUT)
    rclpy.init()
    driver = rclpy.create_node('ddl_bench_driver')
    pubs = {name: driver.create_publisher(kind, name, qos_profile_sensor_data) for name, kind in
            (('left/image_rect', Image), ('right/image_rect', Image), ('left/camera_info', CameraInfo),
             ('right/camera_info', CameraInfo))}
    odometry_pub = driver.create_publisher(Odometry, 'odom', 10) if odometry else None
    received: list[tuple[float, float]] = []     # (receive time, latency s)
    diagnostics: list[DiagnosticArray] = []

    def on_depth(msg: Image) -> None:
        now = time.time()
        received.append((now, now - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)))

    driver.create_subscription(Image, 'depth/image', on_depth, 10)
    driver.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    try:
        deadline = time.monotonic() + 60
        while not all(p.get_subscription_count() for p in pubs.values()):
            if time.monotonic() > deadline or node_process.poll() is not None:
                return None
            rclpy.spin_once(driver, timeout_sec=0.1)
        right_info = camera_info_from_camera(camera, Header())
        right_info.p = [float(v) for v in camera.projection_right().reshape(-1)]
        period = 1.0 / rate
        first_sent = time.time()
        start = time.monotonic()
        sent = 0
        next_send = start
        rss: list[tuple[float, float]] = []       # (seconds since start, node RSS MiB)
        next_rss = start
        while time.monotonic() - start < seconds:
            now = time.monotonic()
            if now >= next_rss:
                rss.append((now - start, rss_mib(node_process.pid)))
                next_rss += min(window, 10.0)
            if now >= next_send:
                sample = samples[sent % len(samples)]
                header = Header(frame_id='left_camera_optical_frame')
                header.stamp = driver.get_clock().now().to_msg()
                left_info = camera_info_from_camera(camera, header)
                right_info.header = header
                pubs['left/image_rect'].publish(array_to_image(sample.left, 'rgb8', header))
                pubs['right/image_rect'].publish(array_to_image(sample.right, 'rgb8', header))
                pubs['left/camera_info'].publish(left_info)
                pubs['right/camera_info'].publish(right_info)
                if odometry_pub is not None:
                    stamp = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
                    odometry_pub.publish(odometry_message(base_poses[sent % len(samples)], stamp))
                sent += 1
                next_send += period
            rclpy.spin_once(driver, timeout_sec=max(0.0, min(0.01, next_send - time.monotonic())))
        end = time.time()
        settle = time.monotonic() + 3
        while time.monotonic() < settle:
            rclpy.spin_once(driver, timeout_sec=0.1)
        peak_kib = 0
        for line in Path(f'/proc/{node_process.pid}/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                peak_kib = int(line.split()[1])
    finally:
        node_process.send_signal(signal.SIGINT)
        try:
            node_process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            node_process.kill()
        driver.destroy_node()
        rclpy.try_shutdown()
        if log is not None:
            output.close()
    return Stream(sent=sent, received=received, diagnostics=diagnostics, rss=rss, peak_kib=peak_kib,
                  first_sent=first_sent, end=end)


def last_diagnostics(run: Stream) -> dict[str, str]:
    """The node's last /diagnostics values (key -> value), empty when none arrived."""
    return {kv.key: kv.value for kv in run.diagnostics[-1].status[0].values} if run.diagnostics else {}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=120.0)
    parser.add_argument('--rate', type=float, default=10.0)
    parser.add_argument('--width', type=int, default=881)
    parser.add_argument('--height', type=int, default=400)
    parser.add_argument('--frames', type=int, default=10, help='distinct rendered frames, cycled')
    parser.add_argument('--checkpoint', type=Path, default=None, help='default: the shipped one')
    parser.add_argument('--param', action='append', default=[], help='extra node parameter NAME:=VALUE')
    parser.add_argument('--window', type=float, default=30.0, help='seconds per row of the table')
    parser.add_argument('--odometry', action='store_true', help="also publish each pair's motion on odom")
    args = parser.parse_args()
    run = stream(seconds=args.seconds, rate=args.rate, width=args.width, height=args.height, frames=args.frames,
                 checkpoint=args.checkpoint, parameters=args.param, window=args.window, odometry=args.odometry)
    if run is None:
        print('node did not start', file=sys.stderr)
        return 1
    sent, received, rss, end = run.sent, run.received, run.rss, run.end
    begin = end - args.seconds
    print(f'{args.width}x{args.height}, {args.rate:g} Hz in for {args.seconds:g} s: sent {sent} pairs, '
          f'received {len(received)} depth images ({len(received) / args.seconds:.2f} Hz out)')
    w = args.window
    print('| window | depth out | latency p50 ms | p95 ms | max ms | node RSS MiB |')
    print('|---|---|---|---|---|---|')
    for window in range(int(args.seconds // w) or 1):
        low, high = begin + w * window, begin + w * (window + 1)
        lat = sorted(latency for t, latency in received if low <= t < high)
        memory = [m for t, m in rss if w * window <= t < w * (window + 1)]
        if lat:
            print(f'| {w * window:g}-{w * (window + 1):g} s | {len(lat)} | {statistics.median(lat) * 1000:.0f} | '
                  f'{lat[int(0.95 * (len(lat) - 1))] * 1000:.0f} | {lat[-1] * 1000:.0f} | '
                  f'{max(memory) if memory else float("nan"):.0f} |')
    # After the first window (warm-up: allocator, first frames).
    print('node ' + rss_trend(rss, warm_up=min(w, args.seconds / 3)))
    values = last_diagnostics(run)
    if values:
        print('node diagnostics: ' + ', '.join(f'{k} {v}' for k, v in values.items()))
        # Per set: every set the synchroniser completed was published, superseded or failed.
        sets_in, published = int(values.get('sets_in', 0)), int(values.get('published', 0))
        superseded = int(values.get('dropped_superseded', 0))
        failed = sum(int(v) for k, v in values.items() if k.startswith('dropped_error_'))
        print(f'accounting: {sent} sets sent, {sets_in} completed in the node = {published} published + '
              f'{superseded} superseded + {failed} failed + {sets_in - published - superseded - failed} unaccounted; '
              f'{sent - sets_in} never completed (messages lost in transport or still queued)')
    print(f'node peak RSS: {run.peak_kib / 1024:.0f} MiB')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

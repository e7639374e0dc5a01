"""``ddl-bag record``'s memory over a recording: it writes as it goes, so its RSS stays flat.

Publishes 881x400 rgb8 images (about 1 MiB each) at 10 Hz for ``--seconds`` into a ``ddl-bag
record`` process, on the loopback graph, and prints the recorder's RSS range and slope, and what
the bag holds.

    python -m bench.record_memory --seconds 60
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from std_msgs.msg import Header

from bench.memory import rss_mib, rss_trend
from ddl_ros.bagtools import read_messages
from ddl_ros.conversions import array_to_image
from ddl_ros.launching import loopback_environment


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rate', type=float, default=10.0)
    parser.add_argument('--width', type=int, default=881)
    parser.add_argument('--height', type=int, default=400)
    args = parser.parse_args()
    os.environ.update(loopback_environment(int(os.environ.get('ROS_DOMAIN_ID', '91'))))
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / 'rec'
        recorder = subprocess.Popen([sys.executable, '-m', 'ddl_ros.bag_cli', 'record', str(out),
                                     '--topics', '/left/image_rect'], stdout=subprocess.PIPE, text=True)
        rclpy.init()
        node = rclpy.create_node('record_memory_bench')
        publisher = node.create_publisher(type(array_to_image(np.zeros((2, 2, 3), np.uint8), 'rgb8', Header())),
                                          '/left/image_rect', 10)
        try:
            deadline = time.monotonic() + 60
            while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
            if publisher.get_subscription_count() == 0:
                raise SystemExit('record_memory: the recorder never subscribed')
            rng = np.random.default_rng(0)
            image = rng.integers(0, 256, (args.height, args.width, 3), dtype=np.uint8)
            start = next_send = next_sample = time.monotonic()
            sent, samples = 0, []
            while (now := time.monotonic()) < start + args.seconds:
                if now >= next_sample:
                    samples.append((now - start, rss_mib(recorder.pid)))
                    next_sample += 5.0
                if now >= next_send:
                    header = Header(frame_id='left_camera_optical_frame')
                    header.stamp = node.get_clock().now().to_msg()
                    publisher.publish(array_to_image(image, 'rgb8', header))
                    sent += 1
                    next_send += 1.0 / args.rate
                time.sleep(0.002)
            samples.append((time.monotonic() - start, rss_mib(recorder.pid)))
            time.sleep(0.5)
            recorder.send_signal(signal.SIGTERM)
            stdout, _ = recorder.communicate(timeout=60)
        finally:
            if recorder.poll() is None:
                recorder.kill()
            node.destroy_node()
            rclpy.try_shutdown()
        written = sum(1 for _ in read_messages(out))
        size = sum(f.stat().st_size for f in out.iterdir()) / 2 ** 20
    print(f'{args.width}x{args.height} rgb8 at {args.rate:g} Hz for {args.seconds:g} s: sent {sent}, '
          f'the bag holds {written} ({size:.0f} MiB); recorder said: {stdout.strip().splitlines()[0]}')
    print('recorder ' + rss_trend(samples, warm_up=10.0))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

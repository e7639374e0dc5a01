"""Process entry of ``stereo_depth_node`` / ``stereo_depth_lifecycle_node``: signals first, imports after.

Loading torch and rclpy takes seconds; a Ctrl-C in that time would otherwise end in a
KeyboardInterrupt traceback from inside an import. These handlers only record the signal; the
node's main loop (``ddl_ros.stereo_depth_node.main``) sees it and shuts down cleanly.

    python -m ddl_ros.node_main --ros-args --params-file config/stereo_depth.yaml
"""
from __future__ import annotations

import signal
import sys
import threading

__all__ = ['USAGE', 'main', 'main_lifecycle']

USAGE = """usage: {name} [-h] [--ros-args --params-file FILE.yaml -p NAME:=VALUE -r FROM:=TO ...]

Metric depth from a rectified stereo camera (DDL-Net, guided by SGBM; CPU).{lifecycle}

Subscribes (sensor-data QoS): left/image_rect, right/image_rect, left/camera_info,
right/camera_info; with guidance sgbm+topic or topic: hints/points or hints/depth; with
temporal.mode odometry: odom.
Publishes: depth/image (32FC1 metres, NaN = none), depth/camera_info, points (PointCloud2),
uncertainty (32FC1 metres), disparity (stereo_msgs/DisparityImage), /diagnostics.

Parameters: every one, with its default, in the shipped YAML (config/stereo_depth.yaml; after
colcon build: install/ddl_ros/share/ddl_ros/config/stereo_depth.yaml) and docs/node.md:
  {name} --ros-args --params-file stereo_depth.yaml -p max_depth:=40.0 \\
      -r left/image_rect:=/cam/left/image_rect -r right/image_rect:=/cam/right/image_rect \\
      -r left/camera_info:=/cam/left/camera_info -r right/camera_info:=/cam/right/camera_info
"""
_LIFECYCLE = ('\n\nThe managed variant: it starts unconfigured, as stereo_depth_lifecycle_node;\n'
              'configure, activate, deactivate, cleanup and shutdown it with ros2 lifecycle set (pip-only:\n'
              'ddl-ros lifecycle set stereo_depth_lifecycle_node configure). After shutdown it exits 0.')


def _wants_help(argv: list[str]) -> bool:
    """-h / --help among the arguments before --ros-args (after it, the arguments are ROS's)."""
    mine = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    return any(argument in ('-h', '--help') for argument in mine)


def _run(lifecycle: bool) -> int:
    if _wants_help(sys.argv):
        name = 'stereo_depth_lifecycle_node' if lifecycle else 'stereo_depth_node'
        print(USAGE.format(name=name, lifecycle=_LIFECYCLE if lifecycle else ''), end='')
        return 0
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    try:
        from ddl_ros import stereo_depth_node  # the heavy imports, now interruptible cleanly
        if stop.is_set():
            return 0
        return stereo_depth_node.main(sys.argv, lifecycle=lifecycle, stop=stop)
    finally:
        # Stopped: ignore further signals. Python's finalisation restores the default action of a
        # signal with a Python handler, so a second Ctrl-C arriving then (30 ms after the first,
        # as a terminal under ros2 launch sends them) would kill the exiting process (-2).
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_IGN)


def main() -> int:
    return _run(lifecycle=False)


def main_lifecycle() -> int:
    return _run(lifecycle=True)


if __name__ == '__main__':
    raise SystemExit(main())

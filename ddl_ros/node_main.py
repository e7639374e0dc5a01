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

__all__ = ['main', 'main_lifecycle']


def _run(lifecycle: bool) -> int:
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

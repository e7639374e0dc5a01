"""The node's thread count under load (issue 39): measured, re-measured when frame time jumps, said."""
from __future__ import annotations

import time
from pathlib import Path

import pytest
import torch
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.context import Context
from rclpy.parameter import Parameter

from ddl_core.checkpoint import save_checkpoint
from ddl_core.config import preset
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.model import DDLNet
from ddl_core.threads import ThreadChooser
from ddl_ros.bagtools import StereoFrame, _stereo_messages
from ddl_ros.stereo_depth_node import StereoDepthNode


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp('ckpt') / 'tiny.pt', DDLNet(preset('fast').replace(num_planes=8)))


def test_a_core_taken_drops_the_threads_and_the_status_says_so(context: Context, checkpoint: Path) -> None:
    camera = DRIVINGSTEREO_HALF.resized(110, 50)
    sample = render_random_pair(4, camera)
    # num_threads 0 (the default): measured.
    threads_before = torch.get_num_threads()
    node = StereoDepthNode(context=context, parameter_overrides=[
        Parameter('checkpoint', value=str(checkpoint)), Parameter('memory_format', value='contiguous')])
    assert node.estimator.threads.fixed is None
    node.estimator.threads = ThreadChooser(None, candidates=(2, 1))
    # The load, played by the frames themselves: each frame's time as its thread count would see
    # it (idle: two threads faster; a core taken at a higher priority: two threads collapse).
    extra = {'idle': {2: 0.0, 1: 0.05}, 'loaded': {2: 0.4, 1: 0.0}}
    condition = ['idle']
    real_predict = node.estimator._predict

    ran_with: list[int] = []          # torch's count in the worker's predict (it is per thread)

    def predict(*args, **kwargs):  # type: ignore[no-untyped-def]
        result = real_predict(*args, **kwargs)
        ran_with.append(torch.get_num_threads())
        time.sleep(extra[condition[0]][ran_with[-1]])
        return result
    node.estimator._predict = predict  # type: ignore[method-assign]
    diagnostics: list = []
    node.diagnostics_pub.publish = diagnostics.append  # type: ignore[method-assign]
    infos: list[str] = []
    warnings: list[str] = []
    node.get_logger().info = lambda text, **_: infos.append(text)  # type: ignore[method-assign]
    node.get_logger().warning = lambda text, **_: warnings.append(text)  # type: ignore[method-assign]
    slots = {'/left/image_rect': 'left', '/right/image_rect': 'right', '/left/camera_info': 'left_info',
             '/right/camera_info': 'right_info'}
    stamp = [1_000_000_000]

    def send_and_wait() -> None:
        stamp[0] += 100_000_000
        done = node.stats.published + 1
        for topic, message in _stereo_messages(StereoFrame(stamp_ns=stamp[0], left=sample.left, right=sample.right,
                                                           camera=camera)):
            node._receiver(slots[topic])(message)
        deadline = time.monotonic() + 30.0
        while node.stats.published < done and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.stats.published == done

    def status() -> tuple[int, str, dict[str, str]]:
        node._publish_diagnostics()
        report = diagnostics[-1].status[0]
        return report.level, report.message, {kv.key: kv.value for kv in report.values}

    try:
        for _ in range(6):
            send_and_wait()
        level, message, values = status()
        assert values['threads'] == 'auto: 2' and values['frame_time_jumps'] == '0'
        assert level == DiagnosticStatus.OK
        assert any(line.startswith('threads: 2 of 2 cores') and 'measured because: start' in line for line in infos)
        condition[0] = 'loaded'
        for _ in range(5):              # three slow frames, then one thread (after its trial)
            send_and_wait()
        level, message, values = status()
        assert values['threads'] == 'auto: 1' and values['frame_time_jumps'] == '1'
        assert level == DiagnosticStatus.WARN and message.startswith('frame time rose ')
        assert 'another process on the cores?' in message and message.endswith('threads now auto: 1')
        assert len(warnings) == 1 and 'measuring the thread count again' in warnings[0]
        assert any(line.startswith('threads: 1 of 2 cores') for line in infos)
        assert ran_with[-1] == 1
    finally:
        node.shutdown()
        node.destroy_node()
        torch.set_num_threads(threads_before)

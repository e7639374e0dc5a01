"""The node as users run it: a separate process with the YAML file, fed over a (loopback) graph."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from graph_driver import (
    CAMERA,
    OUTPUTS,
    P_LEFT,
    P_RIGHT,
    ROOT,
    SAMPLE,
    Driver,
    camera_info,
    good_set,
    header,
    send_until_answered,
)

from ddl_ros.conversions import array_to_image
from ddl_ros.launching import node_command

#: These start processes or a ROS graph: ``pytest -m "not integration"`` skips them.
pytestmark = pytest.mark.integration


@pytest.fixture(scope='module')
def node_process(node_checkpoint: Path, tmp_path_factory):
    log = tmp_path_factory.mktemp('node') / 'node.log'
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    command = node_command([f'checkpoint:={node_checkpoint}', 'num_threads:=1'])
    with log.open('w') as sink:
        process = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
        try:
            yield process, log
        finally:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()


@pytest.fixture(scope='module')
def driver(node_process, graph_driver: Driver) -> Driver:
    process, log = node_process
    # Discovery: the node subscribes to all four inputs and publishes all outputs.
    ready = graph_driver.wait_for(lambda: all(p.get_subscription_count() for p in graph_driver.pubs.values())
                                  and graph_driver.node.count_publishers('depth/image') > 0, timeout=60)
    assert ready, f'node did not come up; its log:\n{log.read_text()}'
    return graph_driver


def test_outputs_have_the_right_encoding_size_header_and_geometry(driver: Driver) -> None:
    stamp = send_until_answered(driver, 1_000_000_000_000)
    assert driver.wait_for(lambda: all(stamp in driver.received[name] for name in OUTPUTS), timeout=20)
    depth_msg = driver.received['depth/image'][stamp]
    assert depth_msg.encoding == '32FC1' and (depth_msg.width, depth_msg.height) == (440, 200)
    assert depth_msg.header.frame_id == 'left_camera_optical_frame'
    depth = np.frombuffer(bytes(depth_msg.data), np.float32).reshape(200, 440)
    finite = np.isfinite(depth)
    # The shipped weights with the node's defaults on this pair (seed 7): 0.886 of the pixels
    # published (the library's DepthEstimator.from_checkpoint gives the same).
    assert finite.mean() > 0.8
    # Within the range; SGBM's matches just beyond an end are published at that end.
    assert depth[finite].min() >= 1.0 and depth[finite].max() <= 80.0
    info = driver.received['depth/camera_info'][stamp]
    assert (info.width, info.height) == (440, 200)
    assert info.p[0] == pytest.approx(CAMERA.fx) and info.p[3] == 0.0
    uncertainty = driver.received['uncertainty'][stamp]
    assert uncertainty.encoding == '32FC1' and (uncertainty.width, uncertainty.height) == (440, 200)
    cloud = driver.received['points'][stamp]
    assert (cloud.height, cloud.width) == (200, 440) and cloud.is_dense is False
    names = [f.name for f in cloud.fields]
    assert names == ['x', 'y', 'z', 'rgb']
    points = np.frombuffer(bytes(cloud.data), np.float32).reshape(200, 440, 4)
    np.testing.assert_array_equal(np.isfinite(points[..., 2]), finite)
    np.testing.assert_allclose(points[..., 2][finite], depth[finite])
    cols = np.broadcast_to(np.arange(440), (200, 440))
    np.testing.assert_allclose(points[..., 0][finite], ((cols - CAMERA.cx_left) * depth / CAMERA.fx)[finite],
                               rtol=1e-5, atol=1e-5)
    # The shipped weights: the published depth is close to the truth (measured: median relative
    # error 1.2 %, mean 1.75 m; an untrained network's is tens of per cent).
    truth = SAMPLE.depth
    valid = finite & np.isfinite(truth) & (truth < 80)
    assert np.median(np.abs(depth[valid] - truth[valid]) / truth[valid]) < 0.03
    assert np.mean(np.abs(depth[valid] - truth[valid])) < 2.5


def bad_sets():
    """(description, factory of a bad set for a stamp)."""
    def mismatched(stamp):
        left, right, li, ri = good_set(stamp)
        small = array_to_image(np.ascontiguousarray(SAMPLE.right[:100, :220]), 'rgb8', header(stamp))
        return left, small, li, ri

    def encoding(stamp):
        left, right, li, ri = good_set(stamp)
        left.encoding = 'yuv422'
        return left, right, li, ri

    def baseline(stamp):
        left, right, li, ri = good_set(stamp)
        return left, right, li, camera_info(header(stamp), P_LEFT)          # Tx = 0

    def negative_baseline(stamp):
        left, right, li, ri = good_set(stamp)
        flipped = list(P_RIGHT)
        flipped[3] = -flipped[3]
        return left, right, li, camera_info(header(stamp), flipped)

    def truncated(stamp):
        left, right, li, ri = good_set(stamp)
        left.data = bytes(left.data)[: len(left.data) // 2]
        return left, right, li, ri

    def info_size(stamp):
        left, right, li, ri = good_set(stamp)
        return left, right, camera_info(header(stamp), P_LEFT, width=881, height=400), \
            camera_info(header(stamp), P_RIGHT, width=881, height=400)

    return [('mismatched sizes', mismatched, 'differ'), ('unsupported encoding', encoding, 'unsupported image encoding'),
            ('zero baseline', baseline, 'baseline'), ('negative baseline', negative_baseline, 'baseline'),
            ('truncated data', truncated, 'truncated'), ('CameraInfo size', info_size, 'CameraInfo says')]


def test_bad_input_is_skipped_with_a_clear_log_and_the_next_good_pair_works(driver: Driver, node_process) -> None:
    process, log = node_process
    stamp = 2_000_000_000_000
    for _description, make, words in bad_sets():
        # Best effort into a one-set mailbox: sent until the node has said why it skipped it (an
        # event, not a pause: issue 42, twice 0.3 s apart was lost on a loaded machine).
        before = log.read_text().count(words)
        for _ in range(40):
            driver.publish(*make(stamp))
            if driver.wait_for(lambda words=words, before=before: log.read_text().count(words) > before, timeout=1.0):
                break
            stamp += 10_000
        stamp += 10_000
    # Missing CameraInfo, and images with wildly different stamps: never synchronised.
    left, right, _, _ = good_set(stamp)
    driver.pubs['left/image_rect'].publish(left)
    driver.pubs['right/image_rect'].publish(right)
    far_left, _, li, ri = good_set(stamp + 10_000)
    _, far_right, _, _ = good_set(stamp + 5 * 10**9)
    driver.publish(far_left, far_right, li, ri)
    driver.wait_for(lambda: False, timeout=3.0)
    good = send_until_answered(driver, stamp + 10 * 10**9)
    assert process.poll() is None, 'node died'
    answered = set(driver.received['depth/image'])
    assert not any(2_000_000_000_000 <= s < good for s in answered), 'a bad set produced output'
    text = log.read_text()
    for description, _, words in bad_sets():
        assert words in text, f'no clear log line for {description}:\n{text}'
    assert good in answered
    # Diagnostics count what was skipped and why.
    count = len(driver.diagnostics)
    assert driver.wait_for(lambda: len(driver.diagnostics) > count, timeout=5)
    values = {kv.key: kv.value for kv in driver.diagnostics[-1].status[0].values}
    assert int(values['published']) >= 2
    assert int(values.get('dropped_error_ConversionError', 0)) >= 1      # encoding, truncated
    assert int(values.get('dropped_error_CalibrationError', 0)) >= 1     # baselines, CameraInfo size
    assert int(values.get('dropped_unmatched', 0)) >= 1                  # never-synchronised images
    # The default memory format is measured on the first 6 sets, then one stays (ddl_core.memory_format).
    assert values['memory_format'] in ('channels_last', 'contiguous', 'auto (measuring)')
    assert driver.diagnostics[-1].status[0].level == b'\x01'              # WARN after bad input

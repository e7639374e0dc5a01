"""A LiDAR's points on hints/points, through the node: completed along surfaces and fused (issue 28)."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_ros.bagtools import StereoFrame, _stereo_messages
from ddl_ros.conversions import depth_image_to_array, depth_to_pointcloud, stamp_msg
from ddl_ros.stereo_depth_node import StereoDepthNode
from ddl_ros.sync import StereoSet

CAMERA = DRIVINGSTEREO_HALF.resized(220, 100)
STAMP = 5_000_000_000


def test_points_on_hints_points_are_completed_between_scan_lines(context: Context) -> None:
    sample = render_random_pair(11, CAMERA)
    truth = np.where(np.isfinite(sample.depth) & (sample.depth < 80.0), sample.depth, np.nan).astype(np.float32)
    rows, columns = np.mgrid[0:CAMERA.height, 0:CAMERA.width]
    lines = (rows % 4 == 1) & (columns % 5 == 2)            # a LiDAR's scan lines: 5 % of the pixels
    # A real PointCloud2 in the left camera's optical frame, as a LiDAR driver after its TF would publish.
    cloud = depth_to_pointcloud(np.where(lines, truth, np.nan).astype(np.float32), CAMERA,
                                Header(stamp=stamp_msg(STAMP), frame_id='left_camera_optical_frame'))
    messages = dict(_stereo_messages(StereoFrame(stamp_ns=STAMP, left=sample.left, right=sample.right,
                                                 camera=CAMERA)))
    stereo_set = StereoSet(stamp=STAMP, left=messages['/left/image_rect'], right=messages['/right/image_rect'],
                           left_info=messages['/left/camera_info'], right_info=messages['/right/camera_info'])
    node = StereoDepthNode(context=context, parameter_overrides=[
        Parameter('checkpoint', value=str(DEFAULT_CHECKPOINT)), Parameter('guidance', value='sgbm+topic'),
        Parameter('num_threads', value=1)])
    published: list[np.ndarray] = []
    diagnostics: list = []
    node.depth_pub.publish = lambda msg: published.append(depth_image_to_array(msg))          # type: ignore[method-assign]
    node.diagnostics_pub.publish = diagnostics.append                                    # type: ignore[method-assign]
    try:
        def depth_with(completion: bool) -> np.ndarray:
            assert node.set_parameters([Parameter('hint_completion', value=completion)])[0].successful
            node._hints['points'].add(STAMP, cloud)
            node._process(stereo_set)
            return published[-1]

        completed = depth_with(True)
        share, outliers = node.last_hint_completed, node.last_hint_outliers
        plain = depth_with(False)
        assert node.last_hint_completed == 0.0
        between = np.isfinite(truth) & ~lines & (rows >= 1) & (rows <= 97)
        assert share > 0.5 and outliers == 0
        # Between the lines the surfaces are the LiDAR's (a few mm here), but for their edges.
        error_completed, error_plain = (np.abs(depth - truth)[between] for depth in (completed, plain))
        assert np.nanmedian(error_completed) < 0.1 * np.nanmedian(error_plain)         # 0.005 against 0.44 m
        assert np.nanmean(error_completed) < 0.6 * np.nanmean(error_plain)             # 1.46 against 2.74 m
        assert np.isfinite(completed[between]).mean() >= np.isfinite(plain[between]).mean()
        node._publish_diagnostics()
        values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
        assert values['hint_density'] != '0.000' and values['hints_stale'] == '0'
        assert 'hint_completed_share' in values and 'hint_outliers' in values
        # A cloud 0.2 s older than the set is stale: not used, and the diagnostics count it.
        node._hints['points'] = type(node._hints['points'])(tolerance_ns=node._hints['points'].tolerance_ns)
        node._hints['points'].add(STAMP - 200_000_000, cloud)
        assert node.set_parameters([Parameter('hint_completion', value=True)])[0].successful
        node._process(stereo_set)
        assert node.hints_stale == 1 and node.last_hint_completed == 0.0
        node._publish_diagnostics()
        assert {kv.key: kv.value for kv in diagnostics[-1].status[0].values}['hints_stale'] == '1'
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_cloud_a_little_after_its_images_is_waited_for_and_moved_to_their_stamp(context: Context) -> None:
    """Issue 40: a cloud published just after its images was stale ('the nearest is 0.100 s off'),
    and one from a moving car is where the car was at the end of the sweep, not at the images."""
    import threading

    from nav_msgs.msg import Odometry

    sample = render_random_pair(12, CAMERA)
    truth = np.where(np.isfinite(sample.depth) & (sample.depth < 60.0), sample.depth, np.nan).astype(np.float32)
    rows, columns = np.mgrid[0:CAMERA.height, 0:CAMERA.width]
    lines = (rows % 4 == 1) & (columns % 5 == 2)
    late = 50_000_000                          # the sweep ends 50 ms after the images
    speed = 10.0                               # m/s forward: 0.5 m in those 50 ms
    # What the LiDAR saw at its stamp: the camera 0.5 m further on, every point 0.5 m nearer.
    seen = depth_to_pointcloud(np.where(lines, truth - speed * late * 1e-9, np.nan).astype(np.float32), CAMERA,
                               Header(stamp=stamp_msg(STAMP + late), frame_id='left_camera_optical_frame'))
    previous = depth_to_pointcloud(np.where(lines, truth + 0.5, np.nan).astype(np.float32), CAMERA,
                                   Header(stamp=stamp_msg(STAMP - 80_000_000),
                                          frame_id='left_camera_optical_frame'))
    node = StereoDepthNode(context=context, parameter_overrides=[
        Parameter('checkpoint', value=str(DEFAULT_CHECKPOINT)), Parameter('guidance', value='sgbm+topic'),
        Parameter('num_threads', value=1)])
    try:
        frame = 'left_camera_optical_frame'
        node._hints['points'].add(STAMP - 80_000_000, previous)       # the last sweep's
        later = threading.Timer(0.03, lambda: node._hints['points'].add(STAMP + late, seen))
        later.start()
        hints = node._topic_hints(STAMP, frame, CAMERA)         # waits for the cloud (hint_wait_sec 0.1)
        later.join()
        assert hints is not None and node.hints_late == 1 and node.hints_stale == 0
        hinted = np.isfinite(hints.depth) & np.isfinite(truth)
        # Without odometry the points stay where the LiDAR saw them: 0.5 m nearer than at the images.
        assert np.median(truth[hinted] - hints.depth[hinted]) == pytest.approx(0.5, abs=0.02) and node.hints_moved == 0
        # With odometry (base_link x forward, the camera at temporal.camera_pose), moved to the images' stamp.
        for stamp in range(STAMP - 100_000_000, STAMP + 200_000_000, 20_000_000):
            msg = Odometry()
            msg.header.stamp = stamp_msg(stamp)
            msg.child_frame_id = 'base_link'
            msg.pose.pose.position.x = speed * (stamp - STAMP) * 1e-9
            msg.pose.pose.orientation.w = 1.0
            node._odometry_received(msg)
        hints = node._topic_hints(STAMP, frame, CAMERA)
        assert hints is not None and node.hints_moved == 1
        hinted = np.isfinite(hints.depth) & np.isfinite(truth)
        assert np.median(np.abs(truth[hinted] - hints.depth[hinted])) < 0.02
        # Nothing comes within hint_wait_sec: stale, counted, the topic named.
        warnings: list[str] = []
        node._warn_throttled = lambda text, *, key: warnings.append(text)    # type: ignore[method-assign]
        assert node._topic_hints(STAMP + 400_000_000, frame, CAMERA) is None
        assert node.hints_stale == 1 and '/hints/points' in warnings[0]
        assert node.set_parameters([Parameter('hint_wait_sec', value=0.0)])[0].successful
        node._hints['points'] = type(node._hints['points'])(tolerance_ns=node._hints['points'].tolerance_ns)
        node._hints['points'].add(STAMP - 80_000_000, previous)
        later = threading.Timer(0.03, lambda: node._hints['points'].add(STAMP + late, seen))
        later.start()
        assert node._topic_hints(STAMP, frame, CAMERA) is None and node.hints_stale == 2    # not waited for
        later.join()
    finally:
        node.shutdown()
        node.destroy_node()

"""Depth over time through the node (issue 29): odometry in, fused depth out, single-frame when the motion is unknown."""
from __future__ import annotations

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.parameter import Parameter

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, StereoSample, render_sequence
from ddl_core.temporal import Motion, TemporalFusion
from ddl_ros.bagtools import StereoFrame, _stereo_messages
from ddl_ros.conversions import depth_image_to_array, stamp_msg
from ddl_ros.stereo_depth_node import StereoDepthNode
from ddl_ros.sync import StereoSet

CAMERA = DRIVINGSTEREO_HALF.resized(220, 100)
PERIOD = 100_000_000        # 10 Hz
START = 7_000_000_000


def _set(sample: StereoSample, stamp: int) -> StereoSet:
    messages = dict(_stereo_messages(StereoFrame(stamp_ns=stamp, left=sample.left, right=sample.right, camera=CAMERA)))
    return StereoSet(stamp=stamp, left=messages['/left/image_rect'], right=messages['/right/image_rect'],
                     left_info=messages['/left/camera_info'], right_info=messages['/right/camera_info'])


def _odometry(stamp: int, forward: float) -> Odometry:
    msg = Odometry()
    msg.header.stamp = stamp_msg(stamp)
    msg.header.frame_id, msg.child_frame_id = 'odom', 'base_link'
    msg.pose.pose.position.x = forward
    msg.pose.pose.orientation.w = 1.0
    return msg


def _node(context: Context, mode: str) -> tuple[StereoDepthNode, list[np.ndarray], list[np.ndarray], list[str]]:
    node = StereoDepthNode(context=context, parameter_overrides=[
        Parameter('checkpoint', value=str(DEFAULT_CHECKPOINT)), Parameter('num_threads', value=1),
        Parameter('memory_format', value='contiguous'), Parameter('temporal.mode', value=mode)])
    depths: list[np.ndarray] = []
    sigmas: list[np.ndarray] = []
    warnings: list[str] = []
    node.depth_pub.publish = lambda msg: depths.append(depth_image_to_array(msg))          # type: ignore[method-assign]
    node.uncertainty_pub.get_subscription_count = lambda: 1                                # type: ignore[method-assign]
    node.uncertainty_pub.publish = lambda msg: sigmas.append(depth_image_to_array(msg))    # type: ignore[method-assign]
    node._warn_throttled = lambda text, *, key: warnings.append(text)                      # type: ignore[method-assign]
    return node, depths, sigmas, warnings


def test_odometry_moves_the_history_and_a_missing_or_late_one_falls_back_to_single_frame(context: Context) -> None:
    speed = 10.0
    samples = list(render_sequence(5, seed=9_200_000, camera=CAMERA, speed=speed, frame_rate=10.0))
    node, depths, sigmas, warnings = _node(context, 'odometry')
    try:
        assert node.set_parameters([Parameter('temporal.odom_max_age_sec', value=0.05)])[0].successful
        # 50 Hz, 10 ms off the sets' stamps (each set's pose interpolated), up to the third set.
        for stamp in range(START - PERIOD // 10, START + 2 * PERIOD + PERIOD // 5, PERIOD // 5):
            node._odometry_received(_odometry(stamp, speed * (stamp - START) * 1e-9))
        for index in range(3):
            node._process(_set(samples[index], START + index * PERIOD))
        assert not warnings and node.temporal.restarts == 0
        assert node.temporal.fused_share > 0.3
        single = node.estimator.predict(samples[2].left, samples[2].right, CAMERA)
        both = np.isfinite(depths[2]) & np.isfinite(single.depth)
        fused = both & (sigmas[2] < single.scale_uncertainty * 0.99)       # history lowered the uncertainty there
        assert fused.mean() > 0.3
        truth = samples[2].depth
        # History makes the depth better where it was fused in, and no worse over every pixel both
        # publish (the pixels above are chosen by their sigma, which alone proves little).
        assert np.nanmean(np.abs(depths[2] - truth)[fused]) < np.nanmean(np.abs(single.depth - truth)[fused])
        known = both & np.isfinite(truth)
        assert np.mean(np.abs(depths[2] - truth)[known]) <= np.mean(np.abs(single.depth - truth)[known])
        # Moved by the odometry's motion: 1 m forward a set (the library's fusion with that motion
        # gives the same depth; the opposite motion does not).
        def fused_with(step: float) -> np.ndarray:
            fusion = TemporalFusion(max_frames=10)
            for index in range(3):
                result = node.estimator.predict(samples[index].left, samples[index].right, CAMERA)
                motion = Motion(translation=np.array([0.0, 0.0, step])) if index else None
                out = fusion.update(result.depth, result.scale_uncertainty, CAMERA, motion)
            return out.depth

        def differ(a: np.ndarray, b: np.ndarray) -> float:
            return float((~np.isclose(a, b, rtol=1e-4, equal_nan=True)).mean())

        assert differ(depths[2], fused_with(-1.0)) < 0.002 and differ(depths[2], fused_with(1.0)) > 0.05
        # A jump (odometry reset 50 m back while the car went on): single-frame, said, counted; not a smear.
        node._odometry_received(_odometry(START + 3 * PERIOD, -50.0))
        node._process(_set(samples[3], START + 3 * PERIOD))
        assert node.temporal.restarts == 1 and node.temporal.fused_share == 0.0
        assert len(warnings) == 1 and 'single-frame' in warnings[0] and 'faster than temporal.max_speed' in warnings[0]
        alone = node.estimator.predict(samples[3].left, samples[3].right, CAMERA).depth
        np.testing.assert_allclose(depths[3], alone, rtol=1e-5)       # (the memory format alternates: float noise)
        # The fifth set has no odometry near it (the last is 0.1 s old, beyond 0.05): single-frame again.
        node._process(_set(samples[4], START + 4 * PERIOD))
        assert node.temporal.restarts == 2 and node.temporal.fused_share == 0.0
        assert 'odom_max_age_sec' in warnings[-1]
        np.testing.assert_allclose(depths[4], node.estimator.predict(samples[4].left, samples[4].right, CAMERA).depth,
                                   rtol=1e-5)
        node._publish_diagnostics()
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_static_camera_averages_and_the_mode_changes_at_run_time(context: Context) -> None:
    samples = list(render_sequence(3, seed=9_200_001, camera=CAMERA, speed=0.0, frame_rate=10.0))   # noise differs
    node, depths, sigmas, warnings = _node(context, 'none')
    diagnostics: list = []
    node.diagnostics_pub.publish = diagnostics.append                                    # type: ignore[method-assign]
    try:
        node._process(_set(samples[0], START))
        node._process(_set(samples[1], START + PERIOD))
        assert node.temporal.fused_share == 0.0           # none: each set alone
        assert node.set_parameters([Parameter('temporal.mode', value='static')])[0].successful
        for index in range(3):
            node._process(_set(samples[index], START + (2 + index) * PERIOD))
        assert node.temporal.fused_share > 0.5 and not warnings
        # Three sets of a still camera: sigma about 1/sqrt(3) of one set's where all three agree.
        single = node.estimator.predict(samples[2].left, samples[2].right, CAMERA).scale_uncertainty
        with np.errstate(invalid='ignore'):
            ratio = np.nanmedian(sigmas[-1] / single)
        assert 0.45 < ratio < 0.75
        node._publish_diagnostics()
        values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
        assert values['temporal_mode'] == 'static' and float(values['temporal_fused_share']) > 0.5
        # A pause (deactivate, activate) ends the history; switching off clears the fused share.
        node._deactivate()
        node._activate()
        node._process(_set(samples[0], START + 5 * PERIOD))
        assert node.temporal.fused_share == 0.0
        node._process(_set(samples[1], START + 6 * PERIOD))
        assert node.temporal.fused_share > 0.5
        assert node.set_parameters([Parameter('temporal.mode', value='none')])[0].successful
        node._process(_set(samples[2], START + 7 * PERIOD))
        assert node.temporal.fused_share == 0.0
        assert not node.set_parameters([Parameter('temporal.mode', value='sometimes')])[0].successful
        assert not node.set_parameters([Parameter('temporal.camera_pose', value=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
                                        ])[0].successful
    finally:
        node.shutdown()
        node.destroy_node()


class _FakeTf:
    """A stand-in for tf2_ros (not in the pip wheels): a Buffer that knows one transform."""

    class TransformException(Exception):
        pass

    def __init__(self, known: dict[tuple[str, str], tuple[tuple[float, ...], tuple[float, ...]]]):
        fake = self

        class Buffer:
            def lookup_transform(self, target: str, source: str, _time: object) -> object:
                if (target, source) not in known:
                    raise fake.TransformException(f'"{target}" -> "{source}" not found')
                (x, y, z), (qx, qy, qz, qw) = known[(target, source)]
                from geometry_msgs.msg import TransformStamped
                found = TransformStamped()
                found.transform.translation.x, found.transform.translation.y, found.transform.translation.z = x, y, z
                rotation = found.transform.rotation
                rotation.x, rotation.y, rotation.z, rotation.w = qx, qy, qz, qw
                return found

        class TransformListener:
            unregistered = 0

            def __init__(self, buffer: object, node: object) -> None:
                pass

            def unregister(self) -> None:
                TransformListener.unregistered += 1

        self.Buffer, self.TransformListener = Buffer, TransformListener


def test_with_tf2_ros_the_camera_mount_comes_from_tf_and_the_parameter_stands_in(context: Context, monkeypatch) -> None:
    import sys

    # The camera 1.5 m up and 2 m forward of base_link, looking backwards (a rear camera).
    rear = ((2.0, 0.0, 1.5), (0.5, 0.5, -0.5, -0.5))
    monkeypatch.setitem(sys.modules, 'tf2_ros', _FakeTf({('base_link', 'left_camera_optical_frame'): rear}))
    samples = list(render_sequence(2, seed=9_200_002, camera=CAMERA, speed=10.0, frame_rate=10.0))
    node, depths, sigmas, warnings = _node(context, 'none')
    assert node.temporal.tf_buffer is None                      # no TF subscriptions while nothing wants them
    assert node.set_parameters([Parameter('temporal.mode', value='odometry')])[0].successful
    assert node.temporal.tf_buffer is not None
    diagnostics: list = []
    node.diagnostics_pub.publish = diagnostics.append                                    # type: ignore[method-assign]
    try:
        for index in range(2):
            node._odometry_received(_odometry(START + index * PERIOD, 1.0 * index))
        node._process(_set(samples[0], START))
        node._process(_set(samples[1], START + PERIOD))
        source = node.temporal.state.source
        from ddl_ros.odometry import pose_matrix
        np.testing.assert_allclose(source.camera_in_base, pose_matrix(*rear), atol=1e-12)
        # Base 1 m forward: the rear camera moves 1 m along its own -z, so the scene recedes by 1 m
        # (x_new = x_old + (0, 0, 1)). The node's depth is the library's fusion under that motion,
        # worked out here from the mount, not from the node's own maths; not under the opposite one.
        def fused_with(step: float) -> np.ndarray:
            fusion = TemporalFusion(max_frames=10)
            out = None
            for index in range(2):
                result = node.estimator.predict(samples[index].left, samples[index].right, CAMERA)
                motion = Motion(translation=np.array([0.0, 0.0, step])) if index else None
                out = fusion.update(result.depth, result.scale_uncertainty, CAMERA, motion)
            assert out is not None
            return out.depth

        def differ(a: np.ndarray, b: np.ndarray) -> float:
            return float((~np.isclose(a, b, rtol=1e-4, equal_nan=True)).mean())
        assert differ(depths[1], fused_with(1.0)) < 0.002 and differ(depths[1], fused_with(-1.0)) > 0.05
        assert node.temporal.camera_pose_source == 'tf' and not warnings
        node._publish_diagnostics()
        assert {kv.key: kv.value for kv in diagnostics[-1].status[0].values}['temporal_camera_pose'] == 'tf'
        # A frame TF does not know: the parameter's pose, with a warning, and the history restarts.
        left = _set(samples[1], START + 2 * PERIOD)
        left.left.header.frame_id = 'other_optical_frame'
        node._odometry_received(_odometry(START + 2 * PERIOD, 2.0))
        node._process(left)
        assert node.temporal.camera_pose_source == 'parameter' and 'no transform base_link <- other_optical_frame' in warnings[0]
        assert node.temporal.fused_share == 0.0
    finally:
        node.shutdown()
        node.destroy_node()
    assert sys.modules['tf2_ros'].TransformListener.unregistered == 1


def test_depth_from_motion_in_the_node_is_the_librarys(context: Context) -> None:
    """temporal.motion_stereo: the node's depth is DepthOverTime's for the same sets and motions, and
    the diagnostics say what depth from motion did (share improved, baseline, history, pose check)."""
    from ddl_core.data.synthetic import CrossingVehicle, render_drive
    from ddl_core.depth_over_time import DepthOverTime
    from ddl_core.motion_stereo import MotionStereo, MotionStereoConfig

    speed = 10.0
    frames = list(render_drive(6, seed=9_500_010, camera=CAMERA, speed=speed, crossing=CrossingVehicle(),
                               clear_path=True))
    node, depths, sigmas, warnings = _node(context, 'odometry')
    diagnostics: list = []
    node.diagnostics_pub.publish = diagnostics.append                                    # type: ignore[method-assign]
    try:
        assert node.set_parameters([Parameter('temporal.motion_stereo', value=True)])[0].successful
        for index, frame in enumerate(frames):
            stamp = START + index * PERIOD
            node._odometry_received(_odometry(stamp, speed * index * 0.1))
            node._process(_set(frame.sample, stamp))
        assert not warnings and node.temporal.restarts == 0
        node._publish_diagnostics()
        values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
        assert float(values['temporal_motion_share']) > 0.0 and float(values['temporal_motion_baseline_m']) > 0.5
        assert values['temporal_motion_frames'] == '6' and float(values['temporal_motion_memory_mib']) > 0.0
        assert values['temporal_pose_refused'] == '0'
        # The library's entry point, fed the same single-frame results and the motions the odometry gives.
        over_time = DepthOverTime(motion_stereo=MotionStereo(MotionStereoConfig(max_frames=10)))
        previous = None
        for frame in frames:
            result = node.estimator.predict(frame.sample.left, frame.sample.right, CAMERA)
            motion = None if previous is None else Motion.between(previous, frame.pose)
            previous = frame.pose
            timed = over_time.after(result, frame.sample.left, motion)
        assert timed.motion is not None and timed.motion.improved.any()
        same = np.isclose(depths[-1], timed.depth, rtol=1e-4, equal_nan=True)
        assert same.mean() > 0.998
        # Without depth from motion the node gives the filter's depth alone: different where motion fused.
        assert not np.allclose(depths[-1][timed.motion.improved], timed.result.depth[timed.motion.improved])
    finally:
        node.shutdown()
        node.destroy_node()

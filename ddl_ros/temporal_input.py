"""Depth over time's inputs for the node: odometry, the camera's mount (TF or a parameter), the history.

The node keeps one ``TemporalInput``. It holds the odometry buffer for the node's life, builds the
motion source and ``ddl_core.depth_over_time.DepthOverTime`` from the ``temporal.*`` parameters
(a new history each time one changes, and on activate), listens to TF only while a mode wants the
mount from it, and turns each set's single-frame result into its depth over time (``step``), with
what the diagnostics say of it.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rclpy.time import Time

from ddl_core.depth_over_time import DepthOverTime
from ddl_core.inference import DepthResult
from ddl_core.motion_stereo import MotionStereo, MotionStereoConfig
from ddl_core.temporal import TemporalFusion
from ddl_core.temporal import warm_up as temporal_warm_up
from ddl_ros.odometry import MotionSource, OdometryBuffer, pose_matrix

__all__ = ['TemporalInput', 'TemporalState']

Warn = Callable[[str, str], None]         # (text, throttling key)


@dataclass(frozen=True)
class TemporalState:
    """What the worker needs of the temporal.* parameters, swapped whole when one changes."""

    source: MotionSource
    over_time: DepthOverTime
    parameter_pose: Any                 # 4x4: temporal.camera_pose
    pose_from_tf: bool                  # temporal.camera_pose_from_tf


def _state_from(p: dict[str, Any], odometry: OdometryBuffer) -> TemporalState | None:
    """The motion source and depth over time of the temporal.* parameters (a new history), or None when off."""
    if p['temporal.mode'] == 'none':
        return None
    temporal_warm_up()                  # its compiled loops now, not on the first set (microseconds once loaded)
    pose = [float(v) for v in p['temporal.camera_pose']]
    source = MotionSource(mode=p['temporal.mode'], camera_in_base=pose, max_age_sec=p['temporal.odom_max_age_sec'],
                          max_speed=p['temporal.max_speed'], odometry=odometry,
                          time_offset_sec=p['temporal.time_offset_sec'])
    motion_stereo = None
    if p['temporal.motion_stereo']:
        motion_stereo = MotionStereo(MotionStereoConfig(max_frames=max(2, int(p['temporal.max_frames']))))
    over_time = DepthOverTime(motion_stereo=motion_stereo, use_motion_stereo=motion_stereo is not None,
                              fusion=TemporalFusion(max_frames=p['temporal.max_frames']))
    return TemporalState(source, over_time, pose_matrix(pose[:3], pose[3:]), bool(p['temporal.camera_pose_from_tf']))


def _transform_listener(node: Any) -> tuple[Any, Any]:
    """(tf2_ros Buffer, TransformListener) for ``node`` where tf2_ros is importable (a system ROS;
    the pip wheels have none), else (None, None). Said in the log, either way."""
    try:
        import tf2_ros
    except ImportError:
        node.get_logger().info('tf2_ros is not importable: the camera\'s pose for depth over time is '
                               'temporal.camera_pose')
        return None, None
    buffer = tf2_ros.Buffer()
    node.get_logger().info('tf2_ros found: the camera\'s pose for depth over time comes from TF '
                           '(temporal.camera_pose where TF has none)')
    return buffer, tf2_ros.TransformListener(buffer, node)


class TemporalInput:
    """The node's depth over time: inputs, state and counters (``node`` creates the TF listener)."""

    def __init__(self, node: Any, *, warn: Warn):
        self._node, self._warn = node, warn
        self.odometry = OdometryBuffer()
        self.state: TemporalState | None = None
        self.restarts = 0             # sets whose history restarted for want of a motion
        self.fused_share = 0.0        # the share of the last set's pixels fused with history
        self.reset_share = 0.0        # ... where history disagreed and restarted (a moving object)
        self.motion_share = 0.0       # ... whose depth depth from motion improved
        self.motion_baseline = 0.0    # depth from motion's median equivalent baseline beyond 40 m (m)
        self.pose_residual = float('nan')    # px: the last pose refinement's
        self.pose_refused = 0         # sets whose motion the images did not confirm
        self.child_frame = ''
        self.camera_pose_source = 'parameter'     # or 'tf': where the camera's mount came from, last set
        self.tf_buffer: Any = None                # tf2_ros's, where it is importable
        self._tf_listener: Any = None
        self._parameter_mount = np.eye(4)
        self._parameter_offset_ns = 0

    def rebuild(self, p: dict[str, Any]) -> None:
        """A new history for these parameters (activate, or a temporal.* change): one assignment, so
        the worker's next set sees the whole new state."""
        self.state = _state_from(p, self.odometry)
        self.set_parameter_mount([float(v) for v in p['temporal.camera_pose']], p['temporal.time_offset_sec'])

    def update_tf_listener(self, p: dict[str, Any] | None) -> None:
        """Listen to TF only while a mode wants the camera's mount from it (``p`` None: stop)."""
        wanted = p is not None and p['temporal.mode'] == 'odometry' and p['temporal.camera_pose_from_tf']
        if wanted and self.tf_buffer is None:
            self.tf_buffer, self._tf_listener = _transform_listener(self._node)
        elif not wanted and self.tf_buffer is not None:
            listener, self.tf_buffer, self._tf_listener = self._tf_listener, None, None
            if listener is not None and hasattr(listener, 'unregister'):
                listener.unregister()

    def odometry_received(self, stamp_ns: int, child_frame: str, pose: npt.NDArray[np.float64]) -> None:
        self.child_frame = child_frame
        self.odometry.add(stamp_ns, pose)

    def to_stamp(self, points: npt.NDArray[np.floating], from_ns: int,
                 to_ns: int) -> npt.NDArray[np.float64] | None:
        """(N, 3) points in the left optical frame at ``from_ns`` (a LiDAR's sweep) moved to where
        the camera is at ``to_ns`` (its images), by odometry; None where odometry has no pose at
        both stamps, or they are the same. The camera's mount: the last one used (TF or
        temporal.camera_pose)."""
        if from_ns == to_ns:
            return None
        state = self.state
        offset, max_age_ns = (state.source.time_offset_ns, state.source.max_age_ns) if state is not None \
            else (self._parameter_offset_ns, 100_000_000)
        then, _ = self.odometry.pose_at(from_ns + offset, max_age_ns=max_age_ns)
        now, _ = self.odometry.pose_at(to_ns + offset, max_age_ns=max_age_ns)
        if then is None or now is None:
            return None
        mount = self._mount
        relative = np.linalg.inv(now @ mount) @ (then @ mount)     # camera at to_ns from camera at from_ns
        values = np.asarray(points, np.float64).reshape(-1, 3)
        return values @ relative[:3, :3].T + relative[:3, 3]

    @property
    def _mount(self) -> npt.NDArray[np.float64]:
        state = self.state
        if state is not None:
            return np.asarray(state.source.camera_in_base, np.float64)
        return self._parameter_mount

    def set_parameter_mount(self, pose: list[float], time_offset_sec: float = 0.0) -> None:
        """temporal.camera_pose and time_offset_sec, for moving hints while depth over time is off."""
        self._parameter_mount = pose_matrix(pose[:3], pose[3:])
        self._parameter_offset_ns = int(round(time_offset_sec * 1e9))

    def time_jumped(self, stamp_ns: int) -> None:
        """The images' time went back to ``stamp_ns``: the old timeline's odometry and the history go."""
        state = self.state
        self.odometry.time_jumped(stamp_ns + (state.source.time_offset_ns if state is not None
                                              else self._parameter_offset_ns))
        if state is not None:
            state.source.forget()

    def step(self, result: DepthResult, left: npt.NDArray[np.generic], stamp_ns: int,
             camera_frame: str) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """The set's (depth, uncertainty) over time: the single-frame ones where depth over time is off."""
        state = self.state        # read once: a parameter change swaps it whole
        if state is None:
            self.fused_share = self.reset_share = self.motion_share = self.motion_baseline = 0.0
            return result.depth, result.scale_uncertainty
        if state.source.mode == 'odometry':
            self._mount_camera(state, camera_frame)
        motion, reason = state.source.motion_for(stamp_ns)
        if reason is not None:
            self.restarts += 1
            self._warn(f'depth over time: the set at {stamp_ns * 1e-9:.3f} s is single-frame, history restarts: '
                       f'{reason}', 'temporal')
        timed = state.over_time.after(result, left, motion)
        fused = timed.fused
        self.fused_share = 0.0 if fused is None else float(fused.fused.mean())
        self.reset_share = 0.0 if fused is None else float(fused.reset.mean())
        self.motion_share = timed.motion_share
        self.motion_baseline = timed.median_equivalent_baseline()
        refinement = timed.refinement
        if refinement is not None:
            self.pose_residual = refinement.residual
            if refinement.motion is None:
                self.pose_refused += 1
                self._warn(f'depth from motion: the motion to the set at {stamp_ns * 1e-9:.3f} s is not confirmed '
                           f'by the images ({refinement.reason}): stereo only until the history refills',
                           'temporal:pose')
        return timed.depth, timed.sigma

    def _mount_camera(self, state: TemporalState, camera_frame: str) -> None:
        """The camera's pose in odometry's child frame: from TF where there is one (and it has the
        transform), else temporal.camera_pose."""
        pose, origin = None, 'parameter'
        buffer, child_frame = self.tf_buffer, self.child_frame
        if buffer is not None and state.pose_from_tf and child_frame:
            try:
                found = buffer.lookup_transform(child_frame, camera_frame, Time())
                translation, rotation = found.transform.translation, found.transform.rotation
                pose = pose_matrix((translation.x, translation.y, translation.z),
                                   (rotation.x, rotation.y, rotation.z, rotation.w))
                origin = 'tf'
            except Exception as error:         # tf2's Lookup/Connectivity/Extrapolation errors, a bad quaternion
                self._warn(f'depth over time: no transform {child_frame} <- {camera_frame} in TF '
                           f'({type(error).__name__}: {error}); temporal.camera_pose used', 'temporal:tf')
        self.camera_pose_source = origin
        state.source.set_camera_in_base(state.parameter_pose if pose is None else pose)

    def diagnostics(self, mode: str) -> list[tuple[str, str]]:
        """(key, value) pairs for /diagnostics."""
        state = self.state
        motion_stereo = None if state is None else state.over_time.motion_stereo
        return [('temporal_mode', mode),
                ('temporal_fused_share', f'{self.fused_share:.3f}'),
                ('temporal_reset_share', f'{self.reset_share:.3f}'),
                ('temporal_restarts', str(self.restarts)),
                ('temporal_camera_pose', self.camera_pose_source),
                ('temporal_motion_share', f'{self.motion_share:.3f}'),
                ('temporal_motion_baseline_m', f'{self.motion_baseline:.2f}'),
                ('temporal_motion_frames', str(0 if motion_stereo is None else motion_stereo.frames)),
                ('temporal_motion_memory_mib',
                 f'{0.0 if motion_stereo is None else motion_stereo.memory_bytes / 2 ** 20:.1f}'),
                ('temporal_pose_residual_px', f'{self.pose_residual:.2f}'),
                ('temporal_pose_refused', str(self.pose_refused))]

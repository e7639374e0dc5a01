"""Camera motion from odometry or a fixed camera (ddl_ros.odometry): frames, interpolation, resets."""
from __future__ import annotations

import numpy as np
import pytest

from ddl_ros.odometry import OPTICAL_IN_BASE, MotionSource, OdometryBuffer, interpolate_pose, pose_matrix

MS = 1_000_000


def _yaw(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(angle / 2)), float(np.cos(angle / 2)))


def test_the_optical_frame_looks_along_the_base_x_axis() -> None:
    rotation = pose_matrix(OPTICAL_IN_BASE[:3], OPTICAL_IN_BASE[3:])[:3, :3]
    np.testing.assert_allclose(rotation @ [0, 0, 1], [1, 0, 0], atol=1e-12)     # optical z forward = base x
    np.testing.assert_allclose(rotation @ [1, 0, 0], [0, -1, 0], atol=1e-12)    # optical x right = base -y
    np.testing.assert_allclose(rotation @ [0, 1, 0], [0, 0, -1], atol=1e-12)    # optical y down = base -z


def test_a_pose_halfway_is_half_the_turn_and_half_the_way() -> None:
    first, second = pose_matrix((0, 0, 0), _yaw(0.0)), pose_matrix((2, 4, 0), _yaw(np.pi / 2))
    half = interpolate_pose(first, second, 0.5)
    np.testing.assert_allclose(half, pose_matrix((1, 2, 0), _yaw(np.pi / 4)), atol=1e-12)
    np.testing.assert_allclose(interpolate_pose(first, second, 1.0), second, atol=1e-12)
    # The shorter way round: from +170 to -170 degrees of yaw passes 180, not 0.
    across = interpolate_pose(pose_matrix((0, 0, 0), _yaw(np.radians(170))),
                              pose_matrix((0, 0, 0), _yaw(np.radians(-170))), 0.5)
    np.testing.assert_allclose(across[:3, :3], pose_matrix((0, 0, 0), _yaw(np.pi))[:3, :3], atol=1e-9)


def test_the_buffer_interpolates_between_neighbours_and_never_extrapolates() -> None:
    buffer = OdometryBuffer()
    assert buffer.pose_at(0, max_age_ns=100 * MS) == (None, None)
    buffer.add(1000 * MS, pose_matrix((0, 0, 0), _yaw(0)))
    buffer.add(1020 * MS, pose_matrix((1, 0, 0), _yaw(0)))
    pose, gap = buffer.pose_at(1005 * MS, max_age_ns=50 * MS)
    assert pose is not None and gap == 5 * MS
    np.testing.assert_allclose(pose[:3, 3], [0.25, 0, 0])
    pose, gap = buffer.pose_at(1060 * MS, max_age_ns=50 * MS)      # past the newest: at its last velocity
    assert pose is not None and gap == 40 * MS
    np.testing.assert_allclose(pose[:3, 3], [3, 0, 0])
    assert buffer.pose_at(1200 * MS, max_age_ns=50 * MS) == (None, 180 * MS)
    assert buffer.pose_at(990 * MS, max_age_ns=50 * MS)[0] is None      # before the oldest: never guessed
    buffer.add(1010 * MS, pose_matrix((0.4, 0, 0), _yaw(0)))           # a little out of order: put in its place
    pose, _ = buffer.pose_at(1005 * MS, max_age_ns=50 * MS)
    assert pose is not None
    np.testing.assert_allclose(pose[:3, 3], [0.2, 0, 0])
    buffer.add(10 * MS, pose_matrix((5, 0, 0), _yaw(0)))             # a second older than the newest: time went back
    assert len(buffer) == 1


def test_the_buffer_keeps_ten_seconds_at_any_rate() -> None:
    buffer = OdometryBuffer()
    for tick in range(2401):                                          # 12 s at 200 Hz
        buffer.add(tick * 5 * MS, pose_matrix((tick * 0.05, 0, 0), _yaw(0)))
    assert buffer.pose_at(2000 * MS, max_age_ns=10 * MS)[0] is not None        # 10 s behind the newest
    assert buffer.pose_at(1990 * MS, max_age_ns=10 * MS)[0] is None
    assert len(buffer) == 2001


def test_driving_forward_moves_the_points_towards_the_camera() -> None:
    source = MotionSource(mode='odometry')
    for index in range(3):                     # base along odom x at 10 m/s, odometry at 100 Hz
        for tick in range(10):
            stamp = (index * 100 + tick * 10) * MS
            source.add_odometry(stamp, (stamp * 1e-9 * 10.0, 0.0, 0.0), _yaw(0))
    assert source.motion_for(0) == (None, None)                      # the first set: no history yet
    motion, reason = source.motion_for(100 * MS)
    assert reason is None and motion is not None
    np.testing.assert_allclose(motion.translation, [0, 0, -1.0], atol=1e-9)
    np.testing.assert_allclose(motion.rotation, np.eye(3), atol=1e-9)


def test_turning_left_moves_what_is_ahead_to_the_right() -> None:
    source = MotionSource(mode='odometry')
    source.add_odometry(0, (0, 0, 0), _yaw(0))
    source.add_odometry(100 * MS, (0, 0, 0), _yaw(np.radians(5)))
    source.motion_for(0)
    motion, _ = source.motion_for(100 * MS)
    assert motion is not None
    ahead = motion.rotation @ [0, 0, 10.0] + motion.translation
    assert ahead[0] == pytest.approx(10 * np.sin(np.radians(5)), abs=1e-9) and abs(ahead[1]) < 1e-9


def test_no_motion_is_given_without_odometry_near_the_set_or_for_a_jump() -> None:
    source = MotionSource(mode='odometry', max_age_sec=0.05, max_speed=30.0)
    assert source.motion_for(0) == (None, 'no odometry received yet')
    source.add_odometry(0, (0, 0, 0), _yaw(0))
    source.add_odometry(100 * MS, (1, 0, 0), _yaw(0))
    assert source.motion_for(0) == (None, None)
    motion, reason = source.motion_for(300 * MS)           # the newest odometry is 0.2 s old: late
    assert motion is None and reason is not None and '0.200 s' in reason and 'odom_max_age_sec' in reason
    source.add_odometry(400 * MS, (1.5, 0, 0), _yaw(0))
    assert source.motion_for(400 * MS) == (None, None)     # the history restarted: no motion to the last set
    source.add_odometry(500 * MS, (9.5, 0, 0), _yaw(0))    # 8 m in 0.1 s: 80 m/s
    motion, reason = source.motion_for(500 * MS)
    assert motion is None and reason is not None and 'faster than temporal.max_speed 30' in reason
    source.add_odometry(600 * MS, (10.5, 0, 0), _yaw(0))
    motion, reason = source.motion_for(600 * MS)           # and then on again from the jump's pose
    assert reason is None and motion is not None and motion.distance == pytest.approx(1.0)


def test_a_static_camera_has_no_motion() -> None:
    source = MotionSource(mode='static')
    assert source.motion_for(0) == (None, None)
    motion, reason = source.motion_for(100 * MS)
    assert reason is None and motion is not None and motion.distance == 0.0
    with pytest.raises(ValueError, match='mode must be one of'):
        MotionSource(mode='none')
    with pytest.raises(ValueError, match='no rotation'):
        pose_matrix((0, 0, 0), (0, 0, 0, 0))


def test_a_late_message_of_the_old_pass_after_a_loop_is_not_taken_as_the_newest() -> None:
    """Issue 42: after a loop, a late old-pass message was taken as the newest, and the next
    new-pass message then wiped the buffer (pose_at(20 ms) gave None)."""
    buffer = OdometryBuffer()
    for tick in range(101):                                   # 0-2 s at 50 Hz: the first pass
        buffer.add(tick * 20 * MS, pose_matrix((tick * 0.2, 0, 0), _yaw(0)), now=0.0)
    buffer.add(0, pose_matrix((0, 0, 0), _yaw(0)), now=2.0)  # the loop: time went back 2 s
    assert len(buffer) == 1
    buffer.add(2000 * MS, pose_matrix((20, 0, 0), _yaw(0)), now=2.0)   # the old pass's last, late
    assert len(buffer) == 1 and buffer.dropped_late == 1
    buffer.add(20 * MS, pose_matrix((0.2, 0, 0), _yaw(0)), now=2.02)
    pose, gap = buffer.pose_at(20 * MS, max_age_ns=10 * MS)
    assert pose is not None and gap == 0
    np.testing.assert_allclose(pose[:3, 3], [0.2, 0, 0])


def test_a_time_jump_of_the_images_drops_the_old_passes_odometry() -> None:
    """Issue 40: a bag with /odom replayed, then the same bag without it: the second pass reused
    the first pass's odometry at the same stamps. The images' time jump restarts the buffer; what
    the new pass sent just before its first image stays."""
    buffer = OdometryBuffer()
    for tick in range(46):                                    # a 0.9 s pass at 50 Hz, in real time
        buffer.add(tick * 20 * MS, pose_matrix((tick * 0.2, 0, 0), _yaw(0)), now=tick * 0.02)
    buffer.time_jumped(0, now=1.0)                            # the images went back to 0; no /odom now
    assert buffer.pose_at(100 * MS, max_age_ns=100 * MS) == (None, None)
    # With odometry in the new pass: its first messages, just before the first image, are kept.
    for tick in range(46):
        buffer.add(tick * 20 * MS, pose_matrix((tick * 0.2, 0, 0), _yaw(0)), now=2.0 + tick * 0.02)
    buffer.add(0, pose_matrix((0, 0, 0), _yaw(0)), now=2.95)
    buffer.add(20 * MS, pose_matrix((0.2, 0, 0), _yaw(0)), now=2.97)
    buffer.time_jumped(20 * MS, now=2.98)
    assert len(buffer) == 2
    pose, _ = buffer.pose_at(10 * MS, max_age_ns=20 * MS)
    assert pose is not None
    np.testing.assert_allclose(pose[:3, 3], [0.1, 0, 0])
    buffer.add(900 * MS, pose_matrix((9, 0, 0), _yaw(0)), now=2.99)    # the old pass's last, late
    assert buffer.dropped_late == 1 and len(buffer) == 2

"""The camera's motion between stereo sets, from odometry or a fixed camera: pure, no ROS graph.

``nav_msgs/Odometry`` gives the pose of its child frame (the robot's base, REP 103: x forward,
y left, z up) in its ``header.frame_id`` (odom). The left camera's optical frame (x right, y down,
z forward) sits at a fixed pose in that child frame (``camera_in_base``, the node's
``temporal.camera_pose``); the camera's pose at a set's stamp is the base's, interpolated between
the two odometry messages around it (past the newest, extrapolated at its last velocity for at
most ``max_age_sec``), times that fixed pose. ``MotionSource.motion_for`` turns
consecutive sets into ``ddl_core.temporal.Motion`` and says, in words, why there is none when there
is none (no odometry near the set, a jump faster than ``max_speed``): the caller then restarts the
history, never guesses.
"""
from __future__ import annotations

import threading
import time
from bisect import bisect_left
from collections import deque
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from ddl_core.temporal import Motion

__all__ = ['OPTICAL_IN_BASE', 'TEMPORAL_MODES', 'MotionSource', 'OdometryBuffer', 'interpolate_pose', 'pose_matrix',
           'quaternion_matrix', 'quaternion_of']

#: The node's ``temporal.mode`` values: no fusion, a camera that does not move, or odometry ('none', not
#: 'off': YAML, and so a params file or ``-p name:=off``, reads off as false).
TEMPORAL_MODES = ('none', 'static', 'odometry')
#: x, y, z, qx, qy, qz, qw of an optical frame at a REP 103 base's origin (z forward = base x,
#: x right = base -y, y down = base -z): the usual base_link -> camera_optical_frame rotation.
OPTICAL_IN_BASE = (0.0, 0.0, 0.0, -0.5, 0.5, -0.5, 0.5)

Pose = npt.NDArray[np.float64]      # 4x4, parent from child


def quaternion_matrix(quaternion: Sequence[float] | npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """3x3 rotation of a quaternion (x, y, z, w; normalised here; a zero one is an error)."""
    x, y, z, w = (float(value) for value in quaternion)
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 1e-9 or not np.isfinite(norm):
        raise ValueError(f'quaternion {tuple(quaternion)} has no rotation (norm {norm:g})')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def pose_matrix(position: Sequence[float], quaternion: Sequence[float]) -> Pose:
    """4x4 parent-from-child of a translation (x, y, z) and a quaternion (x, y, z, w)."""
    pose = np.eye(4)
    pose[:3, :3] = quaternion_matrix(quaternion)
    pose[:3, 3] = np.asarray(position, np.float64).reshape(3)
    return pose


def quaternion_of(rotation: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method: the largest diagonal term first)."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    return np.asarray(q) / np.linalg.norm(q)


def interpolate_pose(first: Pose, second: Pose, fraction: float) -> Pose:
    """The pose ``fraction`` of the way from ``first`` to ``second`` (translation linear, rotation slerp;
    a fraction above 1 goes on past ``second`` at the same rate)."""
    q0, q1 = quaternion_of(first[:3, :3]), quaternion_of(second[:3, :3])
    dot = float(np.dot(q0, q1))
    if dot < 0:                       # the shorter way round
        q1, dot = -q1, -dot
    if dot > 0.9995:                  # nearly the same: linear is exact enough and stable
        q = q0 + fraction * (q1 - q0)
    else:
        angle = np.arccos(dot)
        q = (np.sin((1 - fraction) * angle) * q0 + np.sin(fraction * angle) * q1) / np.sin(angle)
    pose = np.eye(4)
    pose[:3, :3] = quaternion_matrix(q)
    pose[:3, 3] = first[:3, 3] + fraction * (second[:3, 3] - first[:3, 3])
    return pose


#: ns of odometry kept behind the newest message: the inference of a set on a CPU takes about a
#: second, and its pose is looked up after it, at any odometry rate.
_HORIZON_NS = 10_000_000_000
#: ns a message may come out of order before it counts as time going back (a bag looped, a clock reset).
_JUMP_NS = 1_000_000_000
#: After a time jump, a message stamped more than this after the new timeline's newest (and no
#: later than where the old one ended) is the old timeline's, arriving late.
_LATE_NS = 250_000_000
_LATE_SEC = 1.0        # ... for at most this long (wall time) after the jump


class OdometryBuffer:
    """Odometry poses by stamp, the last ``horizon_ns`` of them (thread-safe: the executor adds,
    the inference worker looks up)."""

    def __init__(self, *, horizon_ns: int = _HORIZON_NS):
        self._items: deque[tuple[int, Pose, float]] = deque()     # (stamp, pose, arrival: monotonic s)
        self._horizon = int(horizon_ns)
        self._lock = threading.Lock()
        # After a time jump: (where the old timeline ended, the newest stamp of the new one, when
        # it was seen) until the new timeline catches up or a second passes (the synchroniser's
        # before_time_jump): late messages of the old timeline come right after the jump.
        self._jumped: tuple[int, int, float] | None = None
        self.dropped_late = 0         # old-timeline messages that arrived after a time jump

    def add(self, stamp_ns: int, pose: Pose, *, now: float | None = None) -> None:
        """A pose (4x4 odom-from-base). One a little out of order is put in its place; one more
        than a second older than the newest is a time jump: the buffer starts over, and a late
        message of the old timeline after that (stamped well after the new timeline's newest, no
        later than the old one's end) is dropped rather than taken as the newest."""
        arrival = time.monotonic() if now is None else now
        item = (int(stamp_ns), np.asarray(pose, np.float64), arrival)
        with self._lock:
            if self._jumped is not None:
                old_end, newest, since = self._jumped
                if arrival - since <= _LATE_SEC and newest + _LATE_NS < stamp_ns <= old_end:
                    self.dropped_late += 1
                    return
                newest = max(newest, int(stamp_ns))
                self._jumped = None if newest >= old_end or arrival - since > _LATE_SEC else (old_end, newest, since)
            if self._items and stamp_ns < self._items[-1][0] - _JUMP_NS:
                self._jumped = (self._items[-1][0], int(stamp_ns), arrival)
                self._items.clear()
            if self._items and stamp_ns < self._items[-1][0]:
                stamps = [item[0] for item in self._items]
                self._items.insert(bisect_left(stamps, stamp_ns), item)
            else:
                self._items.append(item)
            while self._items and self._items[0][0] < self._items[-1][0] - self._horizon:
                self._items.popleft()

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)

    def time_jumped(self, stamp_ns: int, *, now: float | None = None, recent_sec: float = 0.5) -> None:
        """The images' time went back to ``stamp_ns`` (a bag looped or replayed): the old timeline's
        odometry goes, so a replay without odometry does not reuse the last pass's at the same
        stamps. Kept: what arrived in the last ``recent_sec`` and is stamped no later than just
        after ``stamp_ns`` (the new pass's own first messages)."""
        arrival = time.monotonic() if now is None else now
        with self._lock:
            if not self._items:
                return
            if self._jumped is not None and arrival - self._jumped[2] <= _LATE_SEC:
                return         # the odometry went back by itself just before: what it holds is the new pass's
            old_end = self._items[-1][0]
            kept = [item for item in self._items if arrival - item[2] <= recent_sec and item[0] <= stamp_ns + _LATE_NS]
            self._items = deque(kept)
            if old_end > stamp_ns:
                self._jumped = (old_end, max([int(stamp_ns)] + [item[0] for item in kept]), arrival)

    def pose_at(self, stamp_ns: int, *, max_age_ns: int) -> tuple[Pose | None, int | None]:
        """(pose at ``stamp_ns``, ns to the nearest message). Interpolated between the messages
        around the stamp when both are within ``max_age_ns`` of it. Past the newest message (the set
        is processed before the next one came) and within ``max_age_ns`` of it: extrapolated at the
        velocity of the last two messages (held, with only one). None otherwise: before the oldest,
        too far from any, or an empty buffer (gap None)."""
        with self._lock:
            items = list(self._items)
        if not items:
            return None, None
        stamps = [item[0] for item in items]
        after = bisect_left(stamps, stamp_ns)
        before = after - 1
        if after < len(items) and stamps[after] == stamp_ns:
            return items[after][1].copy(), 0
        gaps = [(stamp_ns - stamps[before], before)] if before >= 0 else []
        if after < len(items):
            gaps.append((stamps[after] - stamp_ns, after))
        nearest_gap = min(gap for gap, _ in gaps)
        within = [index for gap, index in gaps if gap <= max_age_ns]
        if len(within) == 2:
            fraction = (stamp_ns - stamps[before]) / (stamps[after] - stamps[before])
            return interpolate_pose(items[before][1], items[after][1], fraction), nearest_gap
        if within == [before] and after == len(items):          # past the newest
            if before == 0:
                return items[before][1].copy(), nearest_gap
            fraction = (stamp_ns - stamps[before - 1]) / (stamps[before] - stamps[before - 1])
            return interpolate_pose(items[before - 1][1], items[before][1], fraction), nearest_gap
        return None, nearest_gap


class MotionSource:
    """The camera's motion from the last set to this one, for ``TemporalFusion.update``.

    ``mode``: 'static' (the camera does not move: identity) or 'odometry' (``add_odometry``).
    ``camera_in_base``: x, y, z, qx, qy, qz, qw of the left optical frame in odometry's child frame.
    ``max_age_sec``: the farthest odometry may be from a set's stamp. ``max_speed``: m/s; a faster
    motion between two sets is a jump (a reset odometry, a relocalisation), not a motion.
    ``odometry``: the buffer ``add_odometry`` fills (a new one by default). ``time_offset_sec``: the
    odometry's clock minus the camera's (its poses are looked up at each set's stamp plus this; 0:
    the same clock).
    """

    def __init__(self, *, mode: str, camera_in_base: Sequence[float] = OPTICAL_IN_BASE, max_age_sec: float = 0.1,
                 max_speed: float = 60.0, odometry: OdometryBuffer | None = None, time_offset_sec: float = 0.0):
        if mode not in TEMPORAL_MODES[1:]:
            raise ValueError(f'mode must be one of {TEMPORAL_MODES[1:]}, got {mode!r}')
        if len(camera_in_base) != 7:
            raise ValueError(f'camera_in_base must be 7 values (x y z qx qy qz qw), got {len(camera_in_base)}')
        if not max_age_sec >= 0 or not max_speed > 0 or not np.isfinite(time_offset_sec):
            raise ValueError(f'need max_age_sec >= 0, max_speed > 0 and a finite time_offset_sec, got {max_age_sec}, '
                             f'{max_speed}, {time_offset_sec}')
        self.time_offset_ns = int(round(time_offset_sec * 1e9))
        self.mode = mode
        self.camera_in_base = pose_matrix(camera_in_base[:3], camera_in_base[3:])
        self.max_age_ns = int(round(max_age_sec * 1e9))
        self.max_speed = float(max_speed)
        # The node keeps one buffer across parameter changes (a new source still finds the messages).
        self.odometry = odometry if odometry is not None else OdometryBuffer()
        self._last: tuple[int, Pose] | None = None       # the last set's stamp and world-from-camera pose

    def set_camera_in_base(self, camera_in_base: Pose) -> None:
        """A new mount of the camera (from TF): the history restarts when it differs (its motions
        were computed with the old one)."""
        camera_in_base = np.asarray(camera_in_base, np.float64)
        if not np.allclose(camera_in_base, self.camera_in_base, atol=1e-9):
            self.camera_in_base = camera_in_base
            self.forget()

    def add_odometry(self, stamp_ns: int, position: Sequence[float], orientation: Sequence[float]) -> None:
        """One odometry message's pose (the child frame in the odometry frame)."""
        self.odometry.add(stamp_ns, pose_matrix(position, orientation))

    def forget(self) -> None:
        """The next set starts a new history (no motion to it)."""
        self._last = None

    def motion_for(self, stamp_ns: int) -> tuple[Motion | None, str | None]:
        """(motion from the previous set to the set at ``stamp_ns``, why there is none): (None, None)
        for the first set, (None, reason) where the history must restart."""
        if self.mode == 'static':
            motion = Motion() if self._last is not None else None
            self._last = (stamp_ns, np.eye(4))
            return motion, None
        base, gap = self.odometry.pose_at(stamp_ns + self.time_offset_ns, max_age_ns=self.max_age_ns)
        previous, self._last = self._last, None
        if base is None:
            reason = 'no odometry received yet' if gap is None else \
                f'the nearest odometry is {gap * 1e-9:.3f} s from the set, beyond temporal.odom_max_age_sec ' \
                f'{self.max_age_ns * 1e-9:g}'
            return None, reason
        camera = base @ self.camera_in_base
        self._last = (stamp_ns, camera)
        if previous is None:
            return None, None
        seconds = (stamp_ns - previous[0]) * 1e-9
        motion = Motion.between(previous[1], camera)
        if seconds <= 0:
            return None, f'the set is {-seconds:.3f} s older than the last one (time went back)'
        if motion.distance > self.max_speed * seconds:
            return None, (f'the camera moved {motion.distance:.2f} m in {seconds:.3f} s, faster than '
                          f'temporal.max_speed {self.max_speed:g} m/s (odometry reset or jump)')
        return motion, None

"""rosbag2 files for stereo depth: writing stereo sequences, reading messages back (no graph).

Bags are written and read with ``rosbags`` (rosbag2 itself has no pip wheels); messages are
serialised to CDR with rclpy, so what is written is exactly what a ROS 2 publisher would send.
"""
from __future__ import annotations

import importlib
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Header
from tqdm import tqdm

from ddl_core.geometry import StereoCamera
from ddl_ros.conversions import (
    array_to_compressed,
    array_to_image,
    camera_info_from_camera,
    compressed_to_array,
    depth_to_image,
    image_to_array,
    stamp_msg,
    stamp_ns,
)
from ddl_ros.errors import DDLRosError

__all__ = ['ROS_DISTRO', 'STEREO_TOPICS', 'BagMessage', 'BagWriter', 'StereoFrame', 'bag_qos', 'decode_image', 'header_stamp',
           'message_class', 'odometry_message', 'profile_from_bag', 'profile_to_bag', 'read_messages', 'topic_qos',
           'write_raw_bag', 'write_stereo_bag', 'write_synthetic_bag']

#: Topic -> type of the bags this package writes (absolute names; the node's relative inputs
#: resolve to these in the root namespace).
STEREO_TOPICS = {
    '/left/image_rect': 'sensor_msgs/msg/Image',
    '/right/image_rect': 'sensor_msgs/msg/Image',
    '/left/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
    '/right/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
    '/left/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/right/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/depth_gt': 'sensor_msgs/msg/Image',
    '/disparity_gt': 'sensor_msgs/msg/Image',
    '/moving_gt': 'sensor_msgs/msg/Image',
    '/odom': 'nav_msgs/msg/Odometry',
}
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_STORAGE = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}
#: The distribution written into a bag's metadata (rosbags would write its own name).
ROS_DISTRO = 'jazzy'
_INFINITE = QosTime(sec=2147483647, nsec=4294967295)     # rmw's "infinite" duration, as ros2 bag writes it


def _time(duration: Duration) -> QosTime:
    nanoseconds = duration.nanoseconds
    if nanoseconds <= 0 or nanoseconds >= 2147483647 * 10**9:
        return _INFINITE if nanoseconds else QosTime(0, 0)
    return QosTime(sec=nanoseconds // 10**9, nsec=nanoseconds % 10**9)


def profile_to_bag(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as a bag's ``offered_qos_profiles`` entry."""
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=_time(profile.deadline), lifespan=_time(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def profile_from_bag(qos: Qos) -> QoSProfile:
    """The publisher profile that offers what a bag recorded (reliability, durability, history, depth)."""
    history = HistoryPolicy.KEEP_ALL if qos.history == QosHistory.KEEP_ALL else HistoryPolicy.KEEP_LAST
    reliability = (ReliabilityPolicy.BEST_EFFORT if qos.reliability == QosReliability.BEST_EFFORT
                   else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if qos.durability == QosDurability.TRANSIENT_LOCAL
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=history, depth=max(int(qos.depth), 1) if history == HistoryPolicy.KEEP_LAST else 1,
                      reliability=reliability, durability=durability, liveliness=LivelinessPolicy.AUTOMATIC)


def bag_qos(profiles: Iterable[QoSProfile]) -> list[Qos]:
    return [profile_to_bag(profile) for profile in profiles]


def _set_distro(path: Path, storage: str) -> None:
    """Write ``ROS_DISTRO`` where rosbags wrote its own name: metadata.yaml, and sqlite3's schema table."""
    metadata = path / 'metadata.yaml'
    metadata.write_text(metadata.read_text().replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}'))
    if storage == 'sqlite3':
        import sqlite3
        for database in path.glob('*.db3'):
            with sqlite3.connect(database) as connection:
                connection.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))


class BagWriter:
    """A new rosbag2 written message by message: nothing is kept in memory, and ``close`` (also on
    leaving a ``with``) writes the metadata that makes it readable. Topics are added on first use."""

    def __init__(self, path: str | Path, *, storage: str = 'sqlite3'):
        self.path = Path(path)
        if self.path.exists():
            raise DDLRosError(f'{self.path} already exists; rosbag2 output must be a new folder')
        if storage not in _STORAGE:
            raise DDLRosError(f'storage must be sqlite3 or mcap, got {storage!r}')
        self.storage = storage
        self._writer = Writer(self.path, version=9, storage_plugin=_STORAGE[storage])
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self.count = 0
        self._closed = False

    def add_topic(self, topic: str, msgtype: str, offered: Iterable[QoSProfile] = ()) -> None:
        """Register ``topic`` with its publishers' offered profiles (replay offers the same)."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=_TYPESTORE,
                                                                   offered_qos_profiles=bag_qos(offered))

    def write(self, topic: str, msgtype: str, timestamp: int, rawdata: bytes) -> None:
        self.add_topic(topic, msgtype)
        self._writer.write(self._connections[topic], timestamp, rawdata)
        self.count += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()
            _set_distro(self.path, self.storage)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


#: What the stereo bags this package writes say their publishers offered (a camera driver's usual
#: reliable, volatile, keep last 10).
_WRITTEN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class StereoFrame:
    """One rectified pair to write: RGB uint8 images, depth in metres (NaN = none) or None."""

    stamp_ns: int
    left: np.ndarray
    right: np.ndarray
    camera: StereoCamera
    depth: np.ndarray | None = None
    disparity: np.ndarray | None = None     # px, NaN = none (written as /disparity_gt 32FC1)
    frame_id: str = 'left_camera_optical_frame'
    #: bool (H, W): where a moving object is seen (written as /moving_gt mono8, 255 = moving)
    moving: np.ndarray | None = None
    #: 4x4 odom from base_link (REP 103), written as /odom nav_msgs/Odometry at the frame's stamp
    base_pose: np.ndarray | None = None


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    timestamp: int      # bag (receive/record) time, ns
    rawdata: bytes      # CDR, as published


def message_class(msgtype: str) -> Any:
    """'sensor_msgs/msg/Image' -> the rclpy message class."""
    package, _, name = msgtype.replace('/msg/', '/').partition('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as error:
        raise DDLRosError(f'message type {msgtype} is not available in this ROS 2 installation') from error


def _header(stamp_ns: int, frame_id: str) -> Header:
    return Header(frame_id=frame_id, stamp=stamp_msg(stamp_ns))


def _stereo_messages(frame: StereoFrame, compressed: str | None = None) -> Iterator[tuple[str, Any]]:
    header = _header(frame.stamp_ns, frame.frame_id)
    camera = frame.camera
    right_header = _header(frame.stamp_ns, 'right_camera_optical_frame')
    if compressed:
        yield '/left/image_rect/compressed', array_to_compressed(frame.left, header, fmt=compressed)
        yield '/right/image_rect/compressed', array_to_compressed(frame.right, right_header, fmt=compressed)
    else:
        yield '/left/image_rect', array_to_image(frame.left, 'rgb8', header)
        yield '/right/image_rect', array_to_image(frame.right, 'rgb8', right_header)
    left_info = camera_info_from_camera(camera, header)
    right_info = camera_info_from_camera(camera, _header(frame.stamp_ns, 'right_camera_optical_frame'))
    right_info.k[2] = camera.cx_right
    right_info.p = [float(v) for v in camera.projection_right().reshape(-1)]
    yield '/left/camera_info', left_info
    yield '/right/camera_info', right_info
    if frame.depth is not None:
        yield '/depth_gt', depth_to_image(frame.depth.astype(np.float32), header)
    if frame.disparity is not None:
        yield '/disparity_gt', depth_to_image(frame.disparity.astype(np.float32), header)
    if frame.moving is not None:
        yield '/moving_gt', array_to_image(np.where(frame.moving, 255, 0).astype(np.uint8), 'mono8', header)
    if frame.base_pose is not None:
        yield '/odom', odometry_message(frame.base_pose, frame.stamp_ns)


def odometry_message(base_pose: np.ndarray, stamp: int) -> Any:
    """nav_msgs/Odometry of a 4x4 odom-from-base_link pose (no twist, no covariance)."""
    from nav_msgs.msg import Odometry

    from ddl_ros.odometry import quaternion_of
    msg = Odometry(header=_header(stamp, 'odom'), child_frame_id='base_link')
    position, orientation = msg.pose.pose.position, msg.pose.pose.orientation
    position.x, position.y, position.z = (float(value) for value in base_pose[:3, 3])
    orientation.x, orientation.y, orientation.z, orientation.w = (float(value) for value in quaternion_of(base_pose[:3, :3]))
    return msg


def write_stereo_bag(path: str | Path, frames: Iterable[StereoFrame], *, storage: str = 'sqlite3',
                     compressed: str | None = None) -> int:
    """Stream frames into a new rosbag2 (one frame in memory at a time); returns the frame count.

    ``compressed`` ('png' or 'jpeg'): images as ``sensor_msgs/CompressedImage`` on
    ``<topic>/compressed`` (image_transport's naming), as most recorded camera bags carry them.
    """
    count = 0
    with BagWriter(path, storage=storage) as writer:
        for frame in frames:
            for topic, message in _stereo_messages(frame, compressed):
                writer.add_topic(topic, STEREO_TOPICS[topic], [_WRITTEN_QOS])   # only topics that have messages
                writer.write(topic, STEREO_TOPICS[topic], frame.stamp_ns, serialize_message(message))
            count += 1
    return count


def write_synthetic_bag(path: str | Path, *, frames: int, width: int = 881, height: int = 400,
                        rate: float = 10.0, seed: int = 0, storage: str = 'sqlite3', compressed: str | None = None,
                        speed: float = 8.0, crossing: bool = False, show_progress: bool = False) -> int:
    """A rendered drive down one street (DrivingStereo-like camera resized to width x height) at
    ``speed`` m/s (0: a static camera) with ``/depth_gt`` and the ground-truth motion as ``/odom``
    (base_link with the left optical frame at its origin: the node's default ``temporal.camera_pose``),
    at ``rate`` Hz; ``crossing``: a vehicle drives across the street ahead, its pixels on ``/moving_gt``.
    Returns the frame count. ``show_progress``: a bar on stderr."""
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, CrossingVehicle, render_drive
    from ddl_ros.odometry import OPTICAL_IN_BASE, pose_matrix
    camera = DRIVINGSTEREO_HALF.resized(width, height)
    period_ns = int(round(1e9 / rate))
    start_ns = 1_700_000_000 * 1_000_000_000
    drive = tqdm(render_drive(frames, seed=seed, camera=camera, speed=speed, frame_rate=rate,
                              crossing=CrossingVehicle() if crossing else None), total=frames,
                 desc='rendering', unit='frame', disable=not show_progress)
    # The world is the first camera's optical frame, odom the first base_link (REP 103), the camera
    # at base_link's origin: odom from base = odom from world @ world from camera @ camera from base.
    optical_in_base = pose_matrix(OPTICAL_IN_BASE[:3], OPTICAL_IN_BASE[3:])
    stream = (StereoFrame(stamp_ns=start_ns + index * period_ns, left=frame.sample.left, right=frame.sample.right,
                          camera=frame.sample.camera, depth=frame.sample.depth, moving=frame.moving,
                          base_pose=optical_in_base @ frame.pose @ np.linalg.inv(optical_in_base))
              for index, frame in enumerate(drive))
    return write_stereo_bag(path, stream, storage=storage, compressed=compressed)


def write_raw_bag(path: str | Path, messages: Iterable[BagMessage], *, storage: str = 'sqlite3',
                  qos: dict[str, list[QoSProfile]] | None = None) -> int:
    """Write already-serialised messages (record, copies) into a new rosbag2; ``qos``: each topic's
    offered profiles (what its publishers offered; replay offers the same)."""
    with BagWriter(path, storage=storage) as writer:
        for message in messages:
            writer.add_topic(message.topic, message.msgtype, (qos or {}).get(message.topic, []))
            writer.write(message.topic, message.msgtype, message.timestamp, message.rawdata)
        return writer.count


def topic_qos(path: str | Path) -> dict[str, QoSProfile]:
    """Each topic's recorded publisher profile (the first offered one), for topics that have one."""
    with Reader(Path(path)) as reader:
        found: dict[str, QoSProfile] = {}
        for connection in reader.connections:
            offered = getattr(connection.ext, 'offered_qos_profiles', None) or []
            if offered and connection.topic not in found:
                found[connection.topic] = profile_from_bag(offered[0])
        return found


def read_messages(path: str | Path, *, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages of a rosbag2 in bag-time order (optionally only ``topics``)."""
    path = Path(path)
    if not (path / 'metadata.yaml').is_file():
        raise DDLRosError(f'{path} is not a rosbag2 folder (no metadata.yaml)')
    wanted = set(topics) if topics is not None else None
    with Reader(path) as reader:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None:
            missing = wanted - {c.topic for c in connections}
            if missing:
                raise DDLRosError(f'{path} has no topic {", ".join(sorted(missing))}')
        for connection, timestamp, rawdata in reader.messages(connections=connections):
            yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(rawdata))


def decode(message: BagMessage) -> Any:
    """The rclpy message of a bag message."""
    return deserialize_message(message.rawdata, message_class(message.msgtype))


def header_stamp(message: BagMessage) -> int:
    """The header stamp (ns) of a message that starts with a std_msgs/Header (Image, CompressedImage),
    read from the CDR bytes: no deserialising of the pixels."""
    encapsulation = message.rawdata[:2]
    if encapsulation in (b'\x00\x01', b'\x00\x00') and len(message.rawdata) >= 12:
        order = '<' if encapsulation == b'\x00\x01' else '>'      # CDR little / big endian
        sec, nanosec = struct.unpack_from(f'{order}iI', message.rawdata, 4)
        return sec * 1_000_000_000 + nanosec
    return stamp_ns(decode(message).header.stamp)


def decode_image(message: BagMessage) -> np.ndarray:
    """An Image or CompressedImage message -> (H, W, 3) RGB or (H, W) array, as recorded."""
    msg = decode(message)
    return compressed_to_array(msg) if message.msgtype.endswith('CompressedImage') else image_to_array(msg)

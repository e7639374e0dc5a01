"""A test node on the loopback graph that feeds stereo sets to ``stereo_depth_node`` and collects its outputs."""
from __future__ import annotations

import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header

from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_ros.conversions import array_to_image

ROOT = Path(__file__).resolve().parents[2]
CAMERA = DRIVINGSTEREO_HALF.resized(440, 200)
OUTPUTS = {'depth/image': Image, 'depth/camera_info': CameraInfo, 'points': PointCloud2, 'uncertainty': Image}


def camera_info(header: Header, p: list[float], width: int = CAMERA.width, height: int = CAMERA.height) -> CameraInfo:
    return CameraInfo(header=header, width=width, height=height, p=p)



class Driver:
    """A test node publishing stereo inputs and collecting the outputs by stamp."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('ddl_test_driver', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        qos = qos_profile_sensor_data
        self.pubs = {name: self.node.create_publisher(kind, name, qos) for name, kind in
                     (('left/image_rect', Image), ('right/image_rect', Image),
                      ('left/camera_info', CameraInfo), ('right/camera_info', CameraInfo))}
        self.received: dict[str, dict[int, object]] = {name: {} for name in OUTPUTS}
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        for name, kind in OUTPUTS.items():
            self.node.create_subscription(kind, name, self._store(name), reliable)
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)

    def _store(self, name: str):
        def store(msg) -> None:
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            self.received[name][stamp] = msg
        return store

    def wait_for(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def publish(self, left: Image, right: Image, left_info: CameraInfo, right_info: CameraInfo) -> None:
        for name, msg in zip(self.pubs, (left, right, left_info, right_info), strict=True):
            self.pubs[name].publish(msg)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


SAMPLE = render_random_pair(7, CAMERA)
P_LEFT = [float(v) for v in CAMERA.projection_left().reshape(-1)]
P_RIGHT = [float(v) for v in CAMERA.projection_right().reshape(-1)]


def header(stamp_ns: int) -> Header:
    h = Header(frame_id='left_camera_optical_frame')
    h.stamp.sec, h.stamp.nanosec = divmod(stamp_ns, 10**9)
    return h


def good_set(stamp_ns: int):
    h = header(stamp_ns)
    return (array_to_image(SAMPLE.left, 'rgb8', h), array_to_image(SAMPLE.right[..., ::-1], 'bgr8', h),
            camera_info(h, P_LEFT), camera_info(h, P_RIGHT))


def send_until_answered(driver: Driver, first_stamp: int, make=good_set, timeout: float = 90.0) -> int:
    """Publish (best effort) until the node answers; returns the stamp answered."""
    deadline = time.monotonic() + timeout
    stamp = first_stamp
    while time.monotonic() < deadline:
        driver.publish(*make(stamp))
        if driver.wait_for(lambda stamp=stamp: stamp in driver.received['depth/image'], timeout=8.0):
            return stamp
        stamp += 1000
    raise AssertionError('the node never answered a good stereo pair')

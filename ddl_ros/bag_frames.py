"""Stereo frames from a rosbag2 bag: the node's input topics, paired by exact stamp, as StereoFrames."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ddl_core.geometry import StereoCamera
from ddl_ros.bagtools import BagMessage, decode, decode_image, header_stamp, read_messages
from ddl_ros.conversions import (
    camera_from_infos,
    depth_image_to_array,
    to_rgb8,
)
from ddl_ros.errors import DDLRosError

__all__ = ['BagFrames']


class BagFrames:
    """Pairs of ``left``/``right`` images (same header stamp) with the bag's CameraInfo pair and, when
    the bag has it, ``depth_gt``. Raw messages are kept, decoded on ``read``; ``every``/``limit``
    keep every n-th pair / the first n of those."""

    def __init__(self, path: str | Path, *, left: str = '/left/image_rect', right: str = '/right/image_rect',
                 left_info: str = '/left/camera_info', right_info: str = '/right/camera_info',
                 depth_gt: str = '/depth_gt', every: int = 1, limit: int | None = None):
        path = Path(path)
        images: dict[str, dict[int, BagMessage]] = {left: {}, right: {}, depth_gt: {}}
        # image_transport's compressed topics count as the images when the raw ones are absent.
        compressed = {f'{left}/compressed': left, f'{right}/compressed': right}
        infos: dict[str, Any] = {}
        try:
            for message in read_messages(path):
                topic = compressed.get(message.topic, message.topic)
                if topic in images:
                    images[topic][header_stamp(message)] = message
                elif message.topic in (left_info, right_info) and message.topic not in infos:
                    infos[message.topic] = decode(message)
        except DDLRosError:
            raise
        except Exception as error:   # rosbags raises its own types for broken bags
            raise DDLRosError(f'cannot read bag {path}: {error}') from error
        missing = [topic for topic in (left, right) if not images[topic]]
        if missing:
            raise DDLRosError(f'{path} has no {" or ".join(missing)} messages')
        if left_info not in infos or right_info not in infos:
            raise DDLRosError(f'{path} has no {left_info} and {right_info} (CameraInfo of both cameras)')
        self.camera: StereoCamera = camera_from_infos(infos[left_info], infos[right_info])
        stamps = sorted(set(images[left]) & set(images[right]))
        if not stamps:
            raise DDLRosError(f'{path}: no left/right image pair shares a stamp')
        stamps = stamps[::max(1, every)]
        self.stamps = stamps[:limit] if limit is not None else stamps
        self._images = images
        self._topics = (left, right, depth_gt)
        self.path = path

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def has_ground_truth(self) -> bool:
        return any(stamp in self._images[self._topics[2]] for stamp in self.stamps)

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, StereoCamera]:
        stamp = self.stamps[index]
        left_topic, right_topic, gt_topic = self._topics
        left = to_rgb8(decode_image(self._images[left_topic][stamp]))
        right = to_rgb8(decode_image(self._images[right_topic][stamp]))
        gt = self._images[gt_topic].get(stamp)
        depth = depth_image_to_array(decode(gt)) if gt is not None else None
        if left.shape[:2] != (self.camera.height, self.camera.width):
            raise DDLRosError(f'{self.path}: images are {left.shape[1]}x{left.shape[0]} but CameraInfo says '
                              f'{self.camera.width}x{self.camera.height}')
        return left, right, depth, self.camera


"""Bag readers take header stamps straight from the CDR bytes; they equal the decoded ones."""
from __future__ import annotations

from pathlib import Path

import pytest

from ddl_ros.bagtools import decode, header_stamp, read_messages, write_synthetic_bag
from ddl_ros.conversions import stamp_ns


@pytest.mark.parametrize('compressed', [None, 'png'])
def test_header_stamps_from_bytes_equal_the_decoded_ones(tmp_path: Path, compressed: str | None) -> None:
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, frames=2, width=64, height=32, compressed=compressed)
    images = [m for m in read_messages(bag) if 'image' in m.topic or m.topic == '/depth_gt']
    assert len(images) == 6
    for message in images:
        assert header_stamp(message) == stamp_ns(decode(message).header.stamp)
    assert len({header_stamp(m) for m in images}) == 2


def test_a_synthetic_bag_carries_its_motion_as_odometry_and_the_crossing_vehicle(tmp_path: Path) -> None:
    from itertools import pairwise

    import numpy as np

    from ddl_ros.conversions import image_to_array
    from ddl_ros.odometry import MotionSource
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, frames=5, width=220, height=100, speed=15.0, crossing=True)
    odometry = [decode(m) for m in read_messages(bag, topics=['/odom'])]
    moving = [image_to_array(decode(m)) for m in read_messages(bag, topics=['/moving_gt'])]
    assert len(odometry) == 5 and len(moving) == 5
    assert odometry[0].header.frame_id == 'odom' and odometry[0].child_frame_id == 'base_link'
    # base_link along odom's x at 1.5 m a frame; the node's default camera pose turns that into the
    # optical frame's z: the scene comes 1.5 m closer a frame.
    assert [round(msg.pose.pose.position.x, 6) for msg in odometry] == [0.0, 1.5, 3.0, 4.5, 6.0]
    source = MotionSource(mode='odometry')
    for msg in odometry:
        position, q = msg.pose.pose.position, msg.pose.pose.orientation
        source.add_odometry(stamp_ns(msg.header.stamp), (position.x, position.y, position.z), (q.x, q.y, q.z, q.w))
    source.motion_for(stamp_ns(odometry[0].header.stamp))
    motion, reason = source.motion_for(stamp_ns(odometry[1].header.stamp))
    assert reason is None and motion is not None
    np.testing.assert_allclose(motion.translation, [0, 0, -1.5], atol=1e-9)
    np.testing.assert_allclose(motion.rotation, np.eye(3), atol=1e-9)
    # The vehicle moves right across the image (8 m/s): its pixels' mean column grows frame to frame.
    columns = [np.nonzero(mask)[1].mean() for mask in moving if mask.any()]
    assert len(columns) >= 3 and all(b > a for a, b in pairwise(columns))
    static = tmp_path / 'static'
    write_synthetic_bag(static, frames=2, width=64, height=32, speed=0.0)
    still = [decode(m).pose.pose.position.x for m in read_messages(static, topics=['/odom'])]
    assert still == [0.0, 0.0] and '/moving_gt' not in {m.topic for m in read_messages(static)}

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

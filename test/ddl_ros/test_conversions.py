from __future__ import annotations

import struct

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, Image, PointField
from std_msgs.msg import Header

from ddl_core.geometry import StereoCamera
from ddl_ros.conversions import (
    array_to_image,
    camera_from_infos,
    camera_info_from_camera,
    cloud_colours,
    depth_image_to_array,
    depth_to_disparity_image,
    depth_to_image,
    depth_to_pointcloud,
    image_to_array,
)
from ddl_ros.errors import CalibrationError, ConversionError

RNG = np.random.default_rng(0)
RGB = RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)
MONO16 = RNG.integers(0, 65536, (5, 7), dtype=np.uint16)


def padded_image(pixels: np.ndarray, encoding: str, *, pad: int = 3, big_endian: bool = False) -> Image:
    """An Image whose rows carry `pad` junk bytes, written independently of the code under test."""
    height, width = pixels.shape[:2]
    dtype = pixels.dtype.newbyteorder('>' if big_endian else '<')
    rows = [pixels[r].astype(dtype).tobytes() + b'\xab' * pad for r in range(height)]
    row_bytes = len(rows[0])
    return Image(height=height, width=width, encoding=encoding, is_bigendian=int(big_endian),
                 step=row_bytes, data=b''.join(rows))


@pytest.mark.parametrize(('encoding', 'make'), [
    ('rgb8', lambda: RGB),
    ('bgr8', lambda: RGB[..., ::-1]),
    ('rgba8', lambda: np.concatenate([RGB, np.full((5, 7, 1), 9, np.uint8)], -1)),
    ('bgra8', lambda: np.concatenate([RGB[..., ::-1], np.full((5, 7, 1), 9, np.uint8)], -1)),
])
def test_colour_encodings_with_padded_rows_give_rgb(encoding: str, make) -> None:
    out = image_to_array(padded_image(np.ascontiguousarray(make()), encoding))
    np.testing.assert_array_equal(out, RGB)


def test_mono_encodings_and_endianness() -> None:
    mono8 = RGB[..., 0].copy()
    np.testing.assert_array_equal(image_to_array(padded_image(mono8, 'mono8')), mono8)
    for big in (False, True):
        out = image_to_array(padded_image(MONO16, 'mono16', big_endian=big))
        assert out.dtype == np.uint16
        np.testing.assert_array_equal(out, MONO16)


def test_bad_images_are_named() -> None:
    with pytest.raises(ConversionError, match='unsupported image encoding'):
        image_to_array(Image(height=1, width=1, encoding='yuv422', step=2, data=b'\0\0'))
    truncated = padded_image(RGB, 'rgb8')
    truncated.data = bytes(truncated.data)[:-10]
    with pytest.raises(ConversionError, match='truncated'):
        image_to_array(truncated)
    with pytest.raises(ConversionError, match='step'):
        image_to_array(Image(height=1, width=4, encoding='rgb8', step=4, data=b'\0' * 12))
    longer = padded_image(RGB, 'rgb8')
    longer.data = bytes(longer.data) + b'\0' * 10
    with pytest.raises(ConversionError, match='more than step'):
        image_to_array(longer)


def test_array_to_image_round_trip() -> None:
    msg = array_to_image(RGB, 'rgb8', Header(frame_id='cam'))
    assert (msg.width, msg.height, msg.step, msg.encoding) == (7, 5, 21, 'rgb8')
    np.testing.assert_array_equal(image_to_array(msg), RGB)


def test_depth_images() -> None:
    depth = np.array([[1.5, np.nan], [70.0, np.inf]], np.float32)
    msg = depth_to_image(depth, Header())
    assert msg.encoding == '32FC1' and msg.step == 8
    np.testing.assert_array_equal(np.frombuffer(bytes(msg.data), np.float32).reshape(2, 2), depth)
    with pytest.raises(ConversionError, match='16UC1 holds depth up to 65.535 m; this depth reaches 70.000 m'):
        depth_to_image(depth, Header(), encoding='16UC1')       # 70 m would be written as 0, "none"
    near = np.where(depth == 70.0, 65.535, depth).astype(np.float32)
    mm = depth_to_image(near, Header(), encoding='16UC1')
    np.testing.assert_array_equal(np.frombuffer(bytes(mm.data), np.uint16).reshape(2, 2), [[1500, 0], [65535, 0]])
    np.testing.assert_array_equal(depth_image_to_array(msg), depth)
    np.testing.assert_allclose(depth_image_to_array(mm), [[1.5, np.nan], [65.535, np.nan]])
    padded = padded_image(depth, '32FC1', big_endian=True)
    np.testing.assert_array_equal(depth_image_to_array(padded), depth)
    with pytest.raises(ConversionError, match='not 32FC1 or 16UC1'):
        depth_image_to_array(array_to_image(RGB, 'rgb8', Header()))


def info(p: list[float], width: int = 881, height: int = 400) -> CameraInfo:
    return CameraInfo(width=width, height=height, p=p)


FX, CX, CY, B = 1003.556, 455.689, 197.6634, 0.5446
P_LEFT = [FX, 0, CX, 0, 0, FX, CY, 0, 0, 0, 1, 0]
P_RIGHT = [FX, 0, CX - 4.0, -FX * B, 0, FX, CY, 0, 0, 0, 1, 0]


def test_camera_from_infos() -> None:
    camera = camera_from_infos(info(P_LEFT), info(P_RIGHT), image_size=(881, 400))
    assert camera.baseline == pytest.approx(B) and camera.cx_offset == pytest.approx(4.0)
    with pytest.raises(CalibrationError, match='baseline'):
        camera_from_infos(info(P_LEFT), info([FX, 0, CX, 0, 0, FX, CY, 0, 0, 0, 1, 0]))
    with pytest.raises(CalibrationError, match='left Tx'):
        camera_from_infos(info([FX, 0, CX, 5.0, 0, FX, CY, 0, 0, 0, 1, 0]), info(P_RIGHT))
    with pytest.raises(CalibrationError, match='images are 880x400'):
        camera_from_infos(info(P_LEFT), info(P_RIGHT), image_size=(880, 400))
    with pytest.raises(CalibrationError, match='right is 881x401'):
        camera_from_infos(info(P_LEFT), info(P_RIGHT, height=401))
    with pytest.raises(CalibrationError, match='fx'):
        camera_from_infos(info([0.0] * 12), info(P_RIGHT))


def test_camera_info_of_the_depth_image() -> None:
    camera = StereoCamera(fx=100, fy=90, cx_left=50, cx_right=48, cy=40, baseline=0.3, width=100, height=80)
    msg = camera_info_from_camera(camera, Header(frame_id='left'))
    assert (msg.width, msg.height) == (100, 80)
    assert list(msg.k) == [100, 0, 50, 0, 90, 40, 0, 0, 1]
    assert list(msg.p) == [100, 0, 50, 0, 0, 90, 40, 0, 0, 0, 1, 0]


def read_cloud(msg) -> dict[str, np.ndarray]:
    """Independent PointCloud2 reader: struct over every point at the advertised offsets."""
    endian = '>' if msg.is_bigendian else '<'
    data = bytes(msg.data)
    out: dict[str, list[float]] = {f.name: [] for f in msg.fields}
    assert all(f.datatype == PointField.FLOAT32 and f.count == 1 for f in msg.fields)
    for row in range(msg.height):
        for col in range(msg.width):
            base = row * msg.row_step + col * msg.point_step
            for f in msg.fields:
                out[f.name].append(struct.unpack_from(endian + 'f', data, base + f.offset)[0])
    return {k: np.array(v, np.float32).reshape(msg.height, msg.width) for k, v in out.items()}


def test_pointcloud_layout_and_geometry() -> None:
    camera = StereoCamera(fx=100, fy=80, cx_left=3.5, cx_right=3.5, cy=2.0, baseline=0.3, width=8, height=6)
    depth = np.linspace(2, 30, 48, dtype=np.float32).reshape(6, 8)
    depth[1, 2] = np.nan
    rgb = RNG.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    msg = depth_to_pointcloud(depth, camera, Header(frame_id='left'), rgb=rgb)
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (6, 8, 16, 128)
    assert msg.is_dense is False and len(msg.data) == 6 * 128
    cloud = read_cloud(msg)
    np.testing.assert_array_equal(cloud['z'], depth)
    cols, rows = np.meshgrid(np.arange(8), np.arange(6))
    np.testing.assert_allclose(cloud['x'], (cols - 3.5) * depth / 100, rtol=1e-6)
    np.testing.assert_allclose(cloud['y'], (rows - 2.0) * depth / 80, rtol=1e-6)
    packed = cloud['rgb'].view(np.uint8).reshape(6, 8, 4)          # bytes b, g, r, 0
    np.testing.assert_array_equal(packed[..., :3], rgb[..., ::-1])
    decimated = depth_to_pointcloud(depth, camera, Header(), stride=2, max_depth=20.0)
    small = read_cloud(decimated)
    assert (decimated.height, decimated.width, decimated.point_step) == (3, 4, 12)
    expected = np.where(depth[::2, ::2] <= 20.0, depth[::2, ::2], np.nan)
    np.testing.assert_array_equal(small['z'], expected)


def test_disparity_image() -> None:
    camera = StereoCamera(fx=100, fy=100, cx_left=10, cx_right=8, cy=5, baseline=0.5, width=3, height=1)
    msg = depth_to_disparity_image(np.array([[5.0, np.nan, 25.0]], np.float32), camera, Header(),
                                   min_depth=1.0, max_depth=50.0)
    values = np.frombuffer(bytes(msg.image.data), np.float32)
    assert msg.f == 100 and msg.t == 0.5
    # The message's own definition: Z = f T / d, whatever the principal points (cx_l != cx_r here).
    assert msg.min_disparity == pytest.approx(1.0) and msg.max_disparity == pytest.approx(50.0)
    np.testing.assert_allclose(values, [10.0, msg.min_disparity - 1, 2.0])
    np.testing.assert_allclose(msg.f * msg.t / values[[0, 2]], [5.0, 25.0])


def test_compressed_images_round_trip() -> None:
    from sensor_msgs.msg import CompressedImage

    from ddl_ros.conversions import array_to_compressed, compressed_to_array
    from ddl_ros.errors import ConversionError
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (12, 20, 3), dtype=np.uint8)
    msg = array_to_compressed(rgb, Header(), fmt='png')
    assert 'png' in msg.format
    np.testing.assert_array_equal(compressed_to_array(msg), rgb)        # lossless, RGB order kept
    smooth = np.repeat(np.linspace(0, 255, 20, dtype=np.uint8)[None, :, None], 12, 0).repeat(3, 2)
    jpeg = compressed_to_array(array_to_compressed(smooth, Header(), fmt='jpeg'))
    assert np.abs(jpeg.astype(int) - smooth).max() < 8
    with pytest.raises(ConversionError, match='does not decode'):
        compressed_to_array(CompressedImage(format='jpeg', data=b'not an image'))


def test_non_finite_intrinsics_are_rejected() -> None:
    from ddl_ros.errors import CalibrationError
    camera = StereoCamera(fx=100, fy=100, cx_left=10, cx_right=10, cy=5, baseline=0.5, width=20, height=10)
    left, right = camera_info_from_camera(camera, Header()), camera_info_from_camera(camera, Header())
    right.p = [float(v) for v in camera.projection_right().reshape(-1)]
    assert camera_from_infos(left, right).baseline == pytest.approx(0.5)
    left.k[0] = float('nan')
    with pytest.raises(CalibrationError, match='non-finite'):
        camera_from_infos(left, right)


def test_cloud_colours_from_mono_16_bit_and_other_sizes() -> None:
    camera = StereoCamera(fx=10, fy=10, cx_left=1, cx_right=1, cy=1, baseline=0.1, width=4, height=2)
    mono16 = np.full((2, 4), 0x8040, np.uint16)
    np.testing.assert_array_equal(cloud_colours(mono16, camera), np.full((2, 4, 3), 0x80, np.uint8))
    rgb = np.zeros((4, 8, 3), np.uint8)
    rgb[:, :4] = (200, 100, 50)                  # left half coloured, at twice the depth's size
    colours = cloud_colours(rgb, camera)
    assert colours.shape == (2, 4, 3) and colours.dtype == np.uint8
    np.testing.assert_array_equal(colours[:, :2], np.broadcast_to((200, 100, 50), (2, 2, 3)))
    assert (colours[:, 2:] == 0).all()


def test_stamps_round_trip_through_builtin_time() -> None:
    from ddl_ros.conversions import stamp_msg, stamp_ns
    message = stamp_msg(1_700_000_123_456_789_012)
    assert (message.sec, message.nanosec) == (1_700_000_123, 456_789_012)
    assert stamp_ns(message) == 1_700_000_123_456_789_012


@pytest.mark.parametrize('big_endian', [False, True])
def test_pointcloud_to_xyz_reads_any_layout(big_endian: bool) -> None:
    from sensor_msgs.msg import PointCloud2

    from ddl_ros.conversions import pointcloud_to_xyz
    points = RNG.normal(size=(5, 3))
    order = '>' if big_endian else '<'
    # x as float64 at offset 0, an intensity float32 at 8, z float32 at 12, y float64 at 16; 4 junk bytes.
    data = b''.join(struct.pack(f'{order}dffd', x, 7.0, z, y) + b'\x00' * 4 for x, y, z in points)
    fields = [PointField(name='x', offset=0, datatype=PointField.FLOAT64, count=1),
              PointField(name='intensity', offset=8, datatype=PointField.FLOAT32, count=1),
              PointField(name='z', offset=12, datatype=PointField.FLOAT32, count=1),
              PointField(name='y', offset=16, datatype=PointField.FLOAT64, count=1)]
    msg = PointCloud2(height=1, width=5, fields=fields, is_bigendian=big_endian, point_step=28, row_step=140, data=data)
    np.testing.assert_allclose(pointcloud_to_xyz(msg), points, rtol=1e-6)
    organised = depth_to_pointcloud(np.full((2, 3), 4.0, np.float32), StereoCamera(
        fx=10, fy=10, cx_left=1, cx_right=1, cy=1, baseline=0.1, width=3, height=2), Header())
    np.testing.assert_allclose(pointcloud_to_xyz(organised)[:, 2], 4.0)
    with pytest.raises(ConversionError, match='no y field'):
        pointcloud_to_xyz(PointCloud2(height=1, width=5, fields=fields[:1] + fields[2:3], point_step=28,
                                      row_step=140, data=data))
    with pytest.raises(ConversionError, match='expected row_step'):
        pointcloud_to_xyz(PointCloud2(height=1, width=5, fields=fields, point_step=28, row_step=140, data=data[:-1]))

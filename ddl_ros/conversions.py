"""sensor_msgs / stereo_msgs <-> numpy, as pure functions (no node, no graph).

Images honour ``step`` (row padding) and ``is_bigendian``; outputs follow REP 117/118 (32FC1 metres,
NaN = no estimate; optional 16UC1 millimetres, 0 = no estimate).
"""
from __future__ import annotations

import sys
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.time import Time
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2, PointField
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage

from ddl_core.geometry import StereoCamera, depth_to_disparity
from ddl_ros.errors import CalibrationError, ConversionError

__all__ = [
    'MAX_16UC1_DEPTH',
    'SUPPORTED_ENCODINGS',
    'array_to_image',
    'cloud_colours',
    'stamp_msg',
    'stamp_ns',
    'camera_from_infos',
    'camera_info_from_camera',
    'depth_to_disparity_image',
    'depth_to_image',
    'depth_image_to_array',
    'depth_to_pointcloud',
    'array_to_compressed',
    'compressed_to_array',
    'image_to_array',
    'pointcloud_to_xyz',
    'to_rgb8',
]

# encoding -> (channels, dtype, channel order of the returned RGB: indices into the source)
_ENCODINGS: dict[str, tuple[int, type[np.generic], tuple[int, ...] | None]] = {
    'mono8': (1, np.uint8, None),
    'mono16': (1, np.uint16, None),
    'rgb8': (3, np.uint8, (0, 1, 2)),
    'bgr8': (3, np.uint8, (2, 1, 0)),
    'rgba8': (4, np.uint8, (0, 1, 2)),
    'bgra8': (4, np.uint8, (2, 1, 0)),
}
SUPPORTED_ENCODINGS = tuple(_ENCODINGS)
#: m: the farthest depth a 16UC1 (uint16 millimetres) depth image holds.
MAX_16UC1_DEPTH = 65.535
_NATIVE_BIG_ENDIAN = sys.byteorder == 'big'


def _pixels(msg: Image, channels: int, dtype: type[np.generic]) -> npt.NDArray[Any]:
    """(H, W, C) native-endian pixels of an Image, honouring step (row padding) and is_bigendian."""
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ConversionError(f'image has zero size ({width}x{height})')
    item = np.dtype(dtype).itemsize
    row_bytes = width * channels * item
    if step < row_bytes:
        raise ConversionError(f'image step {step} is smaller than one row ({width} px x {channels * item} B = {row_bytes} B)')
    data = msg.data
    size = len(data)
    if size < step * height:
        raise ConversionError(f'image data is truncated: {size} bytes, need step*height = {step * height}')
    if size > step * height:
        raise ConversionError(f'image data is {size} bytes, more than step*height = {step * height} '
                              '(wrong width, height or step?)')
    buffer = np.frombuffer(bytes(data) if not isinstance(data, (bytes, bytearray, memoryview)) else data,
                           dtype=np.uint8, count=step * height)
    rows = buffer.reshape(height, step)[:, :row_bytes]
    wire = np.dtype(dtype).newbyteorder('>' if msg.is_bigendian else '<')
    return np.ascontiguousarray(rows).view(wire).reshape(height, width, channels).astype(dtype, copy=False)


def depth_image_to_array(msg: Image) -> npt.NDArray[np.float32]:
    """A depth Image -> (H, W) float32 metres: 32FC1 as is, 16UC1 millimetres with 0 -> NaN."""
    if msg.encoding == '32FC1':
        return np.ascontiguousarray(_pixels(msg, 1, np.float32)[:, :, 0])
    if msg.encoding == '16UC1':
        millimetres = _pixels(msg, 1, np.uint16)[:, :, 0]
        return np.where(millimetres > 0, millimetres.astype(np.float32) / 1000.0, np.float32(np.nan))
    raise ConversionError(f'depth encoding {msg.encoding!r} is not 32FC1 or 16UC1')


def image_to_array(msg: Image) -> npt.NDArray[np.generic]:
    """Image -> (H, W, 3) RGB uint8 for colour encodings, (H, W) uint8/uint16 for mono.

    Raises ConversionError naming the problem: unsupported encoding, zero size, ``step`` smaller than
    a row, or ``data`` shorter than ``step * height``.
    """
    encoding = msg.encoding.lower()
    if encoding not in _ENCODINGS:
        raise ConversionError(
            f'unsupported image encoding {msg.encoding!r}; supported: {", ".join(SUPPORTED_ENCODINGS)}')
    channels, dtype, order = _ENCODINGS[encoding]
    pixels = _pixels(msg, channels, dtype)
    if order is None:
        return np.ascontiguousarray(pixels[:, :, 0])
    return np.ascontiguousarray(pixels[:, :, list(order)])


def compressed_to_array(msg: CompressedImage) -> npt.NDArray[np.generic]:
    """CompressedImage (JPEG/PNG, as image_transport's compressed plugin writes) -> (H, W, 3) RGB or
    (H, W) mono, like ``image_to_array``. Raises ConversionError when the data does not decode."""
    data = np.frombuffer(bytes(msg.data), np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise ConversionError(f'compressed image ({msg.format or "no format"}, {data.size} bytes) does not decode')
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB
        image = cv2.cvtColor(image, code)
    return np.ascontiguousarray(image)


def array_to_compressed(array: npt.NDArray[np.generic], header: Header, *, fmt: str = 'png') -> CompressedImage:
    """(H, W, 3) RGB uint8 or (H, W) mono -> CompressedImage ('png' lossless or 'jpeg')."""
    if fmt not in ('png', 'jpeg'):
        raise ConversionError(f"compressed format must be 'png' or 'jpeg', got {fmt!r}")
    image: npt.NDArray[Any] = np.ascontiguousarray(array)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, encoded = cv2.imencode('.png' if fmt == 'png' else '.jpg', image)
    if not ok:
        raise ConversionError(f'cannot encode a {array.shape} {array.dtype} image as {fmt}')
    encoding = 'rgb8' if array.ndim == 3 else ('mono16' if array.dtype == np.uint16 else 'mono8')
    msg = CompressedImage(header=header, format=f'{encoding}; {fmt} compressed {"bgr8" if array.ndim == 3 else encoding}')
    msg.data = encoded.tobytes()
    return msg


def to_rgb8(image: npt.NDArray[np.generic]) -> npt.NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB of an ``image_to_array`` result: mono repeated, 16-bit reduced to 8."""
    if image.dtype == np.uint16:
        image = (image.astype(np.uint16) // 256).astype(np.uint8)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    return np.ascontiguousarray(image, dtype=np.uint8)


def array_to_image(array: npt.NDArray[np.generic], encoding: str, header: Header) -> Image:
    """(H, W[, C]) array -> Image with ``encoding`` (no row padding, native byte order)."""
    values = np.ascontiguousarray(array)
    msg = Image(header=header, height=int(values.shape[0]), width=int(values.shape[1]),
                encoding=encoding, is_bigendian=int(_NATIVE_BIG_ENDIAN and values.dtype.itemsize > 1))
    msg.step = int(values.strides[0])
    msg.data = values.tobytes()     # bytes: fast (a numpy array assigned directly is very slow)
    return msg


def depth_to_image(depth: npt.NDArray[np.float32], header: Header, *, encoding: str = '32FC1') -> Image:
    """Depth in metres -> 32FC1 (NaN = no estimate) or 16UC1 millimetres (0 = no estimate)."""
    if encoding == '32FC1':
        return array_to_image(depth.astype(np.float32, copy=False), '32FC1', header)
    if encoding == '16UC1':
        with np.errstate(invalid='ignore'):
            millimetres = np.round(depth * 1000.0)
            if np.any(np.isfinite(millimetres) & (millimetres > 65535)):   # would read as 0, "none"
                raise ConversionError(f'16UC1 holds depth up to {MAX_16UC1_DEPTH} m; this depth reaches '
                                      f'{float(np.max(depth[np.isfinite(depth)])):.3f} m (use 32FC1)')
            valid = np.isfinite(millimetres) & (millimetres > 0)
        return array_to_image(np.where(valid, millimetres, 0).astype(np.uint16), '16UC1', header)
    raise ConversionError(f"depth encoding must be '32FC1' or '16UC1', got {encoding!r}")


def _size(info: CameraInfo) -> tuple[int, int]:
    return int(info.width), int(info.height)


def camera_from_infos(left: CameraInfo, right: CameraInfo, *,
                      image_size: tuple[int, int] | None = None) -> StereoCamera:
    """StereoCamera from the rectified pair's CameraInfo (B = -P_r[3] / P_r[0], cx offset kept).

    ``image_size`` (width, height) of the images, checked against both infos. Raises
    CalibrationError naming the wrong value.
    """
    if _size(left) != _size(right):
        raise CalibrationError(f'left CameraInfo is {left.width}x{left.height} but right is {right.width}x{right.height}')
    if image_size is not None and _size(left) != tuple(image_size):
        raise CalibrationError(
            f'images are {image_size[0]}x{image_size[1]} but CameraInfo says {left.width}x{left.height}')
    if left.width == 0 or left.height == 0:
        raise CalibrationError('CameraInfo width/height are 0 (uncalibrated camera?)')
    for side, info in (('left', left), ('right', right)):
        if not np.all(np.isfinite(np.asarray(info.k, dtype=np.float64))):
            raise CalibrationError(f'{side} CameraInfo.K has non-finite entries: {list(info.k)}')
    try:
        return StereoCamera.from_projection(np.asarray(left.p, dtype=np.float64),
                                            np.asarray(right.p, dtype=np.float64),
                                            width=int(left.width), height=int(left.height))
    except ValueError as error:
        raise CalibrationError(str(error)) from error


def camera_info_from_camera(camera: StereoCamera, header: Header) -> CameraInfo:
    """CameraInfo of the left rectified camera at ``camera``'s resolution (for the depth image)."""
    info = CameraInfo(header=header, width=camera.width, height=camera.height,
                      distortion_model='plumb_bob')
    info.d = [0.0] * 5
    info.k = [camera.fx, 0.0, camera.cx_left, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.p = [float(v) for v in camera.projection_left().reshape(-1)]
    return info


_FLOAT32 = PointField.FLOAT32


def stamp_ns(stamp: TimeMsg) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds (rclpy's Time arithmetic)."""
    return Time.from_msg(stamp).nanoseconds


def stamp_msg(nanoseconds: int) -> TimeMsg:
    """Integer nanoseconds as a ``builtin_interfaces/Time``."""
    return Time(nanoseconds=int(nanoseconds)).to_msg()


def cloud_colours(image: npt.NDArray[Any], camera: StereoCamera) -> npt.NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB for ``depth_to_pointcloud``: mono repeated, 16-bit scaled down, resized
    (area) to ``camera``'s size when the depth came at another resolution."""
    colour = image if image.ndim == 3 else np.repeat(image[..., None], 3, 2)
    if colour.dtype != np.uint8:
        colour = (colour.astype(np.uint16) >> 8).astype(np.uint8)
    if colour.shape[:2] != (camera.height, camera.width):
        colour = cv2.resize(np.ascontiguousarray(colour), (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    return np.asarray(colour, dtype=np.uint8)


def depth_to_pointcloud(depth: npt.NDArray[np.float32], camera: StereoCamera, header: Header, *,
                        rgb: npt.NDArray[np.uint8] | None = None, stride: int = 1,
                        max_depth: float | None = None) -> PointCloud2:
    """Organised PointCloud2 (x, y, z [, rgb]) in the left optical frame; NaN for no point.

    ``stride`` keeps every stride-th row and column; ``max_depth`` drops farther points. rgb is
    packed as a FLOAT32 field whose bytes are (b, g, r, 0) on a little-endian machine (PCL style).
    """
    if stride < 1:
        raise ConversionError(f'stride must be >= 1, got {stride}')
    if depth.shape != (camera.height, camera.width):
        raise ConversionError(f'depth {depth.shape} does not match the camera ({camera.height}, {camera.width})')
    z = depth[::stride, ::stride].astype(np.float32)
    rows = np.arange(0, camera.height, stride, dtype=np.float32)[:, None]
    cols = np.arange(0, camera.width, stride, dtype=np.float32)[None, :]
    if max_depth is not None:
        z = np.where(z <= max_depth, z, np.float32(np.nan))
    x = (cols - np.float32(camera.cx_left)) * z / np.float32(camera.fx)
    y = (rows - np.float32(camera.cy)) * z / np.float32(camera.fy)
    height, width = z.shape
    fields = [PointField(name=name, offset=4 * i, datatype=_FLOAT32, count=1) for i, name in enumerate('xyz')]
    columns = [x, y, z]
    if rgb is not None:
        colours = rgb[::stride, ::stride]
        if colours.shape[:2] != z.shape:
            raise ConversionError(f'rgb image {rgb.shape} does not match depth {depth.shape}')
        packed = np.zeros((height, width, 4), dtype=np.uint8)
        packed[..., 0], packed[..., 1], packed[..., 2] = colours[..., 2], colours[..., 1], colours[..., 0]
        columns.append(packed.view(np.float32)[..., 0])
        fields.append(PointField(name='rgb', offset=12, datatype=_FLOAT32, count=1))
    points = np.stack(columns, axis=-1).astype(np.float32, copy=False)
    msg = PointCloud2(header=header, height=height, width=width, fields=fields,
                      is_bigendian=_NATIVE_BIG_ENDIAN, point_step=4 * len(columns))
    msg.row_step = msg.point_step * width
    msg.is_dense = bool(np.isfinite(z).all())
    msg.data = np.ascontiguousarray(points).tobytes()
    return msg


_POINT_TYPES = {PointField.FLOAT32: np.float32, PointField.FLOAT64: np.float64}


def pointcloud_to_xyz(msg: PointCloud2) -> npt.NDArray[np.float32]:
    """(N, 3) x, y, z of a PointCloud2 (organised or not; FLOAT32 or FLOAT64 fields, either endianness).

    Raises ConversionError for a cloud without float x, y, z fields or whose data does not match
    its declared size.
    """
    fields = {field.name: field for field in msg.fields}
    missing = [name for name in 'xyz' if name not in fields]
    if missing:
        raise ConversionError(f'point cloud has no {", ".join(missing)} field (fields: '
                              f'{", ".join(fields) or "none"})')
    count = int(msg.width) * int(msg.height)
    step, row_step = int(msg.point_step), int(msg.row_step)
    if row_step < int(msg.width) * step or len(msg.data) != row_step * int(msg.height):
        raise ConversionError(f'point cloud data is {len(msg.data)} bytes, expected row_step * height = '
                              f'{row_step * int(msg.height)} with row_step >= width * point_step')
    rows = np.frombuffer(bytes(msg.data), np.uint8).reshape(int(msg.height), row_step)[:, :int(msg.width) * step]
    points = np.ascontiguousarray(rows).reshape(count, step)
    columns = []
    for name in 'xyz':
        field = fields[name]
        kind = _POINT_TYPES.get(field.datatype)
        if kind is None:
            raise ConversionError(f'point cloud field {name} has datatype {field.datatype}, not FLOAT32 or FLOAT64')
        size = np.dtype(kind).itemsize
        if field.offset + size > step:
            raise ConversionError(f'point cloud field {name} at offset {field.offset} lies outside point_step {step}')
        wire = np.dtype(kind).newbyteorder('>' if msg.is_bigendian else '<')
        columns.append(np.ascontiguousarray(points[:, field.offset:field.offset + size]).view(wire)[:, 0])
    return np.stack(columns, axis=1).astype(np.float32)


def depth_to_disparity_image(depth: npt.NDArray[np.float32], camera: StereoCamera, header: Header, *,
                             min_depth: float, max_depth: float) -> DisparityImage:
    """stereo_msgs/DisparityImage: the message defines Z = f T / d, so d = f B / Z, which is
    x_left - x_right - (cx_left - cx_right) (stereo_image_proc subtracts the principal-point offset
    the same way); invalid pixels are min_disparity - 1 (below the valid range)."""
    min_disparity = float(depth_to_disparity(max_depth, camera.focal_baseline))
    max_disparity = float(depth_to_disparity(min_depth, camera.focal_baseline))
    disparity = depth_to_disparity(depth, camera.focal_baseline)       # without the cx offset (Z = f T / d)
    disparity = np.where(np.isfinite(disparity), disparity, min_disparity - 1.0).astype(np.float32)
    msg = DisparityImage(header=header, f=float(camera.fx), t=float(camera.baseline),
                         min_disparity=min_disparity, max_disparity=max_disparity, delta_d=1.0 / 16.0)
    msg.image = array_to_image(disparity, '32FC1', header)
    msg.valid_window.x_offset = 0
    msg.valid_window.y_offset = 0
    msg.valid_window.width = camera.width
    msg.valid_window.height = camera.height
    return msg

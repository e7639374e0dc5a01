"""Rectified stereo camera geometry as pure functions of calibration (no ROS, no torch).

Conventions (ROS / REP 103, 118): the left camera's optical frame is the reference, x right, y down,
z forward; depth is metres along z. For a rectified pair the right projection matrix carries
``P_r[0, 3] = -fx * B``; principal points may differ between the two cameras, so

    disparity = x_left - x_right = fx * B / Z + (cx_left - cx_right).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

__all__ = [
    'StereoCamera',
    'range_problem',
    'backproject',
    'disparity_to_depth',
    'depth_to_disparity',
]


FloatArray = npt.NDArray[np.floating]

#: Left-camera Tx tolerance in pixel*metre units (rectification writes an exact 0).
_TX_TOLERANCE = 1e-6


@dataclass(frozen=True)
class StereoCamera:
    """A rectified stereo camera. Lengths in metres, intrinsics in pixels."""

    fx: float
    fy: float
    cx_left: float
    cx_right: float
    cy: float
    baseline: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ('fx', 'fy', 'baseline'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f'StereoCamera: {name} must be finite and > 0, got {value!r}')
        for name in ('cx_left', 'cx_right', 'cy'):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f'StereoCamera: {name} must be finite, got {getattr(self, name)!r}')
        for name in ('width', 'height'):
            value = getattr(self, name)
            if int(value) != value or value <= 0:
                raise ValueError(f'StereoCamera: {name} must be a positive integer, got {value!r}')

    @classmethod
    def from_projection(
        cls,
        projection_left: npt.ArrayLike,
        projection_right: npt.ArrayLike,
        *,
        width: int,
        height: int,
    ) -> StereoCamera:
        """Build from the rectified 3x4 projection matrices (CameraInfo.P, row-major).

        Raises ValueError naming the offending value: left Tx != 0, fx <= 0, baseline <= 0,
        left/right focal lengths or cy that disagree (not a rectified pair).
        """
        p_left = np.asarray(projection_left, dtype=np.float64).reshape(-1)
        p_right = np.asarray(projection_right, dtype=np.float64).reshape(-1)
        for side, p in (('left', p_left), ('right', p_right)):
            if p.size != 12:
                raise ValueError(f'{side} projection matrix must have 12 entries, got {p.size}')
            if not np.all(np.isfinite(p)):
                raise ValueError(f'{side} projection matrix has non-finite entries: {p.tolist()}')
        p_left, p_right = p_left.reshape(3, 4), p_right.reshape(3, 4)  # type: ignore[assignment]
        fx = float(p_left[0, 0])
        if fx <= 0:
            raise ValueError(f'left fx = P[0,0] must be > 0, got {fx}')
        if abs(p_left[0, 3]) > _TX_TOLERANCE * max(1.0, fx):
            raise ValueError(
                f'left Tx = P[0,3] must be 0 for the reference camera, got {p_left[0, 3]}')
        fx_right = float(p_right[0, 0])
        if fx_right <= 0:
            raise ValueError(f'right fx = P[0,0] must be > 0, got {fx_right}')
        if not np.isclose(fx, fx_right, rtol=1e-6):
            raise ValueError(f'left fx {fx} and right fx {fx_right} differ: not a rectified pair')
        if not np.isclose(p_left[1, 2], p_right[1, 2], rtol=0, atol=1e-3):
            raise ValueError(
                f'left cy {p_left[1, 2]} and right cy {p_right[1, 2]} differ: not a rectified pair')
        baseline = -float(p_right[0, 3]) / fx_right
        if baseline <= 0:
            raise ValueError(
                f'baseline = -P_right[0,3]/P_right[0,0] must be > 0, got {baseline} '
                f'(P_right[0,3] = {p_right[0, 3]})')
        return cls(
            fx=fx, fy=float(p_left[1, 1]), cx_left=float(p_left[0, 2]),
            cx_right=float(p_right[0, 2]), cy=float(p_left[1, 2]), baseline=baseline,
            width=int(width), height=int(height))

    # --- derived quantities -----------------------------------------------------------------
    @property
    def focal_baseline(self) -> float:
        """fx * B in pixel*metres: disparity (px, without the cx offset) times depth (m)."""
        return self.fx * self.baseline

    @property
    def cx_offset(self) -> float:
        """cx_left - cx_right in pixels, added to every disparity."""
        return self.cx_left - self.cx_right

    def projection_left(self) -> FloatArray:
        """The left 3x4 projection matrix (Tx = 0)."""
        return np.array([[self.fx, 0.0, self.cx_left, 0.0],
                         [0.0, self.fy, self.cy, 0.0],
                         [0.0, 0.0, 1.0, 0.0]])

    def projection_right(self) -> FloatArray:
        """The right 3x4 projection matrix (Tx = -fx * B)."""
        return np.array([[self.fx, 0.0, self.cx_right, -self.fx * self.baseline],
                         [0.0, self.fy, self.cy, 0.0],
                         [0.0, 0.0, 1.0, 0.0]])

    def depth_to_disparity(self, depth: npt.ArrayLike) -> FloatArray:
        """x_left - x_right for depth in metres (NaN stays NaN, +inf gives the cx offset)."""
        return depth_to_disparity(depth, self.focal_baseline, self.cx_offset)

    def disparity_to_depth(self, disparity: npt.ArrayLike) -> FloatArray:
        """Depth in metres; NaN where the disparity implies no point in front of the camera."""
        return disparity_to_depth(disparity, self.focal_baseline, self.cx_offset)

    def scaled(self, sx: float, sy: float) -> StereoCamera:
        """The camera of the image resized by (sx, sy), e.g. with cv2.resize.

        Pixel centres map as u' = (u + 0.5) * sx - 0.5 (the cv2.resize convention), so principal
        points move by that rule; fx, fy scale by sx, sy; the cx offset and therefore every
        disparity scale by exactly sx; depth is unchanged. The new size is the rounded product.
        """
        if not (sx > 0 and sy > 0 and np.isfinite(sx) and np.isfinite(sy)):
            raise ValueError(f'scale factors must be finite and > 0, got sx={sx}, sy={sy}')
        return replace(
            self,
            fx=self.fx * sx, fy=self.fy * sy,
            cx_left=(self.cx_left + 0.5) * sx - 0.5,
            cx_right=(self.cx_right + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            width=max(1, int(round(self.width * sx))),
            height=max(1, int(round(self.height * sy))))

    def resized(self, width: int, height: int) -> StereoCamera:
        """The camera of the image resized to exactly width x height pixels."""
        scaled = self.scaled(width / self.width, height / self.height)
        return replace(scaled, width=int(width), height=int(height))

    def backproject(self, depth: npt.ArrayLike) -> FloatArray:
        """(H, W) depth in metres -> (H, W, 3) points in the left optical frame."""
        return backproject(depth, fx=self.fx, fy=self.fy, cx=self.cx_left, cy=self.cy)


def depth_to_disparity(
    depth: npt.ArrayLike, focal_baseline: float, cx_offset: float = 0.0,
) -> FloatArray:
    """disparity = fB / Z + (cx_left - cx_right)."""
    depth_array = np.asarray(depth, dtype=np.float64)
    with np.errstate(divide='ignore', invalid='ignore'):
        return focal_baseline / depth_array + cx_offset


def disparity_to_depth(
    disparity: npt.ArrayLike, focal_baseline: float, cx_offset: float = 0.0,
) -> FloatArray:
    """Z = fB / (disparity - cx_offset); NaN where that is not a positive number."""
    shifted = np.asarray(disparity, dtype=np.float64) - cx_offset
    with np.errstate(divide='ignore', invalid='ignore'):
        depth = focal_baseline / shifted
    return np.where(shifted > 0, depth, np.nan)


def backproject(
    depth: npt.ArrayLike, *, fx: float, fy: float, cx: float, cy: float,
) -> FloatArray:
    """(H, W) depth -> (H, W, 3) points: X = (u - cx) Z / fx, Y = (v - cy) Z / fy, Z."""
    z = np.asarray(depth, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f'depth must be 2-D (H, W), got shape {z.shape}')
    rows, cols = np.indices(z.shape, dtype=np.float64)
    return np.stack(((cols - cx) * z / fx, (rows - cy) * z / fy, z), axis=-1)


def range_problem(camera: StereoCamera, *, min_depth: float, max_depth: float) -> str | None:
    """Why ``camera`` cannot resolve depths in [min_depth, max_depth] (a sentence), or None.

    Implausible calibration (a baseline in millimetres where metres were meant, a wrong focal length)
    otherwise yields confident nonsense. The range must span at least one pixel of disparity, and
    its near end must match inside the right image (disparity below the image width).
    """
    near, far = camera.focal_baseline / min_depth, camera.focal_baseline / max_depth
    implied = f'f*B = {camera.fx:g} px * {camera.baseline:g} m = {camera.focal_baseline:.4g} px*m'
    if near - far < 1.0:
        return (f'{implied} gives {near - far:.3g} px of disparity over {min_depth:g}-{max_depth:g} m '
                '(less than one pixel): check the baseline and focal length in CameraInfo.P')
    if far + camera.cx_offset >= camera.width:
        return (f'{implied} puts even {max_depth:g} m at {far + camera.cx_offset:.4g} px of disparity, beyond the '
                f'image width {camera.width}: check the baseline and focal length in CameraInfo.P')
    return None

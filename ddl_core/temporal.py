"""Depth over time: each new set fused with the last ones, warped by the camera's motion, by uncertainty.

A per-pixel filter in the image, after the post-processing (REMODE's idea, Pizzoli et al. 2014,
without its mixture model): the previous fused depth is forward-warped into the new view
(z-buffered; a pixel nothing lands on stays without history), its uncertainty grows with the
motion, and each pixel is fused with the new measurement by inverse variance in inverse depth
(where stereo's noise is Gaussian: a disparity error) when the two agree within ``gate`` sigmas.
Where they disagree (a moving object, a disocclusion) the new measurement is taken and that
pixel's history restarts. Where the new set has no depth, there is none: history never fills a
hole, so a sky stays unknown. ``max_frames`` caps how much history counts (ZED's
``depth_stabilization`` as a frame count): the history weighs at most ``max_frames - 1`` times the
new set, so an old value cannot outweigh what the camera sees now without end.

    fusion = TemporalFusion(max_frames=10)
    depth, sigma = fusion.update(result.depth, result.scale_uncertainty, camera, motion)

``Motion`` is the new camera's pose relative to the previous one (both optical frames: x right,
y down, z forward); ``Motion.between`` makes it from two world poses (4x4, world from camera).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ddl_core.geometry import StereoCamera

__all__ = ['FusedDepth', 'Motion', 'TemporalFusion', 'fuse_inverse_depth', 'warp_depth']

FloatMap = npt.NDArray[np.float32]


@dataclass(frozen=True)
class Motion:
    """x_new = rotation @ x_previous + translation (metres), points in the two cameras' optical frames."""

    rotation: npt.NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    translation: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        rotation = np.asarray(self.rotation, np.float64)
        translation = np.asarray(self.translation, np.float64).reshape(-1)
        if rotation.shape != (3, 3) or translation.shape != (3,):
            raise ValueError(f'rotation must be 3x3 and translation 3 values, got {rotation.shape}, {translation.shape}')
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6):
            raise ValueError('rotation is not orthonormal')
        object.__setattr__(self, 'rotation', rotation)
        object.__setattr__(self, 'translation', translation)

    @classmethod
    def between(cls, previous_pose: npt.ArrayLike, new_pose: npt.ArrayLike) -> Motion:
        """From two 4x4 world-from-camera poses: the new camera's view of the previous one's points."""
        previous, new = np.asarray(previous_pose, np.float64), np.asarray(new_pose, np.float64)
        relative = np.linalg.inv(new) @ previous          # new-camera-from-previous-camera
        return cls(rotation=relative[:3, :3], translation=relative[:3, 3])

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.translation))


def warp_depth(depth: npt.ArrayLike, sigma: npt.ArrayLike, camera: StereoCamera,
               motion: Motion) -> tuple[FloatMap, FloatMap]:
    """(depth, sigma) of the previous view seen from the new one: each pixel with a finite depth and
    sigma moved to where the motion puts it (rounded to the nearest pixel; where several land, the
    nearest wins). Pixels nothing lands on are NaN (depth) and inf (sigma). The sigma moves with its
    pixel, unchanged: the motion's own uncertainty is the caller's (``TemporalFusion``)."""
    z = np.asarray(depth, np.float32)
    s = np.asarray(sigma, np.float32)
    height, width = z.shape
    source = np.flatnonzero(np.isfinite(z).ravel() & np.isfinite(s).ravel() & (z.ravel() > 0))
    warped_depth = np.full(height * width, np.nan, np.float32)
    warped_sigma = np.full(height * width, np.inf, np.float32)
    if source.size:
        rows, columns = np.divmod(source, width)
        zs = z.ravel()[source]
        x = (columns.astype(np.float32) - np.float32(camera.cx_left)) * zs / np.float32(camera.fx)
        y = (rows.astype(np.float32) - np.float32(camera.cy)) * zs / np.float32(camera.fy)
        r, t = motion.rotation.astype(np.float32), motion.translation.astype(np.float32)
        moved_x = r[0, 0] * x + r[0, 1] * y + r[0, 2] * zs + t[0]
        moved_y = r[1, 0] * x + r[1, 1] * y + r[1, 2] * zs + t[1]
        moved_z = r[2, 0] * x + r[2, 1] * y + r[2, 2] * zs + t[2]
        ahead = moved_z > 1e-6
        with np.errstate(divide='ignore', invalid='ignore'):
            u = np.rint(moved_x * np.float32(camera.fx) / moved_z + np.float32(camera.cx_left))
            v = np.rint(moved_y * np.float32(camera.fy) / moved_z + np.float32(camera.cy))
        inside = ahead & (u >= 0) & (u < width) & (v >= 0) & (v < height)
        target = v[inside].astype(np.intp) * width + u[inside].astype(np.intp)
        new_z = moved_z[inside]
        # z-buffer: the nearest per target pixel (ties: one of them).
        nearest = np.full(height * width, np.inf, np.float32)
        np.minimum.at(nearest, target, new_z)
        winner = new_z == nearest[target]
        warped_depth[target[winner]] = new_z[winner]
        warped_sigma[target[winner]] = s.ravel()[source][inside][winner]
    return warped_depth.reshape(height, width), warped_sigma.reshape(height, width)


def _fuse(depth_a: npt.NDArray[np.float32], sigma_a: npt.NDArray[np.float32], depth_b: npt.NDArray[np.float32],
          sigma_b: npt.NDArray[np.float32], gate_sigma_b: npt.NDArray[np.float32], *,
          gate: float) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.bool_],
                                npt.NDArray[np.bool_]]:
    """1-D: (depth, sigma, fused, agree) of a fused with b in inverse depth by inverse variance
    where the two agree within ``gate`` sigmas (b's sigma for the gate: ``gate_sigma_b``) and b has
    a weight (a finite ``sigma_b``); a's elsewhere. ``agree``: the gate's verdict alone."""
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        q_a, q_b = 1.0 / depth_a, 1.0 / depth_b
        s_a, s_b = sigma_a * q_a * q_a, sigma_b * q_b * q_b           # d(1/Z) = dZ / Z^2
        s_gate = gate_sigma_b * q_b * q_b
        agree = np.abs(q_a - q_b) <= gate * np.sqrt(s_a * s_a + s_gate * s_gate)
        fused = agree & np.isfinite(s_b) & (s_b > 0) & (s_a > 0)
        w_a, w_b = 1.0 / (s_a * s_a), 1.0 / (s_b * s_b)
        q = (q_a * w_a + q_b * w_b) / (w_a + w_b)
        depth = np.where(fused, 1.0 / q, depth_a).astype(np.float32)
        sigma = np.where(fused, depth * depth / np.sqrt(w_a + w_b), sigma_a).astype(np.float32)
    return depth, sigma, fused, agree


def fuse_inverse_depth(depth_a: FloatMap, sigma_a: FloatMap, depth_b: FloatMap, sigma_b: FloatMap, *,
                       gate: float) -> tuple[FloatMap, FloatMap, npt.NDArray[np.bool_]]:
    """Inverse-variance fusion of two depth estimates (metres, 1-sigma) in inverse depth, where both
    are finite and agree within ``gate`` combined sigmas: (depth, sigma, fused). Elsewhere ``a``'s."""
    depth, sigma, fused, _ = _fuse_maps(depth_a, sigma_a, depth_b, sigma_b, sigma_b, gate=gate)
    return depth, sigma, fused


def _fuse_maps(depth_a: FloatMap, sigma_a: FloatMap, depth_b: FloatMap, sigma_b: FloatMap, gate_sigma_b: FloatMap, *,
               gate: float) -> tuple[FloatMap, FloatMap, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """``_fuse`` on the pixels where both depths and sigmas are finite and positive (the rest: a's)."""
    a, b = depth_a.ravel(), depth_b.ravel()
    with np.errstate(invalid='ignore'):
        both = np.flatnonzero(np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0) & np.isfinite(sigma_a.ravel()))
    depth, sigma = a.astype(np.float32, copy=True), sigma_a.ravel().astype(np.float32, copy=True)
    fused, agree = np.zeros(a.shape, bool), np.zeros(a.shape, bool)
    if both.size:
        depth[both], sigma[both], fused[both], agree[both] = _fuse(
            a[both], sigma_a.ravel()[both], b[both], sigma_b.ravel()[both], gate_sigma_b.ravel()[both], gate=gate)
    shape = depth_a.shape
    return depth.reshape(shape), sigma.reshape(shape), fused.reshape(shape), agree.reshape(shape)


@dataclass
class FusedDepth:
    """One update's result: maps (H, W) float32 at the new camera."""

    depth: FloatMap              # NaN where the new set has none
    sigma: FloatMap              # metres, 1 sigma (the fused one where fused)
    fused: npt.NDArray[np.bool_]     # where history was fused in
    reset: npt.NDArray[np.bool_]     # where history was there but disagreed: restarted from the new set


class TemporalFusion:
    """The filter's state between sets (the last fused depth and sigma, and their camera).

    ``gate``: sigmas within which history and the new set agree. ``max_frames``: the most frames of
    history that count (>= 1; 1 = the new set alone). ``odometry_sigma``: the motion's error per
    metre travelled (relative), added to the warped history's depth sigma; ``time_sigma``: metres
    of depth sigma added per update regardless (a slow drift of the scene)."""

    def __init__(self, *, gate: float = 3.0, max_frames: int = 10, odometry_sigma: float = 0.02,
                 time_sigma: float = 0.0):
        if not gate > 0 or max_frames < 1 or odometry_sigma < 0 or time_sigma < 0:
            raise ValueError(f'need gate > 0, max_frames >= 1 and sigmas >= 0, got {gate}, {max_frames}, '
                             f'{odometry_sigma}, {time_sigma}')
        self.gate, self.max_frames = float(gate), int(max_frames)
        self.odometry_sigma, self.time_sigma = float(odometry_sigma), float(time_sigma)
        self._depth: FloatMap | None = None
        self._sigma: FloatMap | None = None
        self._camera: StereoCamera | None = None

    def reset(self) -> None:
        """Forget the history: the next update returns its own set."""
        self._depth = self._sigma = None
        self._camera = None

    @property
    def has_history(self) -> bool:
        return self._depth is not None

    def update(self, depth: npt.ArrayLike, sigma: npt.ArrayLike, camera: StereoCamera,
               motion: Motion | None) -> FusedDepth:
        """Fuse a new set (depth NaN = none, sigma its SU) with the history moved by ``motion`` (the
        new camera relative to the previous set's). ``motion`` None, or another camera than the
        history's: the history restarts from this set."""
        new_depth = np.asarray(depth, np.float32)
        new_sigma = np.asarray(sigma, np.float32)
        if new_depth.shape != new_sigma.shape or new_depth.shape != (camera.height, camera.width):
            raise ValueError(f'depth {new_depth.shape} and sigma {new_sigma.shape} must be the camera\'s '
                             f'({camera.height}, {camera.width})')
        nothing = np.zeros(new_depth.shape, bool)
        if motion is None or self._depth is None or self._sigma is None or camera != self._camera:
            result = FusedDepth(new_depth.copy(), new_sigma.copy(), nothing, nothing.copy())
        else:
            old_depth, old_sigma = warp_depth(self._depth, self._sigma, camera, motion)
            with np.errstate(invalid='ignore', over='ignore'):
                grown = np.sqrt(old_sigma * old_sigma + np.float32(self.odometry_sigma * motion.distance) ** 2
                                * old_depth * old_depth + np.float32(self.time_sigma) ** 2).astype(np.float32)
                # The gate sees the history's own sigma; its weight is capped at (max_frames - 1) x the new set's.
                capped = np.maximum(grown, new_sigma / np.float32(np.sqrt(self.max_frames - 1.0))) \
                    if self.max_frames > 1 else np.full(grown.shape, np.inf, np.float32)
            fused_depth, fused_sigma, fused, agree = _fuse_maps(new_depth, new_sigma, old_depth, capped, grown,
                                                                gate=self.gate)
            with np.errstate(invalid='ignore'):
                had = np.isfinite(old_depth) & np.isfinite(new_depth) & np.isfinite(new_sigma)
            result = FusedDepth(fused_depth, fused_sigma, fused, had & ~agree)
        self._depth, self._sigma, self._camera = result.depth, result.sigma, camera
        return result

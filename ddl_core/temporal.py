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
from functools import lru_cache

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


@lru_cache(maxsize=8)
def _rays(camera: StereoCamera) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """x / z of each column's ray (1, W) and y / z of each row's (H, 1), in the left optical frame."""
    columns = (np.arange(camera.width, dtype=np.float32) - np.float32(camera.cx_left)) / np.float32(camera.fx)
    rows = (np.arange(camera.height, dtype=np.float32) - np.float32(camera.cy)) / np.float32(camera.fy)
    return columns[None, :], rows[:, None]


def warp_depth(depth: npt.ArrayLike, sigma: npt.ArrayLike, camera: StereoCamera,
               motion: Motion) -> tuple[FloatMap, FloatMap]:
    """(depth, sigma) of the previous view seen from the new one: each pixel with a finite depth and
    sigma moved to where the motion puts it (rounded to the nearest pixel; where several land, the
    nearest wins). Pixels nothing lands on are NaN (depth) and inf (sigma). The sigma moves with its
    pixel, unchanged: the motion's own uncertainty is the caller's (``TemporalFusion``)."""
    z = np.asarray(depth, np.float32)
    s = np.asarray(sigma, np.float32)
    height, width = z.shape
    if (height, width) != (camera.height, camera.width):
        raise ValueError(f'depth {z.shape} is not the camera\'s ({camera.height}, {camera.width})')
    pixels = height * width
    ray_x, ray_y = _rays(camera)
    r, t = motion.rotation.astype(np.float32), motion.translation.astype(np.float32)
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        # A point is z * ray: after the motion, z * (R @ ray) + t. R @ ray's components are a sum
        # of a row term and a column term, so each is one broadcast add (no per-pixel matrix).
        moved = []
        for axis in range(3):
            direction = (r[axis, 0] * ray_x + r[axis, 2]) + r[axis, 1] * ray_y
            direction *= z
            direction += t[axis]
            moved.append(direction)
        moved_x, moved_y, moved_z = moved
        inverse = np.reciprocal(moved_z)
        u = moved_x
        u *= inverse
        u *= np.float32(camera.fx)
        u += np.float32(camera.cx_left + 0.5)       # nearest pixel: floor(u + 0.5), u >= 0 below
        v = moved_y
        v *= inverse
        v *= np.float32(camera.fy)
        v += np.float32(camera.cy + 0.5)
        # (An infinite depth projects to NaN: outside.)
        inside = (s < np.inf) & (z > 0) & (moved_z > 1e-6) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    np.copyto(u, 0, where=~inside)
    np.copyto(v, 0, where=~inside)
    target = v.astype(np.intp).ravel()
    target *= width
    target += u.astype(np.intp).ravel()
    np.copyto(target, pixels, where=~inside.ravel())        # one spare bin takes what lands nowhere
    flat_z, flat_s = moved_z.ravel(), s.ravel()
    warped_depth = np.full(pixels + 1, np.nan, np.float32)
    warped_sigma = np.full(pixels + 1, np.inf, np.float32)
    # Every pixel written where it lands; where several land on one (the counts say so) the
    # nearest is written again below (z-buffer), whichever the first write left.
    warped_depth[target] = flat_z
    warped_sigma[target] = flat_s
    counts = np.bincount(target, minlength=pixels + 1)
    counts[pixels] = 0
    crowded = np.flatnonzero(counts[target] > 1)
    if crowded.size:
        crowd_target, crowd_z = target[crowded], flat_z[crowded]
        nearest = np.full(pixels, np.inf, np.float32)
        np.minimum.at(nearest, crowd_target, crowd_z)
        winner = crowd_z == nearest[crowd_target]
        warped_depth[crowd_target[winner]] = crowd_z[winner]
        warped_sigma[crowd_target[winner]] = flat_s[crowded[winner]]
    return warped_depth[:pixels].reshape(height, width), warped_sigma[:pixels].reshape(height, width)


#: A variance that stands for "no weight" (an infinite sigma) and still multiplies without overflow.
_NO_WEIGHT = np.float32(1e30)


def _fuse(new: FloatMap, new_variance: FloatMap, history: FloatMap, history_variance: FloatMap, *, gate: float,
          max_history_weight: float = np.inf,
          max_relative_sigma: float = np.inf) -> tuple[FloatMap, FloatMap, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(depth, sigma, fused, disagree): ``new`` fused with ``history`` in inverse depth by inverse
    variance (variances in metres squared) where the two agree within ``gate`` sigmas and both have
    a weight; ``new`` elsewhere, also where either depth is missing (NaN). The history's weight is
    at most ``max_history_weight`` times the new value's (in inverse depth, where they are fused);
    a new value whose sigma is more than ``max_relative_sigma`` of its depth is not fused (the gate
    cannot check history against it). ``sigma`` is the fused one where fused (the caller's
    elsewhere). ``disagree``: where both depths and a finite new variance are there and the gate
    says no. Whole arrays, float32, in place on temporaries: this runs every set."""
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        q_new = np.reciprocal(new)
        q_history = np.reciprocal(history)
        # Inverse-depth variance = depth variance / Z^4 (d(1/Z) = dZ / Z^2).
        fourth = q_new * q_new
        fourth *= fourth
        var_new = new_variance * fourth
        np.multiply(q_history, q_history, out=fourth)
        fourth *= fourth
        var_history = history_variance * fourth
        var_gate = var_history + var_new
        var_gate *= np.float32(gate * gate)
        difference = q_new - q_history
        difference *= difference
        disagree = difference > var_gate        # False wherever a value is NaN
        fused = (difference <= var_gate) & (var_new > 0)
        if max_relative_sigma < np.inf:          # sigma / Z = sqrt(var_new) / q
            fused &= var_new <= np.float32(max_relative_sigma ** 2) * q_new * q_new
        if max_history_weight < np.inf:
            np.maximum(var_history, var_new * np.float32(1.0 / max_history_weight) if max_history_weight > 0
                       else np.float32(np.inf), out=var_history)
        fused &= (var_history > 0) & (var_history < np.inf)
        np.minimum(var_new, _NO_WEIGHT, out=var_new)          # an infinite sigma: history's value alone
        total = var_new + var_history
        # q = (q_new / var_new + q_history / var_history) / (1 / var_new + 1 / var_history), without reciprocals.
        q_new *= var_history
        q_history *= var_new
        q_new += q_history
        q_new /= total
        depth = np.reciprocal(q_new)
        var_new *= var_history
        var_new /= total                                     # the fused inverse-depth variance
        sigma = np.sqrt(var_new)
        sigma *= depth
        sigma *= depth
        np.copyto(depth, new, where=~fused)
    return depth, sigma, fused, disagree


def fuse_inverse_depth(depth_a: FloatMap, sigma_a: FloatMap, depth_b: FloatMap, sigma_b: FloatMap, *,
                       gate: float) -> tuple[FloatMap, FloatMap, npt.NDArray[np.bool_]]:
    """Inverse-variance fusion of two depth estimates (metres, 1-sigma) in inverse depth, where both
    are finite and agree within ``gate`` combined sigmas: (depth, sigma, fused). Elsewhere ``a``'s."""
    a, b = np.asarray(depth_a, np.float32), np.asarray(depth_b, np.float32)
    with np.errstate(invalid='ignore'):
        a = np.where(a > 0, a, np.float32(np.nan)).astype(np.float32)
        b = np.where(b > 0, b, np.float32(np.nan)).astype(np.float32)
    variance_a = np.square(np.asarray(sigma_a, np.float32))
    variance_b = np.square(np.asarray(sigma_b, np.float32))
    depth, sigma, fused, _ = _fuse(a, variance_a, b, variance_b, gate=gate)
    np.copyto(depth, np.asarray(depth_a, np.float32), where=~fused)
    np.copyto(sigma, np.asarray(sigma_a, np.float32), where=~fused)
    return depth, sigma, fused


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
    of depth sigma added per update regardless (a slow drift of the scene). ``max_relative_sigma``:
    a new value whose sigma is more than this share of its depth is taken alone (a wide sigma lets
    any history through the gate, and a confidently wrong one would then win)."""

    def __init__(self, *, gate: float = 3.0, max_frames: int = 10, odometry_sigma: float = 0.02,
                 time_sigma: float = 0.0, max_relative_sigma: float = 0.1):
        if not gate > 0 or max_frames < 1 or odometry_sigma < 0 or time_sigma < 0 or not max_relative_sigma > 0:
            raise ValueError(f'need gate > 0, max_frames >= 1, sigmas >= 0 and max_relative_sigma > 0, got {gate}, '
                             f'{max_frames}, {odometry_sigma}, {time_sigma}, {max_relative_sigma}')
        self.max_relative_sigma = float(max_relative_sigma)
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
               motion: Motion | None, *, depth_range: tuple[float, float] | None = None) -> FusedDepth:
        """Fuse a new set (depth NaN = none, sigma its SU) with the history moved by ``motion`` (the
        new camera relative to the previous set's). ``motion`` None, or another camera than the
        history's: the history restarts from this set. ``depth_range``: history that the motion
        takes outside it (a camera backing away) is not used, so the fused depth stays inside."""
        new_depth = np.asarray(depth, np.float32)
        new_sigma = np.asarray(sigma, np.float32)
        if new_depth.shape != new_sigma.shape or new_depth.shape != (camera.height, camera.width):
            raise ValueError(f'depth {new_depth.shape} and sigma {new_sigma.shape} must be the camera\'s '
                             f'({camera.height}, {camera.width})')
        if motion is None or self._depth is None or self._sigma is None or camera != self._camera:
            nothing = np.zeros(new_depth.shape, bool)
            result = FusedDepth(new_depth.copy(), new_sigma.copy(), nothing, nothing.copy())
        else:
            old_depth, old_sigma = warp_depth(self._depth, self._sigma, camera, motion)
            if depth_range is not None:           # fused depth lies between its two values: both in range
                with np.errstate(invalid='ignore'):
                    np.copyto(old_depth, np.float32(np.nan),
                              where=(old_depth < depth_range[0]) | (old_depth > depth_range[1]))
            with np.errstate(invalid='ignore', over='ignore'):
                # History's variance grows with the motion (relative: odometry_sigma x distance x Z)
                # and with time; its weight is capped at (max_frames - 1) x the new set's.
                grown = np.square(old_sigma)
                if self.odometry_sigma * motion.distance > 0:
                    drift = np.square(old_depth)
                    drift *= np.float32((self.odometry_sigma * motion.distance) ** 2)
                    grown += drift
                if self.time_sigma > 0:
                    grown += np.float32(self.time_sigma ** 2)
                new_variance = np.square(new_sigma)
            fused_depth, fused_sigma, fused, disagree = _fuse(
                new_depth, new_variance, old_depth, grown, gate=self.gate, max_history_weight=self.max_frames - 1.0,
                max_relative_sigma=self.max_relative_sigma)
            # Where the new set has no depth there is none (NaN stays NaN; its own sigma stays).
            np.copyto(fused_sigma, new_sigma, where=~fused)
            result = FusedDepth(fused_depth, fused_sigma, fused, disagree)
        self._depth, self._sigma, self._camera = result.depth, result.sigma, camera
        return result

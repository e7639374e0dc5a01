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

The warp and the fusion are loops compiled by numba (``ddl_core.compiled.temporal``; ``warm_up``
loads them), about 2.5x faster than the whole-array numpy version they replaced: the same fusion
decisions, values within float rounding, under 0.01 % of pixels landing one pixel over where a
point projects to a pixel's edge.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from types import ModuleType

import numpy as np
import numpy.typing as npt

from ddl_core.compiled import writable_c_float32
from ddl_core.geometry import StereoCamera

__all__ = ['FusedDepth', 'Motion', 'TemporalFusion', 'fuse_inverse_depth', 'warm_up', 'warp_depth']

FloatMap = npt.NDArray[np.float32]


@dataclass(frozen=True)
class Motion:
    """x_new = rotation @ x_previous + translation (metres), points in the two cameras' optical frames."""

    rotation: npt.NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    translation: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        # C-ordered (Motion.between's are slices of a 4x4): the compiled warp takes one layout.
        rotation = np.ascontiguousarray(self.rotation, np.float64)
        translation = np.ascontiguousarray(self.translation, np.float64).reshape(-1)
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


def _loops() -> ModuleType:
    """The compiled loops, imported where they run: numba costs about 100 MiB once imported."""
    from ddl_core.compiled import temporal
    return temporal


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
    z, s = np.asarray(depth, np.float32), np.asarray(sigma, np.float32)
    if z.shape != (camera.height, camera.width) or s.shape != z.shape:
        raise ValueError(f'depth {z.shape} and sigma {s.shape} are not the camera\'s ({camera.height}, {camera.width})')
    z, s = writable_c_float32(z, z.shape), writable_c_float32(s, z.shape)
    ray_x, ray_y = _rays(camera)
    warped_depth = np.full(z.shape, np.nan, np.float32)
    warped_sigma = np.full(z.shape, np.inf, np.float32)
    _loops().warp(z, s, ray_x[0], ray_y[:, 0], motion.rotation, motion.translation, float(camera.fx),
                  float(camera.fy), float(camera.cx_left), float(camera.cy), warped_depth, warped_sigma)
    return warped_depth, warped_sigma


def _fused(new: FloatMap, new_sigma: FloatMap, history: FloatMap, history_sigma: FloatMap, *, gate: float,
           history_variance_per_z2: float = 0.0, history_variance_added: float = 0.0,
           depth_range: tuple[float, float] | None = None, max_history_weight: float = np.inf,
           max_relative_sigma: float = np.inf) -> tuple[FloatMap, FloatMap, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(depth, sigma, fused, disagree) of the compiled fusion (``ddl_core.compiled.temporal.fuse``) on (H, W) maps."""
    shape = new.shape
    # (A scalar or a row of sigmas broadcasts, as a whole-array expression would.)
    maps = [writable_c_float32(values, shape).reshape(-1) for values in (new, new_sigma, history, history_sigma)]
    depth, sigma = np.empty(maps[0].size, np.float32), np.empty(maps[0].size, np.float32)
    fused, disagree = np.empty(maps[0].size, np.bool_), np.empty(maps[0].size, np.bool_)
    low, high = (-np.inf, np.inf) if depth_range is None else depth_range
    _loops().fuse(*maps, float(history_variance_per_z2), float(history_variance_added), float(low), float(high),
                  float(gate), float(max_history_weight), float(max_relative_sigma), depth, sigma, fused, disagree)
    return depth.reshape(shape), sigma.reshape(shape), fused.reshape(shape), disagree.reshape(shape)


def fuse_inverse_depth(depth_a: FloatMap, sigma_a: FloatMap, depth_b: FloatMap, sigma_b: FloatMap, *,
                       gate: float) -> tuple[FloatMap, FloatMap, npt.NDArray[np.bool_]]:
    """Inverse-variance fusion of two depth estimates (metres, 1-sigma) in inverse depth, where both
    are finite and agree within ``gate`` combined sigmas: (depth, sigma, fused). Elsewhere ``a``'s."""
    a, b = np.asarray(depth_a, np.float32), np.asarray(depth_b, np.float32)
    with np.errstate(invalid='ignore'):
        positive_a = np.where(a > 0, a, np.float32(np.nan)).astype(np.float32)
        positive_b = np.where(b > 0, b, np.float32(np.nan)).astype(np.float32)
    depth, sigma, fused, _ = _fused(positive_a, np.asarray(sigma_a, np.float32), positive_b,
                                    np.asarray(sigma_b, np.float32), gate=gate)
    np.copyto(depth, a, where=~fused)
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
            # History's variance grows with the motion (relative: odometry_sigma x distance x Z) and
            # with time; its weight is capped at (max_frames - 1) x the new set's; history outside
            # the range is none (the fused depth lies between its two values: both in range).
            # Where the new set has no depth there is none (NaN stays NaN; its own sigma stays).
            fused_depth, fused_sigma, fused, disagree = _fused(
                new_depth, new_sigma, old_depth, old_sigma, gate=self.gate,
                history_variance_per_z2=(self.odometry_sigma * motion.distance) ** 2,
                history_variance_added=self.time_sigma ** 2, depth_range=depth_range,
                max_history_weight=self.max_frames - 1.0, max_relative_sigma=self.max_relative_sigma)
            result = FusedDepth(fused_depth, fused_sigma, fused, disagree)
        self._depth, self._sigma, self._camera = result.depth, result.sigma, camera
        return result


def warm_up() -> None:
    """Load (or compile: about 7 s where no cache is found) the compiled loops now, on a tiny image,
    rather than on the first set that needs them (the node calls this when depth over time starts)."""
    camera = StereoCamera(fx=2.0, fy=2.0, cx_left=1.0, cx_right=1.0, cy=1.0, baseline=0.1, width=3, height=3)
    depth = np.ones((3, 3), np.float32)
    fusion = TemporalFusion()
    fusion.update(depth, depth * 0.01, camera, None)
    fusion.update(depth, depth * 0.01, camera, Motion(), depth_range=(0.5, 2.0))

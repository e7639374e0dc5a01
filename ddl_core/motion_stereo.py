"""Depth from motion: the current left image matched against a moving camera's past left images.

Stereo's far error is bounded by its baseline (0.54 m on DrivingStereo: at 60 m a quarter pixel is
1.6 m). A camera driving forward by T metres sees a point r px from the focus of expansion (the
epipole) at depth Z move by about r T / (Z + T) px: an equivalent baseline ``B_eq = r T / f``, many
times stereo's away from the focus of expansion, none at it, and none for a still camera or a turn
in place.

How a past view is matched (``match_past_view``):

1. The past image is derotated into the current camera's orientation (the homography
   ``K R^T K^-1``), which leaves a pure translation.
2. Both images are resampled in log-polar coordinates about the epipole (``K t``). Under a pure
   translation every point moves along its ray from the epipole, and its radius is scaled by
   ``Z / (Z - t_z)`` whatever the pixel: in log r that is a constant shift
   ``s = log(1 - t_z / Z)``. One row of the polar image is one epipolar line (a ray), so an ordinary
   rectified matcher runs on it. Here OpenCV's SGBM (3-way, on the colour images), the same
   matcher as the stereo hints.
3. ``Z = -t_z / (exp(s) - 1)``, mapped back to the image. Its sigma comes from the geometry:
   ``sigma_Z = |dZ/ds| sigma_s``, with ``sigma_s`` the matcher's ``match_sigma`` in polar columns,
   or in radial pixels where a column is narrower than a pixel (near the epipole, where the polar
   image oversamples: a match is no finer than the image; ``sigma_Z`` is then about
   ``Z^2 sigma_px / (f B_eq)``).

``MotionStereo`` keeps the last frames' left images and their poses. Per set it matches the oldest
frame that is far enough behind (the longest baseline) and a second one about half as far. It keeps
the pixels where the two agree, where stereo says at least ``min_depth`` (nearer, stereo's own
baseline is enough and it stays the answer), and fuses them with stereo by inverse variance in
inverse depth where the two agree within ``gate`` sigmas (``ddl_core.temporal.fuse_inverse_depth``).
Where they disagree (a moving object, a reflection, a wrong pose) stereo's depth is kept. Each
set's motion since the previous set is checked against the two images first (``refine_motion``),
and the past views are reached through the checked steps.

What it gains and costs on rendered drives: docs/benchmarks.md, "Depth from motion"
(``python -m bench.motion``).

    motion_stereo = MotionStereo()
    fused = motion_stereo.update(left, camera, motion, depth=result.depth, sigma=result.scale_uncertainty)

``motion`` is ``ddl_core.temporal.Motion``: the new camera relative to the previous set's (None: no
motion is known, and the history restarts).
"""
from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.baselines import sgbm_disparity
from ddl_core.errors import ConfigError
from ddl_core.geometry import StereoCamera
from ddl_core.search_window import SearchWindow
from ddl_core.temporal import Motion, fuse_inverse_depth

__all__ = ['MotionDepth', 'MotionFused', 'MotionStereo', 'MotionStereoConfig', 'PastView', 'RefinedMotion',
           'match_past_view', 'refine_motion']

FloatMap = npt.NDArray[np.float32]
Image = npt.NDArray[np.uint8]


@dataclass(frozen=True)
class MotionStereoConfig:
    """Depth from motion's settings (validated once).

    ``max_frames``: the frames of history including the current one (``max_frames`` - 1 past left
    images kept, one image each). ``min_depth``:
    motion is matched and fused only where stereo says at least this (m). ``search_depths``: the
    depth window each polar match searches, as multiples of ``min_depth`` (near end) and metres (far
    end). ``min_travel``: how far (m) a past view must be behind along the optical axis to be
    matched. ``second_view``: the second view's travel as a share of the first's.
    ``agreement``: the relative depth difference within which the two views agree.
    ``columns_per_log_radius`` and ``angles``: the polar image's sampling; ``min_radius`` (px): the
    polar image starts there (nearer the epipole the parallax is too small to measure).
    ``match_sigma``: the matcher's 1-sigma in polar columns (or radial pixels where coarser).
    ``gate``: sigmas within which motion and stereo agree and are fused. ``block_size``: SGBM's.
    ``refine_pose``: each set's motion since the previous set is refined against the two images
    (``refine_motion``: ``features`` corners where stereo says at most ``refine_max_depth`` m (its
    depth is precise there), accepted with at least ``min_inliers`` inliers, an RMS
    reprojection residual of at most ``max_residual`` px, and at most ``max_pose_change`` degrees of
    rotation, or metres plus 10 % of the travel, away from the motion given; the motion given is kept
    where its residual is within ``given_margin`` px of the fit's); the past views are
    reached through the refined steps. A refused refinement restarts the image history: no view is
    matched through a motion the images do not confirm. ``refine_views`` (off): the motions to the
    views matched are also fitted directly, the corners tracked through every frame between (on the
    selection drives it helped with noisy odometry, on the held-out ones it hurt with the true
    motion: docs/benchmarks.md, "Depth from motion")."""

    max_frames: int = 10
    min_depth: float = 20.0
    search_near: float = 0.75
    search_far: float = 200.0
    min_travel: float = 2.0
    second_view: float = 0.5
    agreement: float = 0.08
    columns_per_log_radius: float = 150.0
    angles: int = 480
    min_radius: float = 8.0
    match_sigma: float = 0.6
    gate: float = 3.0
    block_size: int = 5
    refine_pose: bool = True
    features: int = 600
    max_residual: float = 0.7
    min_inliers: int = 40
    max_pose_change: float = 1.0
    given_margin: float = 0.3
    refine_views: bool = False
    refine_max_depth: float = 80.0

    def __post_init__(self) -> None:
        checks = {
            'max_frames': self.max_frames >= 2, 'min_depth': self.min_depth > 0,
            'search_near': 0 < self.search_near <= 1, 'search_far': self.search_far > self.min_depth,
            'min_travel': self.min_travel > 0, 'second_view': 0 < self.second_view < 1,
            'agreement': self.agreement > 0, 'columns_per_log_radius': self.columns_per_log_radius >= 10,
            'angles': self.angles >= 36, 'min_radius': self.min_radius >= 1, 'match_sigma': self.match_sigma > 0,
            'gate': self.gate > 0, 'block_size': self.block_size >= 1 and self.block_size % 2 == 1,
            'features': self.features >= 8, 'max_residual': self.max_residual > 0, 'min_inliers': self.min_inliers >= 6,
            'max_pose_change': self.max_pose_change > 0, 'given_margin': self.given_margin >= 0,
            'refine_max_depth': self.refine_max_depth > 0}
        wrong = [name for name, ok in checks.items() if not ok]
        if wrong:
            raise ConfigError('MotionStereoConfig: out of range: '
                              + ', '.join(f'{name}={getattr(self, name)!r}' for name in wrong))


@dataclass(frozen=True)
class MotionDepth:
    """One past view's depth at the current camera: maps (H, W) float32, NaN where it has none."""

    depth: FloatMap
    sigma: FloatMap              # metres, 1 sigma, from the geometry
    equivalent_baseline: FloatMap    # metres: r T / f, this view's baseline at each pixel
    travel: float                # metres the camera moved forward since that view


@dataclass(frozen=True)
class MotionFused:
    """``MotionStereo.update``'s result: maps (H, W) at the current camera."""

    depth: FloatMap              # stereo's, fused with motion where they agree
    sigma: FloatMap              # the fused sigma there, stereo's elsewhere
    improved: npt.NDArray[np.bool_]   # where motion was fused in
    matched: npt.NDArray[np.bool_]    # where motion had an estimate (both views agreeing) to offer
    equivalent_baseline: FloatMap | None   # the longest view's B_eq (m), None without a view
    views: tuple[float, ...]     # the travels (m) of the views matched; () when none was


@dataclass(frozen=True)
class _PolarGrid:
    """Log-polar sampling about an epipole: forward maps (angles, columns) and the image's back maps."""

    x: FloatMap                  # image x of each polar sample
    y: FloatMap
    inside: npt.NDArray[np.bool_]
    back_column: FloatMap        # (H, W): each image pixel's polar column and row
    back_row: FloatMap
    radius: FloatMap             # (H, W): px from the epipole


@lru_cache(maxsize=8)
def _polar_grid(width: int, height: int, epipole_x: float, epipole_y: float, columns_per_log_radius: float,
                angles: int, min_radius: float) -> _PolarGrid:
    corners = np.array([[0.0, 0.0], [width - 1.0, 0.0], [0.0, height - 1.0], [width - 1.0, height - 1.0]])
    max_radius = float(np.max(np.hypot(corners[:, 0] - epipole_x, corners[:, 1] - epipole_y)))
    columns = max(int(np.ceil(columns_per_log_radius * np.log(max(max_radius, min_radius * 1.5) / min_radius))), 16)
    radius = min_radius * np.exp(np.arange(columns) / columns_per_log_radius)
    # Angles start pointing down (image y), so the upper half, where far depth is, is one block of rows.
    theta = np.pi / 2 + np.arange(angles) * 2 * np.pi / angles
    x = (epipole_x + radius[None, :] * np.cos(theta)[:, None]).astype(np.float32)
    y = (epipole_y + radius[None, :] * np.sin(theta)[:, None]).astype(np.float32)
    inside = (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
    rows, cols = np.mgrid[0:height, 0:width]
    dx, dy = cols - epipole_x, rows - epipole_y
    pixel_radius = np.hypot(dx, dy)
    back_column = columns_per_log_radius * np.log(np.maximum(pixel_radius, 1e-6) / min_radius)
    back_row = np.round(np.mod(np.arctan2(dy, dx) - np.pi / 2, 2 * np.pi) * angles / (2 * np.pi))
    back_row = np.where(back_row >= angles, back_row - angles, back_row)
    return _PolarGrid(x, y, inside, back_column.astype(np.float32), back_row.astype(np.float32),
                      pixel_radius.astype(np.float32))


def match_past_view(current: Image, past: Image, camera: StereoCamera, motion: Motion, *,
                    config: MotionStereoConfig = MotionStereoConfig(),
                    wanted: npt.NDArray[np.bool_] | None = None) -> MotionDepth | None:
    """Depth of the current left image from a past left image of the same camera (uint8, (H, W, 3)
    or (H, W)), ``motion`` being the current camera relative to the past one. None where the camera
    did not move forward by at least ``config.min_travel`` (a still camera, a turn in place, a
    sideways or backward motion: no epipole in front to match about). ``wanted``: (H, W) bool, the
    pixels whose depth is wanted (the polar rows that see none of them are not matched)."""
    height, width = camera.height, camera.width
    if current.shape[:2] != (height, width) or past.shape != current.shape:
        raise ValueError(f'images {current.shape} and {past.shape} are not the camera\'s ({height}, {width})')
    rotation, translation = motion.rotation, motion.translation
    travel = -float(translation[2])         # the past camera sits at t in the current frame: behind is t_z < 0
    if travel < config.min_travel or np.hypot(translation[0], translation[1]) > 3.0 * travel:
        return None
    epipole = (camera.fx * translation[0] / translation[2] + camera.cx_left,
               camera.fy * translation[1] / translation[2] + camera.cy)
    # Cached per epipole to a tenth of a pixel (straight driving: the principal point, always).
    grid = _polar_grid(width, height, round(epipole[0], 1), round(epipole[1], 1), config.columns_per_log_radius,
                       config.angles, config.min_radius)
    rows = np.arange(config.angles)
    if wanted is not None:
        hit = np.zeros(config.angles, bool)
        hit[grid.back_row[wanted].astype(np.int64)] = True
        if not hit.any():
            return None
        margin = config.block_size + 2
        seen = rows[hit]
        rows = np.arange(max(int(seen[0]) - margin, 0), min(int(seen[-1]) + margin + 1, config.angles))
    x, y, inside = grid.x[rows], grid.y[rows], grid.inside[rows]
    polar_current = cv2.remap(current, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    k = camera.projection_left()[:, :3]
    if np.allclose(rotation, np.eye(3), atol=1e-9):
        past_x, past_y = x, y
    else:     # derotated: the past pixel of each current-orientation ray, K R^T K^-1
        homography = k @ rotation.T @ np.linalg.inv(k)
        points = np.stack([x, y, np.ones_like(x)], axis=-1) @ homography.T.astype(np.float32)
        past_x, past_y = points[..., 0] / points[..., 2], points[..., 1] / points[..., 2]
    polar_past = cv2.remap(past, past_x.astype(np.float32), past_y.astype(np.float32), cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    k_columns = config.columns_per_log_radius
    near, far = config.search_near * config.min_depth, config.search_far
    low, high = np.log1p(travel / far) * k_columns, np.log1p(travel / near) * k_columns
    min_disparity = int(np.floor(low))
    window = SearchWindow(min_disparity, max(16, int(np.ceil((high - min_disparity) / 16.0)) * 16), x.shape[1])
    if not window.fits(pad=False):
        return None         # a polar image too narrow for these shifts (a tiny image, a long travel)
    # The stereo hints' matcher (3-way, colour), unpadded: the first columns are the epipole's, no parallax.
    shift = sgbm_disparity(np.asarray(polar_current, np.uint8), np.asarray(polar_past, np.uint8), window,
                           block_size=config.block_size, pad=False)
    shift[~inside] = np.nan
    full = np.full((config.angles, shift.shape[1]), np.nan, np.float32)
    full[rows] = shift
    back = cv2.remap(full, grid.back_column, grid.back_row, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=np.nan)
    log_shift = back / np.float32(k_columns)
    radius = grid.radius
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        growth = np.expm1(log_shift)
        depth = travel / growth
        # sigma_s: match_sigma polar columns, or radial pixels where a column is narrower than one.
        sigma_shift = config.match_sigma * np.maximum(1.0 / k_columns, 1.0 / np.maximum(radius, 1.0))
        sigma = travel * (growth + 1.0) / growth ** 2 * sigma_shift
        valid = np.isfinite(depth) & (depth > 0) & (growth > 0)
    depth = np.where(valid, depth, np.nan).astype(np.float32)
    sigma = np.where(valid, sigma, np.nan).astype(np.float32)
    baseline = (radius * np.float32(travel / camera.fx)).astype(np.float32)
    return MotionDepth(depth, sigma, baseline, travel)


@dataclass(frozen=True)
class RefinedMotion:
    """``refine_motion``'s result: the motion to use (None where the images contradict the one
    given), whether it is the fit's, and why not."""

    motion: Motion | None
    residual: float              # px, RMS reprojection error of the inliers (inf: no fit)
    inliers: int
    refined: bool                # the fit's motion (False: the one given, confirmed or not checkable)
    reason: str                  # why the fit was not taken ('' when it was, or confirmed the motion given)


def _rotation_degrees(rotation: npt.NDArray[np.float64]) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))


def _grey(image: Image) -> Image:
    return np.asarray(image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), np.uint8)


@dataclass(frozen=True)
class _Corners:
    """Corners of the current image with a stereo depth: pixels (N, 2) and points (N, 3) in its frame."""

    pixels: npt.NDArray[np.float32]
    points: npt.NDArray[np.float64]


def _corners(current: Image, depth: npt.ArrayLike, camera: StereoCamera,
             config: MotionStereoConfig) -> _Corners | None:
    depth_map = np.asarray(depth, np.float32)
    with np.errstate(invalid='ignore'):
        usable = (np.isfinite(depth_map) & (depth_map > 0) & (depth_map <= config.refine_max_depth)).astype(np.uint8)
    found = cv2.goodFeaturesToTrack(_grey(current), maxCorners=config.features, qualityLevel=0.01, minDistance=7,
                                    mask=usable, blockSize=7)
    if found is None or len(found) < config.min_inliers:
        return None
    pixels = found.reshape(-1, 2).astype(np.float32)
    z = depth_map[np.round(pixels[:, 1]).astype(int), np.round(pixels[:, 0]).astype(int)].astype(np.float64)
    rays = np.stack([(pixels[:, 0] - camera.cx_left) / camera.fx, (pixels[:, 1] - camera.cy) / camera.fy,
                     np.ones(len(pixels))], axis=1)
    return _Corners(pixels, rays * z[:, None])


def _track(current: Image, corners: _Corners, chain: Sequence[tuple[Image, Motion]],
           camera: StereoCamera) -> list[tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]]:
    """The corners tracked frame by frame along ``chain`` (nearest the current first, each frame with
    the current camera's motion relative to it, which predicts where they are: the tracker's
    start): per frame, (pixels (N, 2), still tracked (N,)). Kept while tracking back lands within
    half a pixel."""
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    source, positions = _grey(current), corners.pixels.reshape(-1, 1, 2).copy()
    good = np.ones(len(corners.pixels), bool)
    tracks = []
    for image, motion in chain:
        # Where the motion puts the corners in this frame (x_frame = R^T (x_current - t)).
        seen = (corners.points - motion.translation) @ motion.rotation
        good = good & (seen[:, 2] > 0.1)
        predicted = (seen[:, :2] / np.maximum(seen[:, 2:], 1e-6)) * [camera.fx, camera.fy] + [camera.cx_left, camera.cy]
        target = _grey(image)
        start = np.ascontiguousarray(predicted, np.float32).reshape(-1, 1, 2)
        tracked, found, _ = cv2.calcOpticalFlowPyrLK(source, target, positions, start.copy(), winSize=(21, 21),
                                                     maxLevel=3, criteria=criteria, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        back, found_back, _ = cv2.calcOpticalFlowPyrLK(target, source, tracked, positions.copy(), winSize=(21, 21),
                                                       maxLevel=3, criteria=criteria, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        round_trip = np.linalg.norm(np.asarray(back).reshape(-1, 2) - positions.reshape(-1, 2), axis=1)
        good = good & (np.asarray(found).ravel() == 1) & (np.asarray(found_back).ravel() == 1) & (round_trip < 0.5)
        source, positions = target, np.asarray(tracked, np.float32)
        tracks.append((positions.reshape(-1, 2).copy(), good.copy()))
    return tracks


def _fit(corners: _Corners, pixels: npt.NDArray[np.float32], good: npt.NDArray[np.bool_], motion: Motion,
         camera: StereoCamera, config: MotionStereoConfig) -> RefinedMotion:
    """The past camera's pose fitted to the tracked corners (see ``refine_motion``)."""
    if good.sum() < config.min_inliers:
        return RefinedMotion(motion, np.inf, int(good.sum()), False, f'{int(good.sum())} corners tracked, fewer '
                             f'than {config.min_inliers}: not checked')
    k = camera.projection_left()[:, :3]
    object_points = np.ascontiguousarray(corners.points[good], np.float64)
    image_points = np.ascontiguousarray(pixels[good], np.float64)
    past_from_current = motion.rotation.T
    past_offset = -motion.rotation.T @ motion.translation
    given_rvec = np.asarray(cv2.Rodrigues(past_from_current)[0], np.float64)
    given_tvec = past_offset.reshape(3, 1)
    ok, rvec_found, tvec_found, inliers = cv2.solvePnPRansac(object_points, image_points, k, None, given_rvec.copy(),
                                                             given_tvec.copy(),
                                                             useExtrinsicGuess=True, iterationsCount=100,
                                                             reprojectionError=1.0, confidence=0.999,
                                                             flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or inliers is None or len(inliers) < config.min_inliers:
        count = 0 if inliers is None else len(inliers)
        return RefinedMotion(motion, np.inf, count, False, f'{count} pose inliers, fewer than {config.min_inliers}: '
                             'not checked')
    chosen = np.asarray(inliers).ravel()
    rvec_refined, tvec_refined = cv2.solvePnPRefineLM(object_points[chosen], image_points[chosen], k, None,
                                                      rvec_found, tvec_found)
    rvec, tvec = np.asarray(rvec_refined, np.float64), np.asarray(tvec_refined, np.float64)

    def rms(rotation_vector: npt.NDArray[np.float64], translation_vector: npt.NDArray[np.float64]) -> float:
        projected, _ = cv2.projectPoints(object_points[chosen], rotation_vector, translation_vector, k, None)
        return float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - image_points[chosen]) ** 2, axis=1))))

    residual = rms(rvec, tvec)
    if residual > config.max_residual:
        # Not even the fit explains the corners (their stereo depths, or the tracking): no check.
        return RefinedMotion(motion, residual, len(chosen), False, f'the fit\'s residual {residual:.2f} px > '
                             f'{config.max_residual:g}: not checked')
    given_residual = rms(given_rvec, given_tvec)
    if given_residual <= residual + config.given_margin:
        # The images confirm the motion given (within the fit's own noise): keep it rather than
        # the fit, whose error (the stereo depths' at the corners) would otherwise be added.
        return RefinedMotion(motion, given_residual, len(chosen), False, '')
    rotation_past = np.asarray(cv2.Rodrigues(rvec)[0], np.float64)
    translation = (-rotation_past.T @ tvec).ravel()
    # The fit's direction and rotation, odometry's distance: the corners' stereo depths carry
    # stereo's own scale error (a few % far away), which the fit would pass on to every depth.
    length = float(np.linalg.norm(translation))
    if length > 1e-6 and motion.distance > 0:
        translation *= motion.distance / length
    refined = Motion(rotation=rotation_past.T, translation=translation)
    turn = _rotation_degrees(refined.rotation @ motion.rotation.T)
    shift = float(np.linalg.norm(refined.translation - motion.translation))
    if turn > config.max_pose_change or shift > config.max_pose_change + 0.1 * motion.distance:
        return RefinedMotion(None, residual, len(chosen), False, f'the fit is {turn:.2f} deg and {shift:.2f} m from '
                             'the motion given')
    return RefinedMotion(refined, residual, len(chosen), True, '')


def refine_motion(current: Image, past: Image, camera: StereoCamera, motion: Motion, depth: npt.ArrayLike, *,
                  config: MotionStereoConfig = MotionStereoConfig(),
                  through: Sequence[tuple[Image, Motion]] = ()) -> RefinedMotion:
    """``motion`` (the current camera relative to the past one, from odometry) refined against the
    images: corners of the current image with a stereo ``depth`` (metres, (H, W)) within
    ``config.refine_max_depth`` are tracked into the past image from where ``motion`` predicts them
    (pyramidal Lucas-Kanade, kept where tracking back lands within half a pixel), and the past
    camera's pose is fitted to those 3D-2D pairs (PnP with RANSAC, from ``motion``, then
    Levenberg-Marquardt on the inliers; its translation scaled to the length of the one given,
    whose distance odometry measures better than the far corners' stereo depths do). The motion
    given is kept where the images confirm it (its residual within ``given_margin`` of the fit's)
    or cannot check it (too few corners or inliers, or a fit whose residual exceeds
    ``max_residual``: ``refined`` False, with the reason); the fit is taken where it explains the
    images better, within ``max_pose_change`` of the motion given; otherwise the images contradict
    the motion (``motion`` None). ``residual``: that of the motion returned.

    ``through``: the frames between the two, nearest the current first, each with the current
    camera's motion relative to it: the corners are tracked frame by frame through them (each
    step a small change of scale, where one jump across many metres of looming would lose them)."""
    corners = _corners(current, depth, camera, config)
    if corners is None:
        return RefinedMotion(motion, np.inf, 0, False, f'fewer than {config.min_inliers} corners within '
                             f'{config.refine_max_depth:g} m: not checked')
    pixels, good = _track(current, corners, [*through, (past, motion)], camera)[-1]
    return _fit(corners, pixels, good, motion, camera, config)


@dataclass(frozen=True, eq=False)
class PastView:
    """A past set kept for depth from motion: its left image and pose (4x4 world from its camera)."""

    image: Image
    camera: StereoCamera
    pose: npt.NDArray[np.float64]


def _unchanged(depth: FloatMap, sigma: FloatMap, baseline: FloatMap | None = None) -> MotionFused:
    """Stereo's own depth: no view matched (or one alone), nothing improved."""
    nothing = np.zeros(depth.shape, bool)
    return MotionFused(depth.copy(), sigma.copy(), nothing, nothing.copy(), baseline, ())


def _as_matrix(motion: Motion) -> npt.NDArray[np.float64]:
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = motion.rotation, motion.translation
    return matrix


class MotionStereo:
    """The past left images (at most ``config.max_frames`` - 1) and the matching of each new set against them.

    Memory: one uint8 image per frame kept (881x400 RGB: 1.06 MB; max_frames 10: 9.5 MB)."""

    def __init__(self, config: MotionStereoConfig = MotionStereoConfig()):
        self.config = config
        self._views: deque[PastView] = deque(maxlen=config.max_frames - 1)
        self._pose: npt.NDArray[np.float64] | None = None
        #: The last set's pose refinement against the previous set (None: not refined), and the
        #: checks of the views it matched (with refine_views).
        self.last_refinement: RefinedMotion | None = None
        self.view_refinements: list[RefinedMotion] = []

    def reset(self) -> None:
        """Forget the past images: the next set starts a new history."""
        self._views.clear()
        self._pose = None

    @property
    def frames(self) -> int:
        """Past images held."""
        return len(self._views)

    @property
    def memory_bytes(self) -> int:
        # A snapshot: the diagnostics read this from another thread while the worker appends.
        return sum(view.image.nbytes for view in tuple(self._views))

    def _motion_to(self, view: PastView) -> Motion:
        assert self._pose is not None
        relative = np.linalg.inv(self._pose) @ view.pose
        return Motion(rotation=relative[:3, :3], translation=relative[:3, 3])

    def _refine_views(self, image: Image, chosen: list[tuple[PastView, Motion]], camera: StereoCamera,
                      depth: FloatMap) -> list[tuple[PastView, Motion]]:
        """The motions to the chosen views checked against the images directly: the current
        image's corners tracked once through every frame back to the oldest view (so the steps'
        small errors do not add up over many metres), each view's pose fitted to its tracks. A view
        the images contradict is left out (``view_refinements`` says why)."""
        corners = _corners(image, depth, camera, self.config)
        if corners is None:
            return chosen
        views = [view for view in self._views if view.camera == camera]
        chain = list(reversed(views[min(views.index(view) for view, _ in chosen):]))     # nearest first
        tracks = _track(image, corners, [(view.image, self._motion_to(view)) for view in chain], camera)
        kept = []
        for view, motion in chosen:
            pixels, good = tracks[chain.index(view)]
            refined = _fit(corners, pixels, good, motion, camera, self.config)
            self.view_refinements.append(refined)
            if refined.motion is not None:
                kept.append((view, refined.motion))
        return kept

    def _choose(self, camera: StereoCamera) -> list[tuple[PastView, Motion]]:
        """The views to match: the one farthest behind (by forward travel), and the one nearest to
        ``second_view`` of its travel; each at least ``min_travel`` behind."""
        candidates = []
        for view in self._views:
            if view.camera != camera:
                continue
            motion = self._motion_to(view)
            travel = -float(motion.translation[2])
            if travel >= self.config.min_travel:
                candidates.append((travel, view, motion))
        if not candidates:
            return []
        longest = max(candidates, key=lambda item: item[0])
        target = self.config.second_view * longest[0]
        others = [item for item in candidates if item[1] is not longest[1]]
        chosen = [longest]
        if others:
            chosen.append(min(others, key=lambda item: abs(item[0] - target)))
        return [(view, motion) for _, view, motion in chosen]

    def update(self, left: npt.NDArray[np.uint8], camera: StereoCamera, motion: Motion | None, *,
               depth: npt.ArrayLike, sigma: npt.ArrayLike,
               depth_range: tuple[float, float] | None = None) -> MotionFused:
        """Stereo's ``depth`` and ``sigma`` (the set's, (H, W) at ``camera``; NaN: none) with depth
        from motion fused in, for the set whose left image is ``left`` (uint8, at ``camera``).
        ``motion``: this camera relative to the previous set's (None: unknown, the history restarts).
        ``depth_range``: motion's estimates outside it are not used."""
        stereo_depth = np.asarray(depth, np.float32)
        stereo_sigma = np.asarray(sigma, np.float32)
        image = np.ascontiguousarray(left, np.uint8)
        if stereo_depth.shape != (camera.height, camera.width) or stereo_sigma.shape != stereo_depth.shape \
                or image.shape[:2] != stereo_depth.shape:
            raise ValueError(f'left {image.shape}, depth {stereo_depth.shape} and sigma {stereo_sigma.shape} must be '
                             f'the camera\'s ({camera.height}, {camera.width})')
        self.last_refinement = None
        self.view_refinements = []
        if motion is None or self._pose is None:
            self.reset()
            self._pose = np.eye(4)
        else:
            if self.config.refine_pose and self._views and self._views[-1].camera == camera \
                    and motion.distance >= 0.05:
                # Refined against the previous set only (little change of scale to track across);
                # the views further back are chained through the refined steps.
                self.last_refinement = refine_motion(image, self._views[-1].image, camera, motion, stereo_depth,
                                                     config=self.config)
                if self.last_refinement.motion is None:
                    # A motion the images do not confirm: no view is matched through it.
                    self._views.clear()
                else:
                    motion = self.last_refinement.motion
            self._pose = self._pose @ np.linalg.inv(_as_matrix(motion))
        chosen = self._choose(camera)
        result = self._fused(image, camera, chosen, stereo_depth, stereo_sigma, depth_range) if chosen \
            else _unchanged(stereo_depth, stereo_sigma)
        # A copy: a caller may reuse its image buffer for the next set.
        self._views.append(PastView(image.copy(), camera, self._pose.copy()))
        return result

    def _fused(self, image: Image, camera: StereoCamera, chosen: list[tuple[PastView, Motion]],
               stereo_depth: FloatMap, stereo_sigma: FloatMap,
               depth_range: tuple[float, float] | None) -> MotionFused:
        with np.errstate(invalid='ignore'):
            wanted = np.isfinite(stereo_depth) & (stereo_depth >= self.config.min_depth)
        if self.config.refine_views:
            chosen = self._refine_views(image, chosen, camera, stereo_depth)
        matches = [match_past_view(image, view.image, camera, motion, config=self.config, wanted=wanted)
                   for view, motion in chosen]
        found = [match for match in matches if match is not None]
        if len(found) < 2:
            # One view alone has nothing to check its matches against (wrong ones got through
            # when it was tried): stereo's depth until a second view is there.
            return _unchanged(stereo_depth, stereo_sigma, found[0].equivalent_baseline if found else None)
        first, second = found[0], found[1]
        # The two views by inverse variance in inverse depth, where they agree within ``agreement``.
        motion_depth, motion_sigma, both = fuse_inverse_depth(first.depth, first.sigma, second.depth, second.sigma,
                                                              gate=np.inf)
        with np.errstate(invalid='ignore'):
            keep = wanted & both & (np.abs(second.depth - first.depth) < self.config.agreement * first.depth)
            if depth_range is not None:
                keep &= (motion_depth >= depth_range[0]) & (motion_depth <= depth_range[1])
        offered = np.where(keep, motion_depth, np.float32(np.nan)).astype(np.float32)
        fused_depth, fused_sigma, fused = fuse_inverse_depth(stereo_depth, stereo_sigma, offered,
                                                             np.where(keep, motion_sigma, np.inf).astype(np.float32),
                                                             gate=self.config.gate)
        fused_sigma = np.where(fused, fused_sigma, stereo_sigma).astype(np.float32)
        return MotionFused(fused_depth, fused_sigma, fused, keep, first.equivalent_baseline,
                           tuple(match.travel for match in found))

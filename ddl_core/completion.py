"""Sparse metric depth (a LiDAR's) carried along surfaces to the pixels between, then fused with stereo.

A LiDAR gives a few percent of the pixels to centimetres at any range; stereo gives most pixels,
to metres at range (a disparity of a few pixels is known to a fraction of one). The network takes
hints into its depth planes but publishes them only on their own pixels, so beyond 40 m the pixels
in between keep the stereo error. Here, classically (no learning, as Ku et al.'s IP-Basic, CRV 2018):

1. **Outliers**: a hint whose disparity is more than ``outlier_sigmas`` sigmas (and
   ``outlier_min_px`` px) from confident stereo's (disparity sigma below ``CONFIDENT_STEREO_PX``)
   is dropped: a LiDAR behind glass, a calibration error, a point seen past an edge the camera
   sees differently.
2. **Completion** (``complete_sparse_depth``): along each row, then along each column, a pixel
   between two neighbouring hints (at most ``gap_factor`` times the hints' typical spacing apart)
   takes the linear interpolation of their inverse depth (exact on a plane: 1/Z is affine in the
   image) where the two lie on one surface (their inverse depths agree within
   ``surface_tolerance``, or continue the line through the next hint: a road), unless, along a
   line, confident stereo sees something else between them (an object no hint hit). Across a depth
   edge, the gap is split once where the left image's colour changes (with stereo's vote; without
   an image, each pixel takes the side stereo is nearer to, if it agrees with it): stereo spreads
   a near object a few pixels into what is behind it, with confidence. Past the last hint of a
   line, only up to half a spacing and where stereo agrees. So the completion never mixes the two
   sides of an edge, and fills a pixel stereo leaves unknown only between two hints of one surface
   (a plain road between scan lines), never beyond them: a hint-free sky stays unknown.
3. **Fusion** (``fuse_depths``): where both answer and agree within ``sigmas`` (3) combined
   sigmas, the inverse-variance mean, with its sigma; where they disagree, the one with the
   smaller sigma; where one answers, that one.

A completed pixel's sigma grows with its distance to the hint it came from and, at an edge, with the
depth change across it. Maps are (H, W) float32; sigmas are metres, 1 sigma. The defaults were chosen
on the selection road scenes and are reported on held-out ones (docs/benchmarks.md, "LiDAR").

The passes and the fusion are loops compiled by numba (``ddl_core.compiled.completion``), 5-10x
faster than the whole-array numpy version they replaced, with the same depths.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np
import numpy.typing as npt

from ddl_core.compiled import writable_c_float32
from ddl_core.geometry import StereoCamera

__all__ = ['CONFIDENT_STEREO_PX', 'Completion', 'Fused', 'complete_sparse_depth', 'fuse_depths', 'hint_spacing',
           'warm_up']

FloatMap = npt.NDArray[np.float32]
BoolMap = npt.NDArray[np.bool_]

#: Stereo's disparity error (px, 1 sigma) below which it is "confident" enough to overrule a hint.
CONFIDENT_STEREO_PX = 0.3


@dataclass(frozen=True)
class Completion:
    depth: FloatMap        # metres; NaN where nothing was completed
    sigma: FloatMap        # metres; inf where nothing was completed
    measured: BoolMap      # a hint's own pixel (kept)
    outliers: BoolMap      # hints dropped: they disagreed with confident stereo

    @property
    def completed(self) -> BoolMap:
        """Pixels with a value: the hints' own and those carried from them."""
        return np.isfinite(self.depth)


@dataclass(frozen=True)
class Fused:
    depth: FloatMap        # NaN where neither answered
    sigma: FloatMap        # inf where neither answered
    from_hints: BoolMap    # the value is the completion's or a fusion with it


def _loops() -> ModuleType:
    """The compiled loops, imported where they run: numba costs about 100 MiB once imported."""
    from ddl_core.compiled import completion
    return completion


def hint_spacing(valid: BoolMap, axis: int) -> float:
    """The median distance (px) between neighbouring runs of hints along ``axis`` (1: within rows, 0:
    within columns; gaps of one pixel, inside a run, do not count), from every 4th line that has a
    hint; 1 where every gap is one pixel, 0 with fewer than two hints on any of those lines."""
    lines = valid if axis == 1 else valid.T
    lines = np.ascontiguousarray(lines[np.flatnonzero(lines.any(axis=1))[::4]])
    index = np.flatnonzero(lines.ravel())
    if index.size < 2:
        return 0.0
    gaps = np.diff(index)
    line = index // lines.shape[1]
    gaps = gaps[line[1:] == line[:-1]]
    if not gaps.size:
        return 0.0
    between = gaps[gaps > 1]
    return float(np.median(between)) if between.size else 1.0


def complete_sparse_depth(depth: FloatMap, sigma: FloatMap | float, camera: StereoCamera, *,
                          stereo_depth: FloatMap | None = None, stereo_sigma: FloatMap | None = None,
                          gap_factor: float = 2.5, surface_tolerance: float = 0.02,
                          stereo_gate_sigmas: float = 3.0, stereo_gate_px: float = 4.0,
                          confident_px: float = CONFIDENT_STEREO_PX, outlier_sigmas: float = 3.0,
                          outlier_min_px: float = 2.0, distance_sigma: float = 2e-4,
                          edge_sigma: float = 0.005, unknown_gap_factor: float = 1.5,
                          past_last: float = 0.5, image: npt.NDArray[np.floating] | None = None,
                          stereo_vote: float = 0.04, stereo_objects_between_lines: bool = False) -> Completion:
    """Sparse ``depth`` (metres, NaN: none; ``sigma`` its 1-sigma error, a map or one value) carried
    to the pixels between (the module's steps 1 and 2), guided by ``stereo_depth`` / ``stereo_sigma``.

    Lines of hints are ``gap_factor`` times their typical spacing apart at most (``hint_spacing``;
    2.5 bridges one lost point), ``unknown_gap_factor`` times where stereo has no estimate (1.5: no
    lost point; a gap of sky between two objects at one depth is not bridged); past the last hint of
    a line, ``past_last`` of a spacing where stereo agrees. Stereo agrees with a candidate within
    ``stereo_gate_sigmas`` of its disparity sigma, at least ``stereo_gate_px`` px; it is confident
    where its disparity sigma is below ``confident_px``. ``distance_sigma``: metres of sigma per
    metre of depth per pixel from the hint; ``edge_sigma``: of the depth change across an edge.

    ``image``: the left image ((H, W, C) or (H, W), values in [0, 1]). With it, a gap across a depth
    edge is split once where the colours change (``ddl_core.compiled.completion.carry_lines``;
    ``stereo_vote`` is what stereo's side for one pixel weighs, in the units of the colour distance:
    the mean absolute channel difference; non-finite colours count as no evidence), and every pixel
    of it stereo has an estimate for takes its side's value; without
    it, each pixel takes the side stereo is nearer to, where stereo agrees with it.

    Along a line of hints (a row), confident stereo that sees something else between two hints of one
    surface keeps its value (an object no hint hit: a pole between two points). Between the lines
    (along the columns, from the completed rows), the lines are trusted over it unless
    ``stereo_objects_between_lines``: there, confident stereo that disagreed was mostly stereo's own
    spread of a near object at an edge (docs/benchmarks.md, "LiDAR"); an object thinner than the
    lines' spacing that no line hit is then lost, as it is to the LiDAR. The defaults were chosen on
    the selection road scenes (docs/benchmarks.md, "LiDAR").
    """
    depth = np.asarray(depth, np.float32)
    if depth.shape != (camera.height, camera.width):
        raise ValueError(f'sparse depth is {depth.shape[1]}x{depth.shape[0]}, the camera {camera.width}x{camera.height}')
    fb = camera.focal_baseline
    if stereo_depth is None:
        stereo_depth = np.full(depth.shape, np.nan, np.float32)
        stereo_sigma = np.full(depth.shape, np.inf, np.float32)
    elif stereo_sigma is None or stereo_depth.shape != depth.shape or stereo_sigma.shape != depth.shape:
        raise ValueError("stereo_depth needs a stereo_sigma, both of the sparse depth's size")
    # Every map writable and C-ordered (and a stand-in image without one): the loops compile once.
    stereo_sigma = writable_c_float32(stereo_sigma, depth.shape)
    with np.errstate(invalid='ignore', divide='ignore'):
        stereo_inverse = writable_c_float32(1.0 / np.asarray(stereo_depth, np.float32), depth.shape)
        stereo_inverse[~(np.isfinite(stereo_sigma) & np.isfinite(stereo_inverse) & (stereo_inverse > 0))] = np.nan
    use_colour = image is not None
    colour = np.zeros((*depth.shape, 1), np.float32)
    if image is not None:
        pixels = np.asarray(image, np.float32)
        if pixels.shape[:2] != depth.shape or pixels.ndim not in (2, 3):
            raise ValueError(f'the image is {pixels.shape}, the sparse depth {depth.shape}: (H, W) or (H, W, C) of it')
        colour = writable_c_float32(pixels.reshape(*depth.shape, -1), (*depth.shape, pixels.size // depth.size))
    # The hints' own pixels only (a few percent): step 1, hints that confident stereo contradicts.
    sigma_map = np.broadcast_to(np.asarray(sigma, np.float32), depth.shape)
    with np.errstate(invalid='ignore'):
        hint = np.flatnonzero(np.isfinite(depth) & (depth > 0) & np.isfinite(sigma_map))
    hint_depth = depth.ravel()[hint]
    hint_sigma = sigma_map.ravel()[hint]
    hint_inverse = 1.0 / hint_depth
    s_inverse = stereo_inverse.ravel()[hint]
    with np.errstate(invalid='ignore'):
        s_pixels = stereo_sigma.ravel()[hint] * fb * s_inverse * s_inverse       # stereo's disparity sigma
        combined = np.hypot(s_pixels, hint_sigma * fb * hint_inverse * hint_inverse)
        contradicted = (s_pixels < confident_px) & (np.abs(hint_inverse - s_inverse) * fb
                                                    > np.maximum(outlier_sigmas * combined, outlier_min_px))
    outliers = np.zeros(depth.shape, bool)
    outliers.ravel()[hint[contradicted]] = True
    kept = hint[~contradicted]
    inverse = np.full(depth.shape, np.nan, np.float32)
    inverse.ravel()[kept] = hint_inverse[~contradicted]
    sig = np.full(depth.shape, np.inf, np.float32)
    sig.ravel()[kept] = hint_sigma[~contradicted]
    measured = np.zeros(depth.shape, bool)
    measured.ravel()[kept] = True
    loops = _loops()
    # Plain floats: an int given for one would compile the loops anew (some seconds).
    options = tuple(float(value) for value in (fb, stereo_gate_sigmas, stereo_gate_px, confident_px))
    shape = tuple(float(value) for value in (gap_factor, surface_tolerance, distance_sigma, edge_sigma,
                                             unknown_gap_factor, past_last))
    along = hint_spacing(measured, axis=1)
    if along:
        loops.carry_lines(inverse, sig, stereo_inverse, stereo_sigma, colour, use_colour, *options, along, *shape,
                          True, float(stereo_vote))
    across = hint_spacing(np.isfinite(inverse), axis=0)     # between the scan lines, now runs
    if across:
        # The transposes are views: the same kernel walks the columns.
        loops.carry_lines(inverse.T, sig.T, stereo_inverse.T, stereo_sigma.T, colour.transpose(1, 0, 2), use_colour,
                          *options, across, *shape, bool(stereo_objects_between_lines), float(stereo_vote))
    with np.errstate(divide='ignore', invalid='ignore'):
        out = np.ascontiguousarray(1.0 / inverse, dtype=np.float32)
    return Completion(depth=out, sigma=sig, measured=measured, outliers=outliers)


def fuse_depths(stereo_depth: FloatMap, stereo_sigma: FloatMap, other_depth: FloatMap, other_sigma: FloatMap, *,
                sigmas: float = 3.0) -> Fused:
    """Per pixel: the inverse-variance mean of two depth estimates (and its sigma) where they agree
    within ``sigmas`` combined sigmas; the one with the smaller sigma where they do not; the one
    that answers where only one does (a depth answers where it and its sigma are finite)."""
    shape = np.shape(stereo_depth)
    if len(shape) != 2:
        raise ValueError(f'fuse_depths takes (H, W) maps, got {shape}')
    # (A scalar or a row of sigmas broadcasts, as a whole-array expression would.)
    maps = [writable_c_float32(values, shape).reshape(-1)
            for values in (stereo_depth, stereo_sigma, other_depth, other_sigma)]
    depth = np.empty(maps[0].size, np.float32)
    sigma = np.empty(maps[0].size, np.float32)
    from_hints = np.empty(maps[0].size, np.bool_)
    _loops().fuse(*maps, float(sigmas), depth, sigma, from_hints)
    return Fused(depth=depth.reshape(shape), sigma=sigma.reshape(shape), from_hints=from_hints.reshape(shape))


def warm_up() -> None:
    """Load (or compile: about 7 s where no cache is found) the compiled loops now, on a tiny image,
    rather than on the first set that needs them (the node calls this when a LiDAR's hints will be
    completed)."""
    camera = StereoCamera(fx=2.0, fy=2.0, cx_left=4.0, cx_right=4.0, cy=4.0, baseline=0.1, width=8, height=8)
    hints = np.full((8, 8), np.nan, np.float32)
    hints[::2, ::2] = 1.0
    stereo = np.ones((8, 8), np.float32)
    for image in (None, np.zeros((8, 8, 3), np.float32)):
        completion = complete_sparse_depth(hints, 0.01, camera, stereo_depth=stereo, stereo_sigma=stereo * 0.01,
                                           image=image)
        fuse_depths(stereo, stereo * 0.01, completion.depth, completion.sigma)

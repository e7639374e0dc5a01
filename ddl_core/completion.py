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

The passes and the fusion are loops compiled by numba (``cache=True``: the first call of a process
that finds no cache compiles them, about 7 s; later ones load them in about 0.5 s), 5-10x faster
than the whole-array numpy version they replaced, with the same depths.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from ddl_core.geometry import StereoCamera

__all__ = ['CONFIDENT_STEREO_PX', 'Completion', 'Fused', 'complete_sparse_depth', 'fuse_depths', 'hint_spacing']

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


@numba.njit(cache=True, nogil=True, error_model='numpy')
def _carry_lines(inverse, sigma, stereo_inverse, stereo_sigma, colour, use_colour, focal_baseline,  # type: ignore[no-untyped-def]
                 gate_sigmas, gate_px, confident_px, spacing, gap_factor, surface_tolerance, distance_sigma,
                 edge_sigma, unknown_gap_factor, past_last, stereo_veto, stereo_vote):
    """One pass of the completion along the rows of (H, W) ``inverse`` (1/Z, NaN: none) and ``sigma``
    (metres), in place (a view's rows: a transpose's are the columns); ``stereo_inverse`` (NaN: no
    estimate) and ``stereo_sigma`` are stereo's, ``colour`` (H, W, C) the image's (``use_colour``).

    Per line, the hints are the values there at the start. Two neighbouring hints are on one surface
    where their inverse depths agree within ``surface_tolerance`` (relative), or where the line
    through one of them and the next hint beyond it reaches the other (a slanted surface: a road seen
    across its scan lines). Stereo agrees with a value within ``gate_sigmas`` of its disparity sigma,
    at least ``gate_px``; it is confident below ``confident_px`` of disparity sigma.
    """
    lines, width = inverse.shape
    channels = colour.shape[2]
    at = np.empty(width, np.int64)          # the line's hints: columns and values
    value = np.empty(width, np.float32)
    limit = gap_factor * spacing - 1        # the widest gap bridged
    unknown_span = unknown_gap_factor * spacing
    reach = int(past_last * spacing)
    for line in range(lines):
        count = 0
        for x in range(width):
            q = inverse[line, x]
            if q == q:
                at[count] = x
                value[count] = q
                count += 1
        if count == 0:
            continue
        for k in range(count - 1):
            left, right = at[k], at[k + 1]
            gap = right - left - 1
            if gap < 1 or gap > limit:
                continue
            q_left, q_right = value[k], value[k + 1]
            span = np.float32(right - left)
            tolerance = surface_tolerance * max(q_left, q_right)
            same = abs(q_left - q_right) <= tolerance
            if not same and k >= 1:       # slanted: the line through the hint before the left one
                slope = (q_left - value[k - 1]) / np.float32(left - at[k - 1])
                same = abs(q_left + slope * span - q_right) <= tolerance
            if not same and k + 2 < count:
                slope = (value[k + 2] - q_right) / np.float32(at[k + 2] - right)
                same = abs(q_right - slope * span - q_left) <= tolerance
            if same:
                for x in range(left + 1, right):
                    to_left, to_right = x - left, right - x
                    linear = q_left + (np.float32(to_left) / span) * (q_right - q_left)
                    s_q = stereo_inverse[line, x]
                    if s_q == s_q:
                        if stereo_veto:
                            # Confident stereo that sees something else between: an object no hint hit.
                            pixels = stereo_sigma[line, x] * focal_baseline * s_q * s_q
                            if pixels < confident_px:
                                gate = max(gate_sigmas * pixels, gate_px) / focal_baseline
                                if not abs(linear - s_q) <= gate:
                                    continue
                    elif span > unknown_span:
                        continue              # no estimate and a hint lost between: no surface (sky)
                    if to_right < to_left:
                        inverse[line, x] = linear
                        sigma[line, x] = sigma[line, right] + distance_sigma * to_right / linear
                    else:
                        inverse[line, x] = linear
                        sigma[line, x] = sigma[line, left] + distance_sigma * to_left / linear
                continue
            # A depth edge: the sigma grows with the depth change (where the edge lies is known
            # only to about a pixel).
            jump = abs(1.0 / q_left - 1.0 / q_right)
            split = -1                        # pixels up to left + split take the left side
            if use_colour:
                # One split, where the colours change: the least sum of each pixel's colour distance
                # to its side's hint pixel, plus stereo_vote for each pixel stereo places on the
                # other side. Splitting at 0 (all right) costs 0; each pixel moved left adds its cost.
                total = 0.0
                lowest = 0.0
                split = 0
                for x in range(left + 1, right):
                    cost = 0.0
                    for channel in range(channels):
                        here = colour[line, x, channel]
                        cost += abs(here - colour[line, left, channel]) - abs(here - colour[line, right, channel])
                    s_q = stereo_inverse[line, x]
                    if s_q == s_q:
                        cost += -stereo_vote if abs(q_left - s_q) <= abs(q_right - s_q) else stereo_vote
                    total += cost
                    if total < lowest:
                        lowest = total
                        split = x - left
            for x in range(left + 1, right):
                s_q = stereo_inverse[line, x]
                if not s_q == s_q:
                    continue                  # never into stereo's unknown
                to_left = x - left
                if use_colour:
                    take_left = to_left <= split
                else:
                    # Without the image: the side stereo is nearer to, if it agrees with it.
                    pixels = stereo_sigma[line, x] * focal_baseline * s_q * s_q
                    gate = max(gate_sigmas * pixels, gate_px) / focal_baseline
                    gap_left, gap_right = abs(q_left - s_q), abs(q_right - s_q)
                    if gap_left <= gap_right and gap_left <= gate:
                        take_left = True
                    elif gap_right < gap_left and gap_right <= gate:
                        take_left = False
                    else:
                        continue
                if take_left:
                    inverse[line, x] = q_left
                    sigma[line, x] = sigma[line, left] + distance_sigma * to_left / q_left + edge_sigma * jump
                else:
                    inverse[line, x] = q_right
                    sigma[line, x] = sigma[line, right] + distance_sigma * (right - x) / q_right + edge_sigma * jump
        # Past the last hint of a line (an object's top, an image border) or of a gap not bridged: the
        # nearest hint's value up to past_last of a spacing away, where stereo agrees with it; never
        # into stereo's unknown (sky). Stereo spreads an object into the sky beside it, so further out
        # its agreement made sky phantoms. Before a hint first: reached from both sides, a pixel takes
        # the hint after it.
        for k in range(count):
            source = at[k]
            if k == 0:
                room = source
            else:
                room = source - at[k - 1] - 1
                if room <= limit:
                    continue                  # bridged (or no gap)
            _carry_past(inverse, sigma, stereo_inverse, stereo_sigma, line, source, value[k], -1, min(room, reach),
                        focal_baseline, gate_sigmas, gate_px, distance_sigma)
        for k in range(count):
            source = at[k]
            if k == count - 1:
                room = width - 1 - source
            else:
                room = at[k + 1] - source - 1
                if room <= limit:
                    continue
            _carry_past(inverse, sigma, stereo_inverse, stereo_sigma, line, source, value[k], 1, min(room, reach),
                        focal_baseline, gate_sigmas, gate_px, distance_sigma)


@numba.njit(cache=True, nogil=True, error_model='numpy')
def _carry_past(inverse, sigma, stereo_inverse, stereo_sigma, line, source, q_source, step, steps,  # type: ignore[no-untyped-def]
                focal_baseline, gate_sigmas, gate_px, distance_sigma):
    """``steps`` pixels from the hint at ``source`` in the direction ``step``: its value where the
    pixel has none yet and stereo agrees with it."""
    for distance in range(1, steps + 1):
        x = source + step * distance
        if inverse[line, x] == inverse[line, x]:
            continue
        s_q = stereo_inverse[line, x]
        pixels = stereo_sigma[line, x] * focal_baseline * s_q * s_q
        gate = max(gate_sigmas * pixels, gate_px) / focal_baseline
        if abs(q_source - s_q) <= gate:       # False where stereo has no estimate (NaN)
            inverse[line, x] = q_source
            sigma[line, x] = sigma[line, source] + distance_sigma * distance / q_source


def complete_sparse_depth(depth: FloatMap, sigma: FloatMap | float, camera: StereoCamera, *,
                          stereo_depth: FloatMap | None = None, stereo_sigma: FloatMap | None = None,
                          gap_factor: float = 2.5, surface_tolerance: float = 0.02,
                          stereo_gate_sigmas: float = 3.0, stereo_gate_px: float = 4.0,
                          confident_px: float = CONFIDENT_STEREO_PX, outlier_sigmas: float = 3.0,
                          outlier_min_px: float = 2.0, distance_sigma: float = 2e-4,
                          edge_sigma: float = 0.005, unknown_gap_factor: float = 1.5,
                          past_last: float = 0.5, image: npt.NDArray[np.floating] | None = None,
                          stereo_vote: float = 0.12, stereo_objects_between_lines: bool = False) -> Completion:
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
    edge is split once where the colours change (``_split_edges``; ``stereo_vote`` is what stereo's
    side for one pixel weighs, in the units of a colour distance: the sum of absolute channel
    differences), and every pixel of it stereo has an estimate for takes its side's value; without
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
    with np.errstate(invalid='ignore', divide='ignore'):
        stereo_inverse = np.asarray(1.0 / stereo_depth, np.float32)
        stereo_inverse[~(np.isfinite(stereo_sigma) & np.isfinite(stereo_inverse) & (stereo_inverse > 0))] = np.nan
    stereo_sigma = np.asarray(stereo_sigma, np.float32)
    use_colour = image is not None
    colour = np.zeros((1, 1, 1), np.float32)
    if image is not None:
        colour = np.asarray(image, np.float32)
        if colour.shape[:2] != depth.shape or colour.ndim not in (2, 3):
            raise ValueError(f'the image is {colour.shape}, the sparse depth {depth.shape}: (H, W) or (H, W, C) of it')
        colour = colour.reshape(*depth.shape, -1)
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
    options = (fb, stereo_gate_sigmas, stereo_gate_px, confident_px)
    shape = (gap_factor, surface_tolerance, distance_sigma, edge_sigma, unknown_gap_factor, past_last)
    along = hint_spacing(measured, axis=1)
    if along:
        _carry_lines(inverse, sig, stereo_inverse, stereo_sigma, colour, use_colour, *options, along, *shape,
                     True, stereo_vote)
    across = hint_spacing(np.isfinite(inverse), axis=0)     # between the scan lines, now runs
    if across:
        # The transposes are views: the same kernel walks the columns.
        _carry_lines(inverse.T, sig.T, stereo_inverse.T, stereo_sigma.T, colour.transpose(1, 0, 2), use_colour,
                     *options, across, *shape, stereo_objects_between_lines, stereo_vote)
    with np.errstate(divide='ignore', invalid='ignore'):
        out = np.ascontiguousarray(1.0 / inverse, dtype=np.float32)
    return Completion(depth=out, sigma=sig, measured=measured, outliers=outliers)


def fuse_depths(stereo_depth: FloatMap, stereo_sigma: FloatMap, other_depth: FloatMap, other_sigma: FloatMap, *,
                sigmas: float = 3.0) -> Fused:
    """Per pixel: the inverse-variance mean of two depth estimates (and its sigma) where they agree
    within ``sigmas`` combined sigmas; the one with the smaller sigma where they do not; the one
    that answers where only one does (a depth answers where it and its sigma are finite)."""
    shape = np.shape(stereo_depth)
    maps = [np.ascontiguousarray(np.asarray(values, np.float32).reshape(-1))
            for values in (stereo_depth, stereo_sigma, other_depth, other_sigma)]
    if any(values.size != maps[0].size for values in maps) or len(shape) != 2:
        raise ValueError('fuse_depths takes four (H, W) maps of one size')
    depth = np.empty(maps[0].size, np.float32)
    sigma = np.empty(maps[0].size, np.float32)
    from_hints = np.empty(maps[0].size, np.bool_)
    _fuse(*maps, float(sigmas), depth, sigma, from_hints)  # type: ignore[call-arg]
    return Fused(depth=depth.reshape(shape), sigma=sigma.reshape(shape), from_hints=from_hints.reshape(shape))


@numba.njit(cache=True, nogil=True, error_model='numpy')
def _fuse(stereo_depth, stereo_sigma, other_depth, other_sigma, sigmas, depth, sigma, from_hints):  # type: ignore[no-untyped-def]
    for i in range(depth.size):
        z_stereo, s_stereo, z_other, s_other = stereo_depth[i], stereo_sigma[i], other_depth[i], other_sigma[i]
        stereo_ok = np.isfinite(z_stereo) and np.isfinite(s_stereo)
        other_ok = np.isfinite(z_other) and np.isfinite(s_other)
        if stereo_ok and other_ok:
            v_stereo, v_other = s_stereo * s_stereo, s_other * s_other
            total = v_stereo + v_other
            if abs(z_stereo - z_other) <= sigmas * np.sqrt(total):
                # (z1 / s1^2 + z2 / s2^2) / (1 / s1^2 + 1 / s2^2), written without the reciprocals;
                # two exact estimates (both sigmas 0) give their mean.
                if total == 0:
                    depth[i], sigma[i] = 0.5 * (z_stereo + z_other), 0.0
                else:
                    depth[i] = (z_stereo * v_other + z_other * v_stereo) / total
                    sigma[i] = np.sqrt(v_stereo * v_other / total)
                from_hints[i] = True
                continue
        if other_ok and (not stereo_ok or s_other < s_stereo):
            depth[i], sigma[i], from_hints[i] = z_other, s_other, True
        else:
            depth[i], sigma[i], from_hints[i] = z_stereo, s_stereo, False

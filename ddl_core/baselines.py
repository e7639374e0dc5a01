"""Classical reference: OpenCV semi-global matching, converted to depth with the same camera.

The configuration is the strongest we found for OpenCV's SGBM on these pairs (3-way mode on the
colour images, P1/P2 for three channels, left-right check, uniqueness and speckle filter). A
grey-image SGBM with one channel's P1/P2 is less dense and less accurate: a weaker baseline that
flatters any method compared against it.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.geometry import StereoCamera
from ddl_core.search_window import SearchWindow, multiple_of_16, search_window

__all__ = ['BAND_ABOVE', 'PHASE_AGREEMENT', 'WHOLE_WINDOW', 'BandedMatches', 'Matches', 'banded_sgbm_disparity',
           'sgbm_depth', 'sgbm_disparity', 'sgbm_matches', 'shifted_right', 'smooth_disparity']

#: ``banded_sgbm_disparity`` bands only a window wider than this many bands (a narrower one is
#: matched whole at full size): on the Motorcycle pair at 1-6 m (176 disparities) and 0.8-6 m (224)
#: the whole window was more accurate in the default on SGBM's pixels (0.93 vs 0.96 x SGBM) and
#: faster or about as fast (1227 vs 1533 ms a frame at 176, 1499 vs 1427 at 224): the band pays
#: off on wide windows (the road's 560).
BAND_ABOVE = 2
#: Disparities up to which a window is matched whole at full size however narrow the band
#: (``BAND_ABOVE`` x the default band of 128): a depth mode's narrower band saves time on the wide
#: windows of a road (560), not on the narrow ones of a room or a close-up pair, where the half-size
#: pass would cost precision (the Motorcycle pair, 80 disparities, banded at 32: 1.32x SGBM's error
#: on its pixels instead of 0.95x; docs/benchmarks.md, "Depth modes").
WHOLE_WINDOW = BAND_ABOVE * 128

#: Phases (``sgbm_disparity(phases=n)``) further apart than this (px) at a pixel leave it without a match.
PHASE_AGREEMENT = 1.0


def shifted_right(image: npt.NDArray[np.uint8], shift: float) -> npt.NDArray[np.uint8]:
    """``image`` resampled at columns x + ``shift`` (0 <= shift < 1 px; linear, the last column repeated).

    A point at column x_r of ``image`` is at x_r - shift in the result, so a disparity matched
    against it is larger by ``shift``.
    """
    if not 0 <= shift < 1:
        raise ValueError(f'shift must be in [0, 1) px, got {shift}')
    if shift == 0:
        return image
    source = image.astype(np.float32)
    following = np.concatenate((source[:, 1:], source[:, -1:]), axis=1)
    return np.asarray(np.clip((1.0 - shift) * source + shift * following + 0.5, 0, 255), np.uint8)


def sgbm_disparity(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], window: SearchWindow, *,
                   block_size: int = 5, pad: bool = True, phases: int = 1) -> npt.NDArray[np.float32]:
    """Disparity x_l - x_r (px, NaN where SGBM has no match) from OpenCV StereoSGBM in 3-way mode.

    The search covers ``window`` (``ddl_core.search_window.search_window``: the depth range's
    disparities, for any principal-point offset). OpenCV gives no match in the first
    minDisparity + numDisparities columns, although most of them see something far enough to have
    its match inside the right image; ``pad`` (the default) extends both images to the left by that
    many replicated columns, so those pixels are matched too (the left-right check and uniqueness
    reject most matches that would need the padding). On the outside road scenes this takes SGBM
    from 0.38 to 0.97 density at 1-80 m (bench/guided.py).

    ``phases`` > 1 cancels most of SGBM's sub-pixel bias (its parabola fit pulls disparities toward
    whole pixels; Shimizu and Okutomi, "Sub-pixel estimation error cancellation on area-based
    matching", IJCV 2005): SGBM also matches the pair with the right image shifted by k / phases px
    (``shifted_right``, k = 1 .. phases - 1), each result is shifted back, and a pixel gets their
    mean where all of them match within ``PHASE_AGREEMENT`` px of each other (none otherwise). Each
    phase costs one more SGBM. As the guided default's hints (``ddl_core.guidance.sgbm_hints``:
    banded, smoothed) on the 8 selection road scenes (``bench/guided.py --phases 1 2 3 --road 8
    --road-seed 7100000``) two phases take SGBM's error on its own pixels from 0.451 to 0.378 m
    (beyond 40 m 1.23 -> 1.03 m; three phases 0.362 m) and on the Motorcycle pair from 0.051 to
    0.047 m, for 1 % fewer matches. Cubic or Lanczos resampling instead of linear gave about the
    same; shifting both images by a quarter pixel each way was worse (docs/history.md).
    """
    return sgbm_matches(left, right, window, block_size=block_size, pad=pad, phases=phases).disparity


class Matches(NamedTuple):
    """SGBM's matches (px, NaN = none): ``disparity`` passed every test (phases agreeing, the band's
    support); ``raw``: SGBM's own answer (its left-right check, uniqueness and speckle filter, phase 0)
    wherever it gave one, for the pixels those further tests reject."""

    disparity: npt.NDArray[np.float32]
    raw: npt.NDArray[np.float32]


def sgbm_matches(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], window: SearchWindow, *,
                 block_size: int = 5, pad: bool = True, phases: int = 1) -> Matches:
    """``sgbm_disparity``'s result and SGBM's raw matches (``Matches``), from the same SGBM runs."""
    if isinstance(phases, bool) or int(phases) != phases or phases < 1:
        raise ValueError(f'phases must be a whole number >= 1, got {phases!r}')
    if left.shape[1] != window.width:
        raise ValueError(f'the window is for a {window.width}-px image, the pair is {left.shape[1]} px wide')
    if not window.fits(pad=pad):
        raise ValueError(f'OpenCV cannot search disparities {window.min_disparity}..{window.max_disparity} '
                         f'in a {window.width}-px image{"" if pad else " unpadded"}')
    phases = int(phases)
    if phases > 1:
        matches = np.stack([_opencv_sgbm(left, shifted_right(right, k / phases), window,
                                         block_size=block_size, pad=pad) - k / phases
                            for k in range(phases)])
        everywhere = np.all(np.isfinite(matches), axis=0)
        with np.errstate(invalid='ignore'):
            spread = matches.max(axis=0) - matches.min(axis=0)
            agreed = everywhere & (spread < PHASE_AGREEMENT)
        return Matches(np.where(agreed, matches.mean(axis=0), np.float32(np.nan)).astype(np.float32), matches[0])
    disparity = _opencv_sgbm(left, right, window, block_size=block_size, pad=pad)
    return Matches(disparity, disparity)


def _opencv_sgbm(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], window: SearchWindow, *,
                 block_size: int, pad: bool) -> npt.NDArray[np.float32]:
    border, right_border = window.pad_columns(pad=pad), window.right_pad_columns(pad=pad)
    if border or right_border:
        left, right = (np.asarray(cv2.copyMakeBorder(image, 0, 0, border, right_border, cv2.BORDER_REPLICATE), np.uint8)
                       for image in (left, right))
    channels = left.shape[2] if left.ndim == 3 else 1
    matcher = cv2.StereoSGBM.create(
        minDisparity=window.min_disparity, numDisparities=window.num_disparities,
        blockSize=block_size, P1=8 * channels * block_size ** 2, P2=32 * channels * block_size ** 2,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    fixed_point = matcher.compute(np.ascontiguousarray(left), np.ascontiguousarray(right))  # disparity * 16
    valid = fixed_point > (matcher.getMinDisparity() - 1) * 16
    disparity = np.where(valid, fixed_point.astype(np.float32) / 16.0, np.float32(np.nan)).astype(np.float32)
    disparity = disparity[:, border:border + window.width]
    if right_border:
        # The right padding is there for pixels whose match lies inside the right image; a match
        # right of it is the padding's guess (it doubled SGBM's error on a pair with a 135 px offset).
        columns = np.arange(window.width, dtype=np.float32)[None, :]
        with np.errstate(invalid='ignore'):
            disparity = np.where(columns - disparity > window.width - 1, np.float32(np.nan), disparity)
    return np.ascontiguousarray(disparity, dtype=np.float32)


class BandedMatches(NamedTuple):
    disparity: npt.NDArray[np.float32]
    from_half_size: npt.NDArray[np.bool_]
    raw: npt.NDArray[np.float32]


def banded_sgbm_disparity(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera, *,
                          min_depth: float, max_depth: float, full_size_disparities: int = 128,
                          margin: float = 8.0, phases: int = 1, window: SearchWindow | None = None) -> BandedMatches:
    """(disparity px, from_half_size, raw) over the range's window for a fraction of ``sgbm_disparity``'s cost.

    SGBM's cost grows with the disparities searched; the near end of a range needs most of them
    (1-80 m on an 881-wide image: 544), yet its depth needs the least disparity precision (dZ =
    Z^2 / fB * dd). So SGBM matches the pair at half size over the whole window, and at full size
    over its first ``full_size_disparities`` only, from the range's far end (a window of at most
    ``BAND_ABOVE`` bands, or ``WHOLE_WINDOW`` disparities, is matched whole at full size instead). A pixel whose half-size
    disparity lies within ``margin`` px of the band's end or beyond takes the half-size match (x2);
    any other takes the full-size match, if it has one inside the band within the range of the
    half-size matches around it (5x5, +-3 px: a plain per-pixel agreement, or +-1.5 px, lost good
    full-size matches at object edges and at range, where the half-size ones blur). ``from_half_size``
    marks the first kind; ``raw``: SGBM's own answers before those tests (``Matches``), the full-size
    band's phase 0 where it answers inside the band, the half-size match elsewhere. On the outside
    road scenes (1-80 m, 128 at full size) the hints cost 0.4 of the time, and the guided default
    is as accurate with them (docs/benchmarks.md). ``phases`` (``sgbm_disparity``) applies to the
    full-size band, where the range is far and a disparity's precision matters most. ``window``:
    the full-size window (default: the range's; ``ddl_core.guidance.sgbm_hints`` passes a capped one).
    """
    if full_size_disparities % 16 or full_size_disparities <= 0:
        raise ValueError(f'full_size_disparities must be a positive multiple of 16, got {full_size_disparities}')
    if margin < 0:
        raise ValueError(f'margin must be >= 0 px, got {margin}')
    window = window or search_window(camera, min_depth=min_depth, max_depth=max_depth)
    if window.num_disparities <= max(WHOLE_WINDOW, BAND_ABOVE * full_size_disparities):   # narrow: plain SGBM
        whole = sgbm_matches(left, right, window, phases=phases)
        return BandedMatches(whole.disparity, np.zeros(whole.disparity.shape, bool), whole.raw)
    height, width = left.shape[:2]
    size = (max(16, int(round(width * 0.5))), max(16, int(round(height * 0.5))))
    small = camera.resized(*size)
    small_pair = [np.asarray(cv2.resize(image, size, interpolation=cv2.INTER_AREA), np.uint8) for image in (left, right)]
    # The half-size pass covers the same window (and its cap, if any), in half-size pixels.
    half_window = search_window(small, min_depth=min_depth, max_depth=max_depth)
    reach = math.ceil((window.max_disparity + 1) / 2) + 1
    half = sgbm_disparity(small_pair[0], small_pair[1], half_window.band(multiple_of_16(reach - half_window.min_disparity + 1)))
    band = window.band(full_size_disparities)
    full, full_raw = sgbm_matches(left, right, band, phases=phases)
    # Half-size disparities in full-size pixels (the offset scales with the image too).
    half_up = np.asarray(cv2.resize(half, (width, height), interpolation=cv2.INTER_NEAREST), np.float32) * (width / small.width)
    band_end = band.min_disparity + band.num_disparities
    with np.errstate(invalid='ignore'):
        near = np.isfinite(half_up) & (half_up > band_end - margin)
        # A full-size match must fall within the range of the half-size ones around it (+-3 px):
        # an object nearer than the band still gets a (wrong) match inside it at full size, and
        # at half size often none; the neighbourhood's range keeps edges, where the half size blurs.
        kernel = np.ones((5, 5), np.uint8)
        highest = cv2.dilate(np.where(np.isfinite(half_up), half_up, -np.inf).astype(np.float32), kernel)
        lowest = cv2.erode(np.where(np.isfinite(half_up), half_up, np.inf).astype(np.float32), kernel)
        supported = (full >= lowest - 3.0) & (full <= highest + 3.0)
        in_band = np.isfinite(full) & ~near & (full < band_end - 1) & supported
        raw_in_band = np.isfinite(full_raw) & ~near & (full_raw < band_end - 1)
    disparity = np.where(in_band, full, np.where(near, half_up, np.nan)).astype(np.float32)
    return BandedMatches(disparity, near, np.where(in_band | raw_in_band, full_raw, half_up).astype(np.float32))


def smooth_disparity(disparity: npt.NDArray[np.floating], *, sigma: float = 3.0,
                     gate: float = 0.5) -> npt.NDArray[np.float32]:
    """A robust local mean of a disparity map (px, NaN = none), edge-preserving.

    SGBM's sub-pixel values carry noise of about 0.2 px that its 5x5 blocks leave spatially rough
    (and pixel-locked: its parabola fit favours whole pixels). Each match becomes the
    Gaussian-weighted mean (``sigma`` px) of its neighbours within ``gate`` px of the
    neighbourhood's mean, where enough of them are and the result stays within ``gate`` of its own
    value. A depth edge (neighbours more than ``gate`` apart) is left as it is; holes stay holes.
    On the 8 selection road scenes (bench/outside_scenes.py, seeds 7100000+) this takes SGBM's
    error on its own pixels from 0.50 to 0.45 m (the Motorcycle pair: 0.0512 -> 0.0506 m).
    """
    if not sigma > 0 or not gate > 0:
        raise ValueError(f'sigma and gate must be > 0, got {sigma} and {gate}')
    source = np.asarray(disparity, dtype=np.float32)
    valid = np.isfinite(source)
    values = np.where(valid, source, 0).astype(np.float32)

    def weighted_mean(weight: npt.NDArray[np.float32]) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        support = cv2.GaussianBlur(weight, (0, 0), sigma)
        total = cv2.GaussianBlur(values * weight, (0, 0), sigma)
        return np.asarray(total / np.maximum(support, 1e-3), np.float32), np.asarray(support, np.float32)

    neighbourhood, _ = weighted_mean(valid.astype(np.float32))
    inliers = valid & (np.abs(values - neighbourhood) < gate)
    robust, support = weighted_mean(inliers.astype(np.float32))
    keep = valid & (support > 0.3) & (np.abs(robust - values) < gate)
    return np.where(keep, robust, source).astype(np.float32)


def sgbm_depth(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera, *,
               min_depth: float, max_depth: float, block_size: int = 5, pad: bool = True,
               smoothing: float = 0.0, phases: int = 1) -> npt.NDArray[np.float32]:
    """Depth (m, NaN where SGBM has no match, or none in front of the camera) from ``sgbm_disparity``
    over the window of [min_depth, max_depth] (``search_window``; ``phases`` as there);
    ``smoothing`` > 0: through ``smooth_disparity`` with that sigma (px)."""
    window = search_window(camera, min_depth=min_depth, max_depth=max_depth, pad=pad)
    disparity = sgbm_disparity(left, right, window, block_size=block_size, pad=pad, phases=phases)
    if smoothing:
        disparity = smooth_disparity(disparity, sigma=smoothing)
    with np.errstate(invalid='ignore'):
        disparity = np.where(disparity - camera.cx_offset > 0, disparity, np.nan)
    return camera.disparity_to_depth(disparity).astype(np.float32)

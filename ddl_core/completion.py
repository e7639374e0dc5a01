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
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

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


@dataclass(frozen=True)
class _Stereo:
    """Stereo's evidence, flat (H*W) in the pass's orientation: 1/Z (NaN: no estimate) and its depth
    sigma (m); ``at`` gives, for some pixels, 1/Z, how far from it (in 1/Z) a candidate may be to agree
    (NaN where stereo has no estimate) and whether stereo is confident there."""

    inverse: FloatMap         # NaN also where the sigma is not finite
    sigma: FloatMap
    focal_baseline: float
    gate_sigmas: float
    gate_px: float
    confident_px: float
    colour: FloatMap | None = None      # (H*W, C) the left image, in the image's own orientation
    transposed_height: int = 0          # > 0: the pass runs on the transpose of an image this high
    stereo_vote: float = 0.0

    def colours(self, pixel: npt.NDArray[np.intp]) -> FloatMap:
        """The image's colours (N, C) at flat indices of the pass's orientation."""
        assert self.colour is not None
        if self.transposed_height:
            width = self.colour.shape[0] // self.transposed_height
            pixel = (pixel % self.transposed_height) * width + pixel // self.transposed_height
        return self.colour[pixel]

    def at(self, pixel: npt.NDArray[np.intp]) -> tuple[FloatMap, FloatMap, BoolMap]:
        inverse = self.inverse[pixel]
        with np.errstate(invalid='ignore', over='ignore'):
            pixels = self.sigma[pixel] * self.focal_baseline * inverse * inverse     # the disparity sigma
            gate = np.maximum(self.gate_sigmas * pixels, self.gate_px) / self.focal_baseline
            return inverse, gate.astype(np.float32), pixels < self.confident_px


def _runs(starts: npt.NDArray[np.intp], lengths: npt.NDArray[np.intp]
          ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """The flat indices of runs of ``lengths`` pixels from ``starts``, and each pixel's offset in its
    run (0 = the first); a run's own values reach its pixels by ``np.repeat(values, lengths)``."""
    offset = np.arange(int(lengths.sum()), dtype=np.int64) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    return np.repeat(starts, lengths) + offset, offset


def _split_edges(stereo: _Stereo, pixel: npt.NDArray[np.intp], offset: npt.NDArray[np.intp],
                 lengths: npt.NDArray[np.intp], left_hint: npt.NDArray[np.intp], right_hint: npt.NDArray[np.intp],
                 stereo_says_left: npt.NDArray[np.bool_], stereo_answers: npt.NDArray[np.bool_]) -> BoolMap:
    """For the pixels of gaps across a depth edge (runs of ``lengths`` from the hint at
    ``left_hint`` to the one at ``right_hint``; ``offset`` 0 next to the left one): True where the
    pixel takes the left hint's side. Each gap is split once, at the point that minimises, over its
    pixels, the colour distance (sum of absolute channel differences) to their side's hint pixel, plus
    ``stereo_vote`` for each pixel stereo places on the other side (an edge is one place, where the
    image changes: one split, not a vote per pixel, so a texture inside one side does not scatter it)."""
    run = np.repeat(np.arange(lengths.size), lengths)
    colour = stereo.colours(pixel)
    cost = (np.abs(colour - stereo.colours(left_hint)[run]).sum(axis=1)
            - np.abs(colour - stereo.colours(right_hint)[run]).sum(axis=1))
    cost += np.float32(stereo.stereo_vote) * np.where(stereo_answers, np.where(stereo_says_left, -1.0, 1.0), 0.0)
    # The cost of splitting after each pixel, relative to giving the whole gap to the right side (0).
    prefix = np.cumsum(cost)
    starts = np.cumsum(lengths) - lengths
    prefix -= np.concatenate([[0.0], prefix])[starts][run]
    lowest = np.minimum.reduceat(prefix, starts)
    beyond = np.iinfo(np.int64).max
    first = np.minimum.reduceat(np.where(prefix == lowest[run], offset + 1, beyond), starts)
    split = np.where(lowest < 0, first, 0)
    return offset < split[run]


def _carry_along_rows(inverse: FloatMap, sigma: FloatMap, stereo: _Stereo, *, spacing: float, gap_factor: float,
                      surface_tolerance: float, distance_sigma: float, edge_sigma: float,
                      unknown_gap_factor: float, past_last: float, stereo_veto: bool) -> None:
    """One pass of the completion along the rows of (H, W) ``inverse`` (1/Z, NaN: none) and ``sigma``
    (metres), in place. Two neighbouring hints are on one surface where their inverse depths agree
    within ``surface_tolerance`` (relative), or where the line through one of them and the next hint
    beyond it reaches the other (a slanted surface: a road seen across its scan lines). With
    ``stereo_veto``, confident stereo that sees something else between two hints of one surface keeps
    its own value there (an object no hint hit).

    Decisions are per pair of neighbouring hints; only the stereo tests are per pixel, on the pixels
    between (a whole-image masked select costs more than the arithmetic on these CPUs).
    """
    width = inverse.shape[1]
    flat_q, flat_s = inverse.ravel(), sigma.ravel()
    hints = np.flatnonzero(np.isfinite(flat_q))
    if hints.size < 1:
        return
    line = hints // width
    q_hints = flat_q[hints]
    # Pairs of neighbouring hints on one line, with a gap between them.
    pair = np.flatnonzero((line[1:] == line[:-1]) & (np.diff(hints) > 1))
    at_left, at_right = hints[pair], hints[pair + 1]
    gaps = at_right - at_left - 1
    q_left, q_right = q_hints[pair], q_hints[pair + 1]
    pair_line = line[pair]
    last_hint = hints.size - 1
    with np.errstate(invalid='ignore', divide='ignore'):
        tolerance = surface_tolerance * np.maximum(q_left, q_right)
        same = np.abs(q_left - q_right) <= tolerance
        span = (at_right - at_left).astype(np.float32)
        # Slanted: the line through the hint beyond the left one and the left one reaches the right
        # one (or the same from the right).
        beyond = np.maximum(pair - 1, 0)
        slope = (q_left - q_hints[beyond]) / (at_left - hints[beyond]).astype(np.float32)
        same |= (pair >= 1) & (line[beyond] == pair_line) & (np.abs(q_left + slope * span - q_right) <= tolerance)
        beyond = np.minimum(pair + 2, last_hint)
        slope = (q_hints[beyond] - q_right) / (hints[beyond] - at_right).astype(np.float32)
        same |= (pair + 2 <= last_hint) & (line[beyond] == pair_line) & (np.abs(q_right - slope * span - q_left) <= tolerance)
        jump = np.abs(1.0 / q_left - 1.0 / q_right)
    bridged = gaps <= gap_factor * spacing - 1

    # Between two hints: per pixel, the interpolation (one surface) or a side (an edge). The pairs'
    # values are repeated over their pixels (sequential copies: cheaper than gathers).
    chosen = np.flatnonzero(bridged)
    lengths = gaps[chosen]
    pixel, offset = _runs(at_left[chosen] + 1, lengths)
    span = np.repeat((lengths + 1).astype(np.float32), lengths)
    to_left_f = (offset + 1).astype(np.float32)
    to_right = span - to_left_f
    ql, qr = np.repeat(q_left[chosen], lengths), np.repeat(q_right[chosen], lengths)
    linear = ql + (to_left_f / span) * (qr - ql)
    s_inverse, gate, confident = stereo.at(pixel)
    one_surface = np.repeat(same[chosen], lengths)
    with np.errstate(invalid='ignore'):
        # One surface: the interpolation, unless (``stereo_veto``) confident stereo sees something
        # else between (an object no hint hit); stereo that is not confident is the hints' to correct.
        take_linear = one_surface & (~confident | (np.abs(linear - s_inverse) <= gate) | (not stereo_veto))
        # Where stereo has no estimate, only across a gap of no lost hint: a gap of sky between two
        # objects at one depth is not a surface.
        take_linear &= np.isfinite(s_inverse) | (span <= unknown_gap_factor * spacing)
        # An edge: the side stereo is nearer to, if it agrees with it (the sigma grows with the
        # depth change: where the edge lies, stereo knows only roughly).
        gap_left, gap_right = np.abs(ql - s_inverse), np.abs(qr - s_inverse)
        edge = ~one_surface
        if stereo.colour is None:
            take_left = edge & (gap_left <= gap_right) & (gap_left <= gate)
            take_right = edge & (gap_right < gap_left) & (gap_right <= gate)
        else:
            # With the image: one split per gap (``_split_edges``); every pixel stereo has an estimate
            # for takes its side's value (stereo fattens the nearer side at range: its own choice of
            # side was wrong for about one far pixel in three on the selection scenes).
            take_left = np.zeros(edge.shape, bool)
            edge_runs = ~same[chosen]
            if edge_runs.any():
                answers = np.isfinite(s_inverse[edge])
                take_left[edge] = _split_edges(stereo, pixel[edge], offset[edge], lengths[edge_runs],
                                               at_left[chosen][edge_runs], at_right[chosen][edge_runs],
                                               gap_left[edge] <= gap_right[edge], answers)
            take_right = edge & ~take_left & np.isfinite(s_inverse)
            take_left &= np.isfinite(s_inverse)
    value = linear * take_linear + ql * take_left + qr * take_right
    right_side = take_right | (take_linear & (to_right < to_left_f))
    base = np.where(right_side, np.repeat(flat_s[at_right[chosen]], lengths), np.repeat(flat_s[at_left[chosen]], lengths))
    distance = np.where(right_side, to_right, to_left_f)
    taken = take_linear | take_left | take_right
    with np.errstate(invalid='ignore', divide='ignore'):
        grown = base + distance_sigma * distance / value + edge_sigma * np.repeat(jump[chosen], lengths) * edge
    keep = pixel[taken]
    flat_q[keep] = value[taken]
    flat_s[keep] = grown[taken]

    # Past the last hint of a line (an object's top, an image border) or of a gap not bridged: the
    # nearest hint's value up to ``past_last`` of a spacing away, where stereo agrees with it; never
    # into stereo's unknown (sky). Stereo spreads an object into the sky beside it, so further out
    # its agreement made sky phantoms.
    reach = int(past_last * spacing)
    first = np.ones(hints.size, bool)
    first[1:] = line[1:] != line[:-1]
    last = np.ones(hints.size, bool)
    last[:-1] = line[1:] != line[:-1]
    open_left = ~bridged
    starts: list[npt.NDArray[np.intp]] = []
    counts: list[npt.NDArray[np.intp]] = []
    sources: list[npt.NDArray[np.intp]] = []
    # After a hint: the line's last, or the left end of a gap not bridged.
    after = np.concatenate([hints[last], at_left[open_left]])
    room = np.concatenate([width - 1 - hints[last] % width, gaps[open_left]])
    starts.append(after + 1)
    counts.append(np.minimum(room, reach))
    sources.append(after)
    # Before a hint: the line's first, or the right end of a gap not bridged.
    before = np.concatenate([hints[first], at_right[open_left]])
    room = np.concatenate([hints[first] % width, gaps[open_left]])
    count = np.minimum(room, reach)
    starts.append(before - count)
    counts.append(count)
    sources.append(before)
    run_lengths = np.concatenate(counts)
    pixel, _ = _runs(np.concatenate(starts), run_lengths)
    source = np.repeat(np.concatenate(sources), run_lengths)
    q_source = flat_q[source]
    s_inverse, gate, _ = stereo.at(pixel)
    with np.errstate(invalid='ignore'):
        near = np.abs(q_source - s_inverse) <= gate
    near &= ~np.isfinite(flat_q[pixel])       # (a pixel reached from both sides: one of the two, whole)
    distance = np.abs(pixel - source).astype(np.float32)
    keep = pixel[near]
    flat_q[keep] = q_source[near]
    flat_s[keep] = flat_s[source[near]] + distance_sigma * distance[near] / q_source[near]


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
    colour: FloatMap | None = None
    if image is not None:
        pixels = np.asarray(image, np.float32)
        if pixels.shape[:2] != depth.shape or pixels.ndim not in (2, 3):
            raise ValueError(f'the image is {pixels.shape}, the sparse depth {depth.shape}: (H, W) or (H, W, C) of it')
        colour = pixels.reshape(depth.size, -1)
    stereo = _Stereo(stereo_inverse.ravel(), np.asarray(stereo_sigma, np.float32).ravel(), fb, stereo_gate_sigmas,
                     stereo_gate_px, confident_px, colour=colour, stereo_vote=stereo_vote)
    # The hints' own pixels only (a few percent): step 1, hints that confident stereo contradicts.
    sigma_map = np.broadcast_to(np.asarray(sigma, np.float32), depth.shape)
    with np.errstate(invalid='ignore'):
        hint = np.flatnonzero(np.isfinite(depth) & (depth > 0) & np.isfinite(sigma_map))
    hint_depth = depth.ravel()[hint]
    hint_sigma = sigma_map.ravel()[hint]
    hint_inverse = 1.0 / hint_depth
    s_inverse, _, confident = stereo.at(hint)
    with np.errstate(invalid='ignore'):
        s_pixels = stereo.sigma[hint] * fb * s_inverse * s_inverse
        combined = np.hypot(s_pixels, hint_sigma * fb * hint_inverse * hint_inverse)
        contradicted = confident & (np.abs(hint_inverse - s_inverse) * fb > np.maximum(outlier_sigmas * combined,
                                                                                      outlier_min_px))
    outliers = np.zeros(depth.shape, bool)
    outliers.ravel()[hint[contradicted]] = True
    kept = hint[~contradicted]
    inverse = np.full(depth.shape, np.nan, np.float32)
    inverse.ravel()[kept] = hint_inverse[~contradicted]
    sig = np.full(depth.shape, np.inf, np.float32)
    sig.ravel()[kept] = hint_sigma[~contradicted]
    measured = np.zeros(depth.shape, bool)
    measured.ravel()[kept] = True
    options = dict(gap_factor=gap_factor, surface_tolerance=surface_tolerance, distance_sigma=distance_sigma,
                   edge_sigma=edge_sigma, unknown_gap_factor=unknown_gap_factor, past_last=past_last)
    along = hint_spacing(measured, axis=1)
    if along:
        _carry_along_rows(inverse, sig, stereo, spacing=along, stereo_veto=True, **options)
    across = hint_spacing(np.isfinite(inverse), axis=0)     # between the scan lines, now runs
    if across:
        inverse_t, sig_t = np.ascontiguousarray(inverse.T), np.ascontiguousarray(sig.T)
        stereo_t = dataclasses.replace(stereo, inverse=np.ascontiguousarray(stereo_inverse.T).ravel(),
                                       sigma=np.ascontiguousarray(np.asarray(stereo_sigma, np.float32).T).ravel(),
                                       transposed_height=depth.shape[0])
        _carry_along_rows(inverse_t, sig_t, stereo_t, spacing=across, stereo_veto=stereo_objects_between_lines,
                          **options)
        inverse, sig = inverse_t.T, sig_t.T
    with np.errstate(divide='ignore', invalid='ignore'):
        out = np.ascontiguousarray(1.0 / inverse, dtype=np.float32)
    return Completion(depth=out, sigma=np.ascontiguousarray(sig, dtype=np.float32), measured=measured,
                      outliers=outliers)


def fuse_depths(stereo_depth: FloatMap, stereo_sigma: FloatMap, other_depth: FloatMap, other_sigma: FloatMap, *,
                sigmas: float = 3.0) -> Fused:
    """Per pixel: the inverse-variance mean of two depth estimates (and its sigma) where they agree
    within ``sigmas`` combined sigmas; the one with the smaller sigma where they do not; the one
    that answers where only one does (a depth answers where it and its sigma are finite)."""
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        stereo_ok = np.isfinite(stereo_depth) & np.isfinite(stereo_sigma)
        other_ok = np.isfinite(other_depth) & np.isfinite(other_sigma)
        stereo_variance = stereo_sigma * stereo_sigma
        other_variance = other_sigma * other_sigma
        total = stereo_variance + other_variance
        agree = stereo_ok & other_ok & (np.abs(stereo_depth - other_depth) <= sigmas * np.sqrt(total))
        # (z1 / s1^2 + z2 / s2^2) / (1 / s1^2 + 1 / s2^2), written without the reciprocals; two exact
        # estimates (both sigmas 0) give their mean.
        exact = total == 0
        mean = np.where(exact, 0.5 * (stereo_depth + other_depth),
                        (stereo_depth * other_variance + other_depth * stereo_variance) / np.where(exact, 1.0, total))
        mean_sigma = np.sqrt(stereo_variance * other_variance / np.where(exact, 1.0, total))
        other_wins = other_ok & ~agree & (~stereo_ok | (other_sigma < stereo_sigma))
        depth = np.where(agree, mean, np.where(other_wins, other_depth, stereo_depth))
        sigma = np.where(agree, mean_sigma, np.where(other_wins, other_sigma, stereo_sigma))
    return Fused(depth=depth.astype(np.float32), sigma=sigma.astype(np.float32), from_hints=agree | other_wins)

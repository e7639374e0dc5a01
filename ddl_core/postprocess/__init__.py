"""What happens to the network's depth before it is published: one frozen object, one declared order.

``PostProcessing.apply`` runs, in this order:

1. **sub-pixel refinement** (``subpixel_radius``, ``ddl_core.subpixel``): ZNCC matching at the
   network input's full resolution around the network's disparity;
2. **hints** (``ddl_core.guidance``): a guided network's trust head decides per pixel whether
   the hint's own value is published (trust above ``hint_trust``; 0 keeps every hint); without
   one, a hint is kept where the network's disparity is within ``hint_agreement`` px of it;
   then **the classical check** (``classical_check``, SGBM hints): where SGBM answered but its
   further tests kept no hint, the network's depth stays only within its SU (+
   ``classical_tolerance`` px) of SGBM's answer, else SGBM's answer is published;
3. **the tests** that say "unknown": the texture test (``min_texture``, ``texture_margin``,
   ``texture_noise_ratio``; ``ddl_core.texture``) and the photometric consistency test
   (``max_photometric_error``; ``ddl_core.consistency``); unknown pixels get an infinite SU. For
   SGBM's own values (kept hints, the check's answers) the plain regions are those with at least
   ``hint_texture_share`` of their 9x9 square plain, grown by ``hint_texture_margin`` px only into
   the plain region's colour (``hint_texture_colour`` levels): the sky beside an edge, where
   matchers spread the foreground's depth, and not a low-textured far facade; a plain patch open
   to no image edge or within a ``hint_plain_patch`` px square is not plain for them (SGBM's
   values there are the surface's interpolation: ``ddl_core.texture.enclosed_patches``). Where
   the network's depth agreed with SGBM's answer, SGBM confirms it (step 4), and its own texture
   test skips such patches too;
4. **the no-estimate mask** (``no_estimate_mask``): not finite, a match outside the right image,
   saturated at either end of the range, SU above ``max_scale_uncertainty``, or unknown; for kept
   hints and confirmed depths only not finite, SU and unknown (a hint clamped to an end of the range is SGBM's match
   there; hints left of the right image were 0.021 m off on the Motorcycle pair);
5. **occlusion fill** (``occlusion_fill``, with hints; ``ddl_core.fill.occlusion_fill``): a run of
   the network's own depth between two published hints, as wide as the disparity jump between
   them with the farther on the left, is the strip the nearer object hides from the right camera;
   it takes the farther hint's depth (its SU at least the change);
6. **completion** (``hint_completion``, with sparse hints from a topic: a LiDAR's;
   ``ddl_core.completion``): the hints that confident stereo contradicts are dropped, the rest
   carried along surfaces to the pixels between (a depth edge between two hints placed where the
   left image's colour changes), never past the last hint into stereo's unknown (sky), and fused
   with the depth so far by inverse variance
   (the SU is the fused one);
7. **hole filling** (``fill_holes``; ``ddl_core.fill``): the KITTI background fill, filled pixels
   flagged and given an infinite SU.

Thresholds are off at 0. ``PostProcessing()`` is the node's default; ``PostProcessing.bare()``
the network as it is.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ddl_core.completion import complete_sparse_depth, fuse_depths
from ddl_core.consistency import photometric_error
from ddl_core.fill import background_fill, occlusion_fill
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import GUIDANCE_MODES, Hints, fuse_hints
from ddl_core.subpixel import refine_depth
from ddl_core.texture import enclosed_patches, plain_pixels, textureless_mask

__all__ = ['CLASSICAL_DISPARITY_SIGMA', 'PostProcessed', 'PostProcessing', 'check_against_classical', 'complete_and_fuse',
           'no_estimate_mask']

FloatMap = npt.NDArray[np.float32]
BoolMap = npt.NDArray[np.bool_]


class PostProcessed(NamedTuple):
    depth: FloatMap               # NaN where there is no estimate (before the fill)
    scale_uncertainty: FloatMap   # metres; inf where unknown or filled
    filled: BoolMap | None        # with fill_holes: where the depth was filled in
    hinted: BoolMap | None        # with hints: where the hint's own value was kept
    classical: BoolMap | None = None   # with SGBM hints: where SGBM's raw answer replaced the network's depth
    completed: BoolMap | None = None   # with sparse hints (completion): where the depth is, or is fused with, theirs
    hint_outliers: int = 0             # sparse hints dropped: confident stereo contradicted them


@dataclass(frozen=True)
class PostProcessing:
    """The estimator's per-pixel steps and their settings (validated once)."""

    guidance: str = 'auto'                  # where hints come from: auto | none | sgbm | topic | sgbm+topic
    hint_scale: float = 1.0                 # the size sgbm hints are matched at, (0, 1]
    hint_smoothing: float = 3.0             # px at the matching size; sgbm hints' robust smoothing; 0 = off
    hint_full_size_disparities: int = 128   # sgbm hints: disparities matched at full size, the rest at half; 0 = all
    hint_phases: int = 2                    # sgbm hints: shifted matches averaged against SGBM's sub-pixel bias; 1 = off
    hint_agreement: float = 1.0             # px; unguided checkpoints keep a hint this close (0 = never)
    hint_trust: float = 0.0                 # guided checkpoints keep a hint whose trust exceeds this (1 = none)
    classical_check: bool = True            # sgbm hints: the network's depth where SGBM answered agrees with it within SU
    classical_tolerance: float = 1.0        # px of disparity beyond the network's SU within which it agrees with SGBM
    hint_texture_margin: int = 5            # px around plain regions for SGBM's published values
    hint_texture_colour: float = 4.0        # levels: SGBM's values' margin grows only into the plain region's colour
    hint_texture_share: float = 0.4         # SGBM's values: plain where this share of the 9x9 around is (0 = per pixel)
    hint_plain_patch: int = 40              # px; SGBM's values stay in plain patches open to no edge or this small; 0 = never
    subpixel_radius: int = 0                # px; 0 = off
    min_texture: float = 0.15               # grey levels of RMS gradient; 0 = off
    texture_margin: int = 5                 # px around plain regions
    texture_noise_ratio: float = 0.13       # x the frame's noise sigma, where higher; 0 = off
    max_photometric_error: float = 0.0      # grey levels; 0 = off
    max_scale_uncertainty: float = 0.0      # metres; 0 = off
    occlusion_fill: bool = True             # with hints: occlusion strips take the background hint's depth
    hint_completion: bool = True            # a topic's sparse hints carried along surfaces, fused by uncertainty
    fill_holes: bool = False

    def __post_init__(self) -> None:
        if self.guidance not in GUIDANCE_MODES:
            raise ValueError(f'guidance must be one of {", ".join(GUIDANCE_MODES)}, got {self.guidance!r}')
        if not 0 < self.hint_scale <= 1:
            raise ValueError(f'hint_scale must be in (0, 1], got {self.hint_scale}')
        if not 0 <= self.hint_trust <= 1:
            raise ValueError(f'hint_trust must be in [0, 1] (1: keep none), got {self.hint_trust}')
        for name in ('hint_texture_share', 'hint_texture_colour', 'classical_tolerance', 'hint_smoothing',
                     'hint_agreement', 'subpixel_radius', 'min_texture', 'texture_margin', 'texture_noise_ratio',
                     'max_photometric_error', 'max_scale_uncertainty'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)) or not value >= 0:
                raise ValueError(f'{name} must be a number >= 0 (0 = off), got {value!r}')
        band = self.hint_full_size_disparities
        if isinstance(band, bool) or not isinstance(band, (int, float, np.integer)) or band != int(band) \
                or band < 0 or int(band) % 16:
            raise ValueError(f'hint_full_size_disparities must be 0 or a positive multiple of 16, got {band!r}')
        object.__setattr__(self, 'hint_full_size_disparities', int(band))
        phases = self.hint_phases
        if isinstance(phases, bool) or not isinstance(phases, (int, np.integer)) or not 1 <= phases <= 4:
            raise ValueError(f'hint_phases must be a whole number in [1, 4] (1 = off), got {phases!r}')
        object.__setattr__(self, 'hint_phases', int(phases))
        for name in ('subpixel_radius', 'texture_margin', 'hint_texture_margin', 'hint_plain_patch'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer)) or int(value) != value \
                    or value < 0:
                raise ValueError(f'{name} must be a whole number of pixels >= 0, got {value!r}')

    @classmethod
    def bare(cls) -> PostProcessing:
        """The network's depth as it is: no hints, no tests, no refinement (only the no-estimate mask)."""
        return cls(guidance='none', min_texture=0.0, texture_noise_ratio=0.0, occlusion_fill=False, classical_check=False,
                   hint_completion=False)

    def replace(self, **changes: object) -> PostProcessing:
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def apply(self, depth: FloatMap, scale_uncertainty: FloatMap, left: npt.NDArray[np.floating],
              right: npt.NDArray[np.floating], camera: StereoCamera, *, min_depth: float, max_depth: float,
              hints: Hints | None = None, trust: FloatMap | None = None,
              sparse: Hints | None = None) -> PostProcessed:
        """The steps above on the network's maps (H, W) for the (H, W, 3) float pair it saw, of ``camera``.

        ``sparse``: the hints that came from outside (a topic: a LiDAR's), for the completion; ``hints``
        are all the network saw (with ``sgbm+topic`` also SGBM's)."""
        scale = scale_uncertainty
        if self.subpixel_radius:
            depth = refine_depth(left, right, depth, camera, radius=int(self.subpixel_radius)).depth
        hinted: BoolMap | None = None
        if hints is not None and trust is not None:
            hinted = hints.valid & (trust > self.hint_trust)
            depth = np.where(hinted, hints.depth, depth).astype(np.float32)
            scale = np.where(hinted, hints.sigma, scale).astype(np.float32)
        elif hints is not None and self.hint_agreement > 0:
            depth, scale, hinted = fuse_hints(depth, scale, hints, camera, agreement=self.hint_agreement)
        classical: BoolMap | None = None
        if self.classical_check and hints is not None and hints.classical is not None:
            depth, scale, classical = check_against_classical(depth, scale, hints.classical, camera, published=hinted,
                                                              tolerance=self.classical_tolerance)
        # SGBM's own values (kept hints, and SGBM's answers the network disagreed with) are
        # measurements: the tests for the network's guesses (saturated at the range's ends, a match
        # left of the right image) do not apply to hints (a hint clamped to an end is SGBM's match
        # there), and the texture test's margin is their own.
        measured = _either(hinted, classical)
        confirmed: BoolMap | None = None
        if classical is not None and hints is not None and hints.classical is not None:
            # Where the network agreed with SGBM's answer, SGBM confirms its depth: it is a
            # measurement for the saturation and left-of-the-right-image tests (both were 0.058 m
            # off there on the Motorcycle pair, as elsewhere); the texture test stays the network's.
            values = classical if hinted is None else hinted | classical
            confirmed = np.isfinite(hints.classical) & ~values
            measured = values | confirmed
        unknown: BoolMap | None = None
        if self.min_texture:
            # The gradient test once: both masks below grow from it.
            plain = plain_pixels(left, min_texture=self.min_texture, noise_ratio=self.texture_noise_ratio)
            unknown = textureless_mask(left, min_texture=self.min_texture, margin=int(self.texture_margin),
                                       noise_ratio=self.texture_noise_ratio, plain=plain)
            patch = int(self.hint_plain_patch)
            if confirmed is not None and patch:
                unknown = np.where(confirmed, unknown & ~enclosed_patches(unknown, max_size=patch), unknown)
            if measured is not None and (self.hint_texture_margin != self.texture_margin or self.hint_texture_colour
                                         or self.hint_texture_share):
                near_plain = textureless_mask(left, min_texture=self.min_texture, margin=int(self.hint_texture_margin),
                                              noise_ratio=self.texture_noise_ratio, colour_tolerance=self.hint_texture_colour,
                                              min_share=self.hint_texture_share, plain=plain)
                if patch:
                    near_plain = near_plain & ~enclosed_patches(near_plain, max_size=patch)
                own = measured if confirmed is None else measured & ~confirmed
                unknown = np.where(own, near_plain, unknown)
        if self.max_photometric_error:
            inconsistent = photometric_error(left, right, depth, camera) > self.max_photometric_error
            unknown = inconsistent if unknown is None else unknown | inconsistent
        invalid = no_estimate_mask(depth, scale, camera, min_depth=min_depth, max_depth=max_depth,
                                   max_scale_uncertainty=self.max_scale_uncertainty or None, unknown=unknown)
        if measured is not None:
            columns = np.arange(depth.shape[1], dtype=np.float32)[None, :]
            with np.errstate(invalid='ignore'):
                rejected = ~np.isfinite(depth)
                if classical is not None:
                    # A raw answer left of the right image came from SGBM's padding alone (kept
                    # hints there passed the further tests: 0.021 m off on the Motorcycle pair).
                    rejected |= classical & (columns - camera.depth_to_disparity(depth) < 0)
                if self.max_scale_uncertainty:
                    rejected |= scale > self.max_scale_uncertainty
            if unknown is not None:
                rejected = rejected | unknown
            invalid = np.where(measured, rejected, invalid)
        depth = np.where(invalid, np.float32(np.nan), depth).astype(np.float32)
        if classical is not None:
            classical = classical & ~invalid
        if unknown is not None:       # unknown: an infinite uncertainty, not the network's
            scale = np.where(unknown, np.float32(np.inf), scale)
        if hinted is not None:
            hinted = hinted & np.isfinite(depth)
            if self.occlusion_fill:
                before = depth
                depth, occluded = occlusion_fill(depth, hinted, camera.focal_baseline)
                if classical is not None:
                    classical = classical & ~occluded
                scale = np.where(occluded, np.maximum(scale, np.abs(depth - before)), scale).astype(np.float32)
                if self.max_scale_uncertainty:      # the mask's SU threshold holds for the new values too
                    dropped = occluded & (scale > self.max_scale_uncertainty)
                    depth = np.where(dropped, np.float32(np.nan), depth).astype(np.float32)
        completed: BoolMap | None = None
        outliers = 0
        if self.hint_completion and sparse is not None:
            depth, scale, completed, outliers = complete_and_fuse(
                depth, scale, sparse, camera, hinted=hinted, min_depth=min_depth, max_depth=max_depth,
                max_scale_uncertainty=self.max_scale_uncertainty, image=left)
            if hinted is not None:       # SGBM's hints fused with the completion are no longer their own value
                hinted = hinted & (~completed | sparse.valid)
            if classical is not None:
                classical = classical & ~completed
        filled: BoolMap | None = None
        if self.fill_holes:
            depth, filled = background_fill(depth)
            scale = np.where(filled, np.float32(np.inf), scale)
        return PostProcessed(depth=depth, scale_uncertainty=scale.astype(np.float32), filled=filled, hinted=hinted,
                             classical=classical, completed=completed, hint_outliers=outliers)


#: SGBM's precision (px of disparity, 1 sigma) on the answers its further tests rejected: about a pixel.
CLASSICAL_DISPARITY_SIGMA = 1.0


def _either(a: BoolMap | None, b: BoolMap | None) -> BoolMap | None:
    if a is None or b is None:
        return a if b is None else b
    return a | b


def check_against_classical(depth: FloatMap, scale_uncertainty: FloatMap, classical: FloatMap, camera: StereoCamera, *,
                            published: BoolMap | None, tolerance: float = 0.0) -> tuple[FloatMap, FloatMap, BoolMap]:
    """(depth, SU, replaced): where SGBM answered (``classical``, metres) and no hint is ``published``,
    the network's depth stays where it agrees with SGBM's within the network's SU (plus ``tolerance``
    px of disparity), and takes SGBM's value (with SGBM's precision, ``CLASSICAL_DISPARITY_SIGMA``,
    as its SU) where it does not, or where the network has none.

    A confident network that moved far from a classical match it was shown has no way to say why;
    SGBM's answer, left-right checked, is the safer of the two (a network guess on a fine periodic
    texture was 37 m off where SGBM was 2.4 m off).
    """
    candidates = np.isfinite(classical) & (np.ones_like(classical, bool) if published is None else ~published)
    per_pixel = classical * classical / camera.focal_baseline       # metres of depth per px of disparity
    with np.errstate(invalid='ignore'):
        agrees = (np.isfinite(depth) & np.isfinite(scale_uncertainty)
                  & (np.abs(depth - classical) <= scale_uncertainty + tolerance * per_pixel))
    replaced = candidates & ~agrees
    sigma = per_pixel * CLASSICAL_DISPARITY_SIGMA
    return (np.where(replaced, classical, depth).astype(np.float32),
            np.where(replaced, sigma, scale_uncertainty).astype(np.float32), replaced)


def complete_and_fuse(depth: FloatMap, scale_uncertainty: FloatMap, sparse: Hints, camera: StereoCamera, *,
                      hinted: BoolMap | None = None, min_depth: float = 0.0, max_depth: float = np.inf,
                      max_scale_uncertainty: float = 0.0, image: npt.NDArray[np.floating] | None = None
                      ) -> tuple[FloatMap, FloatMap, BoolMap, int]:
    """Step 6: (depth, SU, completed, outliers) of ``sparse`` hints (a LiDAR's) completed along surfaces
    with the depth so far as their guide (``ddl_core.completion.complete_sparse_depth``) and fused with
    it by inverse variance (``fuse_depths``); ``completed`` is where the result is, or is fused with,
    theirs (a sparse hint already published, ``hinted`` there, is its own value: not fused with itself,
    and counted). A new value outside [min_depth, max_depth] or with an SU above
    ``max_scale_uncertainty`` (0 = off) is not taken: the depth so far stays there. ``image``: the
    left image ([0, 1]), which places the depth edges between hints."""
    published = np.zeros(depth.shape, bool) if hinted is None else hinted & sparse.valid
    if not sparse.valid.any():
        return depth, scale_uncertainty, published, 0
    completion = complete_sparse_depth(np.where(sparse.valid, sparse.depth, np.float32(np.nan)), sparse.sigma, camera,
                                       stereo_depth=depth, stereo_sigma=scale_uncertainty, image=image)
    carried = np.where(published, np.float32(np.nan), completion.depth)
    fused = fuse_depths(depth, scale_uncertainty, carried, completion.sigma)
    with np.errstate(invalid='ignore'):
        rejected = fused.from_hints & ~((fused.depth >= min_depth) & (fused.depth <= max_depth))
        if max_scale_uncertainty:
            rejected |= fused.from_hints & (fused.sigma > max_scale_uncertainty)
    fused_depth = np.where(rejected, depth, fused.depth).astype(np.float32)
    fused_sigma = np.where(rejected, scale_uncertainty, fused.sigma).astype(np.float32)
    return fused_depth, fused_sigma, (fused.from_hints & ~rejected) | published, int(completion.outliers.sum())


def no_estimate_mask(depth: FloatMap, scale_uncertainty: FloatMap, camera: StereoCamera, *,
                     min_depth: float, max_depth: float, max_scale_uncertainty: float | None = None,
                     unknown: BoolMap | None = None) -> BoolMap:
    """True where the network's depth is no estimate (published as NaN, REP 117):

    * not finite;
    * its match would lie left of the right image (x - d < 0, d = fB / Z + cx offset);
    * saturated at either end of [min_depth, max_depth] (the truth is there or beyond: unknown);
    * scale uncertainty above ``max_scale_uncertainty`` (m), when given;
    * ``unknown`` (the texture and consistency tests' verdict), when given.
    """
    invalid = ~np.isfinite(depth)
    columns = np.arange(depth.shape[1], dtype=np.float32)[None, :]
    with np.errstate(invalid='ignore'):
        invalid |= columns - camera.depth_to_disparity(depth) < 0
        span = max_depth - min_depth
        invalid |= (depth <= min_depth + 1e-4 * span) | (depth >= max_depth - 1e-4 * span)
        if max_scale_uncertainty is not None:
            invalid |= scale_uncertainty > max_scale_uncertainty
    if unknown is not None:
        invalid |= unknown
    return invalid

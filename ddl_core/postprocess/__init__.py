"""What happens to the network's depth before it is published: one frozen object, one declared order.

``PostProcessing.apply`` runs, in this order:

1. **sub-pixel refinement** (``subpixel_radius``, ``ddl_core.subpixel``): ZNCC matching at the
   network input's full resolution around the network's disparity;
2. **hints** (``ddl_core.guidance``): a guided network's trust head decides per pixel whether
   the hint's own value is published (trust above ``hint_trust``; 0 keeps every hint); without
   one, a hint is kept where the network's disparity is within ``hint_agreement`` px of it;
3. **the tests** that say "unknown": the texture test (``min_texture``, ``texture_margin``,
   ``texture_noise_ratio``; ``ddl_core.texture``) and the photometric consistency test
   (``max_photometric_error``; ``ddl_core.consistency``); unknown pixels get an infinite SU;
4. **the no-estimate mask** (``no_estimate_mask``): not finite, a match outside the right image,
   saturated at either end of the range, SU above ``max_scale_uncertainty``, or unknown;
5. **occlusion fill** (``occlusion_fill``, with hints; ``ddl_core.fill.occlusion_fill``): a run of
   the network's own depth between two published hints, as wide as the disparity jump between
   them with the farther on the left, is the strip the nearer object hides from the right camera;
   it takes the farther hint's depth (its SU at least the change);
6. **hole filling** (``fill_holes``; ``ddl_core.fill``): the KITTI background fill, filled pixels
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

from ddl_core.consistency import photometric_error
from ddl_core.fill import background_fill, occlusion_fill
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import GUIDANCE_MODES, Hints, fuse_hints
from ddl_core.subpixel import refine_depth
from ddl_core.texture import textureless_mask

__all__ = ['PostProcessed', 'PostProcessing', 'no_estimate_mask']

FloatMap = npt.NDArray[np.float32]
BoolMap = npt.NDArray[np.bool_]


class PostProcessed(NamedTuple):
    depth: FloatMap               # NaN where there is no estimate (before the fill)
    scale_uncertainty: FloatMap   # metres; inf where unknown or filled
    filled: BoolMap | None        # with fill_holes: where the depth was filled in
    hinted: BoolMap | None        # with hints: where the hint's own value was kept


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
    subpixel_radius: int = 0                # px; 0 = off
    min_texture: float = 0.15               # grey levels of RMS gradient; 0 = off
    texture_margin: int = 5                 # px around plain regions
    texture_noise_ratio: float = 0.13       # x the frame's noise sigma, where higher; 0 = off
    max_photometric_error: float = 0.0      # grey levels; 0 = off
    max_scale_uncertainty: float = 0.0      # metres; 0 = off
    occlusion_fill: bool = True             # with hints: occlusion strips take the background hint's depth
    fill_holes: bool = False

    def __post_init__(self) -> None:
        if self.guidance not in GUIDANCE_MODES:
            raise ValueError(f'guidance must be one of {", ".join(GUIDANCE_MODES)}, got {self.guidance!r}')
        if not 0 < self.hint_scale <= 1:
            raise ValueError(f'hint_scale must be in (0, 1], got {self.hint_scale}')
        if not 0 <= self.hint_trust <= 1:
            raise ValueError(f'hint_trust must be in [0, 1] (1: keep none), got {self.hint_trust}')
        for name in ('hint_smoothing', 'hint_agreement', 'subpixel_radius', 'min_texture', 'texture_margin',
                     'texture_noise_ratio', 'max_photometric_error', 'max_scale_uncertainty'):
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
        if int(self.subpixel_radius) != self.subpixel_radius or int(self.texture_margin) != self.texture_margin:
            raise ValueError('subpixel_radius and texture_margin must be whole pixels')

    @classmethod
    def bare(cls) -> PostProcessing:
        """The network's depth as it is: no hints, no tests, no refinement (only the no-estimate mask)."""
        return cls(guidance='none', min_texture=0.0, texture_noise_ratio=0.0, occlusion_fill=False)

    def replace(self, **changes: object) -> PostProcessing:
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def apply(self, depth: FloatMap, scale_uncertainty: FloatMap, left: npt.NDArray[np.floating],
              right: npt.NDArray[np.floating], camera: StereoCamera, *, min_depth: float, max_depth: float,
              hints: Hints | None = None, trust: FloatMap | None = None) -> PostProcessed:
        """The steps above on the network's maps (H, W) for the (H, W, 3) float pair it saw, of ``camera``."""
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
        unknown: BoolMap | None = None
        if self.min_texture:
            unknown = textureless_mask(left, min_texture=self.min_texture, margin=int(self.texture_margin),
                                       noise_ratio=self.texture_noise_ratio)
        if self.max_photometric_error:
            inconsistent = photometric_error(left, right, depth, camera) > self.max_photometric_error
            unknown = inconsistent if unknown is None else unknown | inconsistent
        invalid = no_estimate_mask(depth, scale, camera, min_depth=min_depth, max_depth=max_depth,
                                   max_scale_uncertainty=self.max_scale_uncertainty or None, unknown=unknown)
        depth = np.where(invalid, np.float32(np.nan), depth).astype(np.float32)
        if unknown is not None:       # unknown: an infinite uncertainty, not the network's
            scale = np.where(unknown, np.float32(np.inf), scale)
        if hinted is not None:
            hinted = hinted & np.isfinite(depth)
            if self.occlusion_fill:
                before = depth
                depth, occluded = occlusion_fill(depth, hinted, camera.focal_baseline)
                scale = np.where(occluded, np.maximum(scale, np.abs(depth - before)), scale).astype(np.float32)
                if self.max_scale_uncertainty:      # the mask's SU threshold holds for the new values too
                    dropped = occluded & (scale > self.max_scale_uncertainty)
                    depth = np.where(dropped, np.float32(np.nan), depth).astype(np.float32)
        filled: BoolMap | None = None
        if self.fill_holes:
            depth, filled = background_fill(depth)
            scale = np.where(filled, np.float32(np.inf), scale)
        return PostProcessed(depth=depth, scale_uncertainty=scale.astype(np.float32), filled=filled, hinted=hinted)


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

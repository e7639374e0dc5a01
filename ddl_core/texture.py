"""A cheap texture test: where an image has no horizontal detail, stereo cannot know the depth.

Matching needs intensity changes along the epipolar line (the row). Over a plain sky, an
over-exposed patch or a blank wall every candidate disparity fits equally well, and a learned
matcher returns a confident guess (a phantom obstacle). This test marks pixels whose neighbourhood
has almost no horizontal gradient energy, after a small blur that removes sensor noise: there the
estimator publishes no depth (REP 117 NaN) and an infinite uncertainty.

The energy is the least of four half-windows (left, right, above, below the pixel), the adaptive
windows of classical matching: a sky pixel beside a textured edge has a plain half on its side, so
it is not credited with the edge's texture (the edge-fattening halo a full window lets through).
"""
from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.data.images import grey_levels

__all__ = ['enclosed_patches', 'horizontal_texture', 'noise_sigma', 'plain_pixels', 'textureless_mask']

#: px: the square over which ``textureless_mask(min_share=...)`` counts plain pixels.
SHARE_WINDOW = 9
# Immerkaer's noise operator (difference of two Laplacians): zero on linear ramps, sum of squares 36.
_NOISE_KERNEL = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
# The estimate below reads 0.80 x the true sigma on pure Gaussian noise (the flattest tenth of the
# blocks is picked, and 8-bit rounding): divided out.
_NOISE_BIAS = 0.80


def noise_sigma(image: npt.NDArray[np.generic], *, block: int = 8) -> float:
    """Sensor noise (grey levels, of the grey image) estimated from the image itself.

    Immerkaer's operator (CVIU 1996) responds to noise but not to smooth shading; its mean absolute
    response over the flattest tenth of ``block``-square blocks gives sigma = sqrt(pi/2) * mean / 6.
    Texture in those blocks can only raise the estimate.
    """
    response = np.abs(cv2.filter2D(grey_levels(image), -1, _NOISE_KERNEL, borderType=cv2.BORDER_REFLECT))
    height, width = (response.shape[0] // block) * block, (response.shape[1] // block) * block
    if height == 0 or width == 0:
        return 0.0
    blocks = response[:height, :width].reshape(height // block, block, width // block, block).mean(axis=(1, 3))
    return float(np.sqrt(np.pi / 2) * np.percentile(blocks, 10) / 6 / _NOISE_BIAS)


def horizontal_texture(image: npt.NDArray[np.generic], *, window: int = 15) -> npt.NDArray[np.float32]:
    """RMS horizontal gradient (grey levels of 0-255 per pixel), per pixel: the least over the four
    half-windows (``window`` long, ``window // 2 + 1`` deep) that end at the pixel."""
    grey = cv2.GaussianBlur(grey_levels(image), (0, 0), 1.0)
    gradient = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3) * np.float32(1 / 8)   # Sobel's weights sum to 8
    squared = np.square(gradient).astype(np.float32)
    half, centre = window // 2 + 1, window // 2
    # (size, anchor) of each half-window: to the right, left, below and above the pixel.
    shapes = (((half, window), (0, centre)), ((half, window), (half - 1, centre)),
              ((window, half), (centre, 0)), ((window, half), (centre, half - 1)))
    energy = np.minimum.reduce([cv2.boxFilter(squared, -1, size, anchor=anchor, borderType=cv2.BORDER_REFLECT)
                                for size, anchor in shapes])
    return np.sqrt(np.maximum(energy, 0.0)).astype(np.float32)


def enclosed_patches(plain: npt.NDArray[np.bool_], *, max_size: int) -> npt.NDArray[np.bool_]:
    """The ``plain`` pixels whose 8-connected plain region touches no image border, or fits in a
    ``max_size`` px square (0: none).

    A matcher fills a plain region from the texture around it; where texture surrounds it (a white
    box on a shelf, an over-exposed label) or it is small, that is the surface's own interpolation
    (SGBM was 0.017 m off there on the Motorcycle pair, 0.053 m elsewhere). A sky is open to the
    image's edge and wide: there the fill is the foreground's depth spread into the background.
    """
    if max_size <= 0 or not plain.any():
        return np.zeros(plain.shape, bool)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(plain.astype(np.uint8), connectivity=8)
    x, y, w, h = (stats[:, index] for index in range(4))
    height, width = plain.shape
    at_border = (x == 0) | (y == 0) | (x + w == width) | (y + h == height)
    kept = ~at_border | (np.maximum(w, h) <= max_size)
    kept[0] = False                 # label 0: the textured pixels
    return np.asarray(kept[labels], bool)


def _colour_levels(image: npt.NDArray[np.generic]) -> npt.NDArray[np.float32]:
    """(H, W, C) levels 0-255 of an RGB or mono image."""
    levels = np.asarray(image, np.float32)
    if image.dtype == np.uint16:
        levels = levels * np.float32(255.0 / 65535.0)
    elif np.issubdtype(image.dtype, np.floating):
        levels = levels * np.float32(255.0)
    return levels if levels.ndim == 3 else levels[:, :, None]


def grow_by_colour(mask: npt.NDArray[np.bool_], image: npt.NDArray[np.generic], *, steps: int,
                   tolerance: float) -> npt.NDArray[np.bool_]:
    """``mask`` grown by up to ``steps`` px, one ring at a time, into pixels whose colour is within
    ``tolerance`` levels (every channel) of the mean colour of their masked 3x3 neighbours.

    A plain sky grows over the few pixels beside an edge that still have the sky's colour (where a
    matcher spreads the foreground's depth into the sky), not into the foreground's own pixels.

    Only the ring's pixels are looked at (their 3x3 neighbours gathered, the image reflected at its
    border as a 3x3 box filter's default does): a few thousand pixels a step, not the whole image.
    The sums are those of the box filter; for 8-bit levels (also as floats, /255) they are exact.
    """
    levels = _colour_levels(image)
    height, width = mask.shape
    padded_width = width + 2
    # Reflected by one pixel (OpenCV's BORDER_REFLECT_101, numpy's 'reflect'), flat for gathering.
    padded_levels = np.pad(levels, ((1, 1), (1, 1), (0, 0)), mode='reflect').reshape(-1, levels.shape[2])
    padded = np.pad(np.asarray(mask, bool), 1, mode='reflect')
    flat = padded.reshape(-1)
    offsets = np.array([dy * padded_width + dx for dy in (-1, 0, 1) for dx in (-1, 0, 1)], np.intp)
    slot = np.empty(flat.size, np.intp)
    # The first ring from the whole mask; later, only pixels beside the last ring's additions can
    # change their verdict (the others' neighbours did not change).
    rows, columns = np.nonzero((cv2.dilate(padded[1:-1, 1:-1].view(np.uint8), np.ones((3, 3), np.uint8)) > 0)
                               & ~padded[1:-1, 1:-1])
    centre = (rows + 1) * padded_width + (columns + 1)
    for _ in range(steps):
        if not centre.size:
            break
        around = centre[:, None] + offsets[None, :]                       # (N, 9) flat indices
        weights = flat[around].astype(np.float32)
        sums = np.einsum('nk,nkc->nc', weights, padded_levels[around])
        mean = sums / np.maximum(weights.sum(axis=1), 1e-6)[:, None]
        close = np.all(np.abs(padded_levels[centre] - mean) <= tolerance, axis=1)
        added = centre[close]
        if not added.size:
            break
        flat[added] = True
        padded[0], padded[-1] = padded[2], padded[-3]          # keep the reflected border in step
        padded[:, 0], padded[:, -1] = padded[:, 2], padded[:, -3]
        beside = (added[:, None] + offsets[None, :]).reshape(-1)
        beside = beside[~flat[beside]]
        beside_row, beside_column = np.divmod(beside, padded_width)
        beside = beside[(beside_row >= 1) & (beside_row <= height) & (beside_column >= 1) & (beside_column <= width)]
        # Each pixel once (the last of its copies), without sorting.
        order = np.arange(beside.size)
        slot[beside] = order
        centre = beside[slot[beside] == order]
    return np.ascontiguousarray(padded[1:-1, 1:-1])


def plain_pixels(image: npt.NDArray[np.generic], *, min_texture: float, window: int = 15,
                 noise_ratio: float = 0.0) -> npt.NDArray[np.bool_]:
    """True where the RMS horizontal gradient over the window is below the threshold
    (``textureless_mask``'s first step, before the share and the margin)."""
    threshold = max(min_texture, noise_ratio * noise_sigma(image)) if noise_ratio > 0 else min_texture
    return np.asarray(horizontal_texture(image, window=window) < threshold, bool)


def textureless_mask(image: npt.NDArray[np.generic], *, min_texture: float, window: int = 15,
                     margin: int = 0, noise_ratio: float = 0.0, colour_tolerance: float = 0.0,
                     min_share: float = 0.0, plain: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.bool_]:
    """True where the RMS horizontal gradient over the window is below the threshold, grown by
    ``margin`` pixels: a stereo network spreads a foreground's depth a few pixels into the plain
    background beside it (edge fattening), and the blur and gradient reach about 2 px.

    ``min_share`` > 0: plain are the pixels of which at least that share of the ``SHARE_WINDOW``
    square around is below the threshold: a plain sky (noise leaves about a third of it just above
    the threshold) stays plain, a textured surface's scattered low pixels do not.
    ``colour_tolerance`` > 0: the margin grows only into pixels of the plain region's colour
    (``grow_by_colour``), over the sky beside an edge and not into the textured surface.

    The threshold is ``min_texture`` grey levels, or ``noise_ratio`` x the image's own noise sigma
    (``noise_sigma``) where that is higher: noise alone gives plain sky ~0.13 sigma of texture, so a
    noisier camera needs a higher threshold to find its sky. ``plain``: that first step's result
    (``plain_pixels`` of the same image and settings), when it is already known.
    """
    mask = plain_pixels(image, min_texture=min_texture, window=window, noise_ratio=noise_ratio) if plain is None else plain
    if min_share > 0:
        share = cv2.boxFilter(mask.astype(np.float32), -1, (SHARE_WINDOW, SHARE_WINDOW), borderType=cv2.BORDER_REFLECT)
        mask = share >= min_share
    if margin > 0 and colour_tolerance > 0:
        return grow_by_colour(mask, image, steps=margin, tolerance=colour_tolerance)
    if margin > 0:
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1))
        mask = cv2.dilate(mask.astype(np.uint8), disc) > 0
    return mask

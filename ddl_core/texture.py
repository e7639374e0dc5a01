"""A cheap texture test: where an image has no horizontal detail, stereo cannot know the depth.

Matching needs intensity changes along the epipolar line (the row). Over a plain sky, an
over-exposed patch or a blank wall every candidate disparity fits equally well, and a learned
matcher returns a confident guess (a phantom obstacle). This test marks pixels whose neighbourhood
has almost no horizontal gradient energy, after a small blur that removes sensor noise: there the
estimator publishes no depth (REP 117 NaN) and an infinite uncertainty.

The energy is the least of four half-windows (left, right, above, below the pixel), the adaptive
windows of classical matching: a sky pixel beside a textured edge has a plain half on its side, so
it is not credited with the edge's texture (the edge-fattening halo a full window lets through).
On 6 outside road scenes this halved the sky published nearer than 40 m at equal density.
"""
from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

__all__ = ['horizontal_texture', 'textureless_mask']


def horizontal_texture(image: npt.NDArray[np.generic], *, window: int = 15) -> npt.NDArray[np.float32]:
    """RMS horizontal gradient (grey levels of 0-255 per pixel), per pixel: the least over the four
    half-windows (``window`` long, ``window // 2 + 1`` deep) that end at the pixel."""
    grey = image if image.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    scale = 255.0 / 65535.0 if grey.dtype == np.uint16 else (255.0 if np.issubdtype(grey.dtype, np.floating) else 1.0)
    grey = cv2.GaussianBlur(grey.astype(np.float32) * np.float32(scale), (0, 0), 1.0)
    gradient = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3) * np.float32(1 / 8)   # Sobel's weights sum to 8
    squared = np.square(gradient).astype(np.float32)
    half, centre = window // 2 + 1, window // 2
    # (size, anchor) of each half-window: to the right, left, below and above the pixel.
    shapes = (((half, window), (0, centre)), ((half, window), (half - 1, centre)),
              ((window, half), (centre, 0)), ((window, half), (centre, half - 1)))
    energy = np.minimum.reduce([cv2.boxFilter(squared, -1, size, anchor=anchor, borderType=cv2.BORDER_REFLECT)
                                for size, anchor in shapes])
    return np.sqrt(np.maximum(energy, 0.0)).astype(np.float32)


def textureless_mask(image: npt.NDArray[np.generic], *, min_texture: float, window: int = 15,
                     margin: int = 0) -> npt.NDArray[np.bool_]:
    """True where the RMS horizontal gradient over the window is below ``min_texture`` grey levels,
    grown by ``margin`` pixels: a stereo network spreads a foreground's depth a few pixels into
    the plain background beside it (edge fattening), and the blur and gradient reach about 2 px."""
    mask = horizontal_texture(image, window=window) < min_texture
    if margin > 0:
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1))
        mask = cv2.dilate(mask.astype(np.uint8), disc) > 0
    return mask

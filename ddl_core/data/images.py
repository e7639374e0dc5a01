"""The one image reader of the data sources: a file to RGB uint8, or a named error."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from ddl_core.errors import DDLError

__all__ = ['grey_levels', 'read_rgb']


def read_rgb(path: str | Path, *, size: tuple[int, int] | None = None, size_from: str = 'the camera',
             error: type[DDLError] = DDLError) -> np.ndarray:
    """(H, W, 3) RGB uint8 of an image file (8-bit colour or grey; 16-bit is scaled down).

    ``size`` = (width, height) it must have, as ``size_from`` says; ``error`` is the exception class
    raised (a source's own).
    """
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise error(f'cannot read {path} (missing or corrupt image)')
    if size is not None and (image.shape[1], image.shape[0]) != size:
        raise error(f'{path} is {image.shape[1]}x{image.shape[0]}, but {size_from} says {size[0]}x{size[1]}')
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def grey_levels(image: npt.NDArray[np.generic]) -> npt.NDArray[np.float32]:
    """Grey levels 0-255 (float32) of an RGB or mono image: uint8, uint16 or float in [0, 1]."""
    grey = image if image.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    scale = 255.0 / 65535.0 if grey.dtype == np.uint16 else (255.0 if np.issubdtype(grey.dtype, np.floating) else 1.0)
    return grey.astype(np.float32) * np.float32(scale)

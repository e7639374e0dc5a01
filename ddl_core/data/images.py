"""The one image reader of the data sources: a file to RGB uint8, or a named error."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ddl_core.errors import DDLError

__all__ = ['read_rgb']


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

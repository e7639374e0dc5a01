"""Per-pixel loops compiled by numba, for the modules named after them (``ddl_core.completion``,
``ddl_core.temporal``), which import them only where they run: numba and its LLVM cost about
100 MiB once imported, and a node without a LiDAR or depth over time need not pay it.

``cache=True``: the first process that finds no cache beside these files (or in numba's
user-wide one, where this folder is read-only) compiles them on first use, about 7 s; later ones
load them in about 0.5 s. Kernels use numpy's error model (a division by zero gives inf)."""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ['writable_c_float32']


def writable_c_float32(values: npt.ArrayLike, shape: tuple[int, ...]) -> npt.NDArray[np.float32]:
    """``values`` as a writable C-ordered float32 array of ``shape`` (a scalar or a row broadcast, a
    read-only or strided one copied): the one layout the loops are given, so each compiles once."""
    array = np.asarray(values, np.float32)
    if array.shape != shape:
        array = np.broadcast_to(array, shape)
    return np.require(array, np.float32, ('C_CONTIGUOUS', 'WRITEABLE'))

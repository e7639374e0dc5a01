"""Per-pixel loops compiled by numba, for the modules named after them (``ddl_core.completion``,
``ddl_core.temporal``), which import them only where they run: numba and its LLVM cost about
100 MiB once imported, and a node without a LiDAR or depth over time need not pay it.

``cache=True``: the first process that finds no cache beside these files (or in numba's
user-wide one, where this folder is read-only) compiles them on first use, about 7 s; later ones
load them in about 0.5 s. Kernels use numpy's error model (a division by zero gives inf)."""

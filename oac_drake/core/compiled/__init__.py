"""numba kernels of the per-step path, the numpy functions of oac_drake.core their reference.

Which one runs is chosen once per process by :func:`kernel_backend`
(``OAC_DRAKE_KERNELS=numpy|numba``, numba by default).
"""

from pathlib import Path

from oac_drake.core.compiled.cache_guard import clear_stale_cache

# Before any kernel module loads its cache: numba would not see a change in
# a kernel's callees (cache_guard).
clear_stale_cache(Path(__file__).parent, Path(__file__).parent.parent)

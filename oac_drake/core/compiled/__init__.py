"""numba kernels of the per-step path, the numpy functions of oac_drake.core their reference.

Which one runs is chosen once per process by :func:`kernel_backend`
(``OAC_DRAKE_KERNELS=numpy|numba``, numba by default).
"""

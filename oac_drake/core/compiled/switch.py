"""The choice between the numba kernels and the numpy reference, once per process."""

from __future__ import annotations

import os
from functools import cache

from oac_drake.errors import InvalidInputError

#: The environment variable that picks the per-step kernels.
KERNELS_VARIABLE = "OAC_DRAKE_KERNELS"
KERNEL_BACKENDS = ("numba", "numpy")


@cache
def kernel_backend() -> str:
    """The per-step kernels: "numba" (compiled, the default) or "numpy" (the reference).

    Read from ``OAC_DRAKE_KERNELS`` on first use; systems built afterwards in
    the same process all take the same path.

    Raises:
        InvalidInputError: the variable is set to something else.
    """
    choice = os.environ.get(KERNELS_VARIABLE, "numba").strip().lower() or "numba"
    if choice not in KERNEL_BACKENDS:
        raise InvalidInputError(
            f"{KERNELS_VARIABLE} must be one of {KERNEL_BACKENDS}; got {choice!r}"
        )
    return choice


def use_numba() -> bool:
    """True when the compiled kernels run the per-step path."""
    return kernel_backend() == "numba"

"""One argument type for a compiled step's kernel, whatever form its chain and rows come in."""

from __future__ import annotations

from typing import Any

import numpy as np

from oac_drake.core.evaluation import ActiveConstraints

#: The rows' arrays the step kernels read.
ROW_ARRAYS = ("links", "obstacle_ids", "g", "error", "error_rate", "jacobian", "points")


class KernelInputs:
    """Copies a step's rare forms of input into the one its kernel is compiled for.

    The evaluators hand over the chain as strided views of the link poses and
    the rows as fresh writable arrays. A chain of the controller's own (the
    numpy kinematics, a user's port) comes contiguous, and the numpy
    evaluation's empty rows read-only. numba compiles a kernel once for each
    argument type, ten seconds or more each with an empty cache; copying
    the rare forms into the common one keeps it to one. A step tests for
    them itself (an attribute or two) and calls these only when it must.

    Args:
        num_joints: n.
    """

    def __init__(self, num_joints: int):
        poses = np.zeros((num_joints + 1, 4, 4))
        self._views = (poses[:, :3, 3], poses[:-1, :3, 2])

    def chain(self, chain: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(chain points, joint axes), either contiguous, copied into strided views of link poses.

        The views are this object's: valid until its next call.
        """
        points, axes = self._views
        points[:] = chain[0]
        axes[:] = chain[1]
        return self._views

    @staticmethod
    def rows(active: ActiveConstraints) -> ActiveConstraints:
        """``active`` with writable copies of its arrays."""
        arrays: dict[str, Any] = {name: np.array(getattr(active, name)) for name in ROW_ARRAYS}
        if active.kinds is not None:
            arrays["kinds"] = np.array(active.kinds)
        return active._replace(**arrays)


def rows_need_copy(active: ActiveConstraints) -> bool:
    """Whether ``active``'s arrays are read-only (the numpy evaluation's shared empty rows)."""
    return not active.g.flags.writeable or not (
        active.kinds is None or active.kinds.flags.writeable
    )

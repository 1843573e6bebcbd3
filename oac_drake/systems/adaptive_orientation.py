"""The orientation rows of the adaptive controller's full-pose task (m = 6)."""

from __future__ import annotations

import numpy as np

from oac_drake.core.rotations import rotation_matrix, rotation_vector
from oac_drake.model.arm import ArmKinematics


def orientation_rows(arm: ArmKinematics, context, v_index, reference, state, axes, rows) -> None:
    """Writes rows 3-5 of the m = 6 task: orientation error as a world rotation vector.

    Orientation rows take no position-type feedforward (their "Y_d" is 0).

    Args:
        arm: the arm, with its plant (for the tip's rotation).
        context: a plant context of the controller's own, set to the state here.
        v_index: the joint rates' indices in ``state``, chain order.
        reference: [X_d; dX_d; ddX_d] of the pose task (18).
        state: the arm's [q; v], plant order.
        axes: (n, 3) world joint axes at the state.
        rows: the step's (jacobian, error, rate, feedforward), written in place.
    """
    jacobian, error, rate, feedforward = rows
    R = tip_rotation(arm, context, state)
    J_w = angular_jacobian(arm, axes)
    jacobian[3:6] = J_w
    error[3:6] = rotation_vector(rotation_matrix(reference[3:6]) @ R.T)
    rate[3:6] = reference[9:12] - J_w @ state[v_index]
    feedforward[3:6, 0] = 0.0


def angular_jacobian(arm: ArmKinematics, axes: np.ndarray) -> np.ndarray:
    """(3, n) the tip's angular-velocity Jacobian: the revolute joints' world axes."""
    J_w = np.zeros((3, arm.num_joints))
    J_w[:, ~arm.prismatic] = axes[~arm.prismatic].T
    return J_w


def tip_rotation(arm: ArmKinematics, context, state) -> np.ndarray:
    """(3, 3) R, the tip frame's rotation in the world at ``state`` (plant order [q; v]).

    ``context`` is a plant context of the caller's own, set to the state here.
    C order, as the compiled step was loaded for (pydrake may hand Eigen's
    column order).
    """
    arm.plant.SetPositions(context, arm.model_instance, state[: arm.num_joints])
    return np.ascontiguousarray(arm.tip_frame.CalcRotationMatrixInWorld(context).matrix())

"""The end effector's position, Jacobian and bias acceleration, for the model-based controllers."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from oac_drake.core.compiled.chain_kernels import tip_motion as chain_tip_motion
from oac_drake.core.compiled.switch import use_numba
from oac_drake.core.jacobians import tip_motion
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics

#: How far the chain's tip may be from the plant's before the chain counts as another arm's [m].
SAME_TIP_TOLERANCE = 1e-6


def check_same_tip(chain, tip: np.ndarray) -> None:
    """Refuses a chain whose tip is not at ``tip``, where the controller's own arm has it.

    The rows' chain comes from the constraint system's arm at the state it
    read; a controller that takes it needs both to be its own. Controllers
    call this once, at the first step that takes a chain: a wrong wiring is
    an error, not a drift.

    Raises:
        InvalidInputError: the two tips are more than 1 µm apart.
    """
    gap = float(np.linalg.norm(np.asarray(chain[0])[-1] - tip))
    if not gap <= SAME_TIP_TOLERANCE:
        raise InvalidInputError(
            f"the chain kinematics the controller was given put the tip {gap:.3g} m from "
            "where its own arm model does at its state: the constraint system and the "
            "controller must be built on the same arm (the same tip frame) and read the "
            "same state"
        )


class TipMotion:
    """X, J and dJ/dt v of an arm's tip at one state, from its chain or its plant.

    From the chain points and joint axes of the state (what the constraint
    system's rows carry) it costs one compiled call, where the plant's three
    queries cost several microseconds each; the two agree to rounding
    (``core.jacobians.tip_motion``). The plant's context must hold the state
    for :meth:`from_plant`. J and dJ/dt v from the chain are written into
    arrays owned here, overwritten by the next call.
    """

    def __init__(self, arm: ArmKinematics, velocity_take):
        """``velocity_take`` picks the chain's columns from the plant's velocities."""
        n = arm.num_joints
        self._plant = arm.plant
        self._tip, self._world = arm.tip_frame, arm.plant.world_frame()
        self._origin, self._origin_flat = np.zeros((3, 1)), np.zeros(3)
        self._take = velocity_take
        self._prismatic = arm.prismatic.copy()
        self._jacobian, self._bias = np.zeros((3, n)), np.zeros(3)
        if use_numba():
            # Load the kernel now, for both kinds of chain a step is given:
            # views of one pose array (the compiled rows') and plain arrays.
            poses = np.zeros((n + 1, 4, 4))
            for chain in (
                (poses[:, :3, 3], poses[:-1, :3, 2]),
                (np.zeros((n + 1, 3)), np.zeros((n, 3))),
            ):
                self.from_chain(chain, np.zeros(n))

    def from_chain(self, chain, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J (3, n), dJ/dt v (3,), X (3,)) from (chain points, joint axes) and the rates v."""
        points, axes = chain
        J, bias = self._jacobian, self._bias
        if use_numba():
            chain_tip_motion(points, axes, self._prismatic, v, J, bias)
        else:
            J[:], bias[:] = tip_motion(points, axes, self._prismatic, v)
        return J, bias, points[-1]

    def from_plant(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J, dJ/dt v, X) from the plant's queries at ``context``."""
        plant, tip, world = self._plant, self._tip, self._world
        J = plant.CalcJacobianTranslationalVelocity(
            context,
            JacobianWrtVariable.kV,
            tip,
            self._origin_flat,  # type: ignore[arg-type]  # pydrake stub
            world,
            world,
        )[:, self._take]
        bias = plant.CalcBiasTranslationalAcceleration(
            context,
            JacobianWrtVariable.kV,
            tip,
            self._origin,  # type: ignore[arg-type]  # pydrake stub
            world,
            world,
        )[:, 0]
        X = plant.CalcPointsPositions(context, tip, self._origin, world)[:, 0]  # type: ignore[arg-type]  # pydrake stub
        return J, bias, X

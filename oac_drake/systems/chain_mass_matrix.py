"""The arm model's mass matrix and bias torque from the chain's poses and its links' inertias."""

from __future__ import annotations

import numpy as np

from oac_drake.core.chain_mass import chain_bias_torque, chain_mass_matrix
from oac_drake.core.compiled.chain_kernels import CompiledChain
from oac_drake.core.compiled.mass_kernels import chain_dynamics_into, chain_mass_matrix_into
from oac_drake.core.compiled.switch import use_numba
from oac_drake.model.arm import ArmKinematics
from oac_drake.model.link_inertias import chain_link_inertias


class ChainMassMatrix:
    """M(q) of the arm's joints (chain order), as the plant's ``CalcMassMatrix`` gives it.

    For a per-step path: the compiled kernel writes into buffers owned here
    (a call's result is overwritten by the next), with no call into Drake;
    with ``OAC_DRAKE_KERNELS=numpy`` the numpy reference, in a new array.
    Not for concurrent calls from several threads.
    """

    def __init__(self, arm: ArmKinematics):
        n = arm.num_joints
        self._inertias, self._reflected = chain_link_inertias(arm)
        self._prismatic = np.array(arm.prismatic, dtype=bool)
        self._forward = arm.forward
        self._kernel = use_numba()
        self._terms = CompiledChain(arm.forward).terms if self._kernel else np.zeros((0, 0))
        self._poses, self._links = np.zeros((n + 1, 4, 4)), np.zeros((n, 13))
        self._out = np.zeros((n, n))
        if self._kernel:
            self(np.zeros(n))  # loads (or compiles) the kernel now, not in a step

    def model_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What a kernel that computes M itself takes: pose terms, link and rotor inertias.

        ``mass_kernels.chain_mass_matrix_into``'s ``terms``, ``inertias`` and
        ``reflected``; the kernel brings its own scratch.
        """
        return self._terms, self._inertias, self._reflected

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """M at ``q`` (n,), chain order."""
        if not self._kernel:
            poses = self._forward.poses(np.asarray(q, dtype=float))
            return chain_mass_matrix(poses, self._prismatic, self._inertias, self._reflected)
        chain_mass_matrix_into(
            self._terms,
            np.ascontiguousarray(q, dtype=float),
            self._prismatic,
            self._inertias,
            self._reflected,
            self._poses,
            self._links,
            self._out,
        )
        return self._out


class ChainDynamics(ChainMassMatrix):
    """M(q) and C(q, v) v - tau_g(q) of the arm's joints (chain order), in one pass.

    What ``CalcMassMatrix`` and ``CalcBiasTerm - CalcGravityGeneralizedForces``
    give for the chain's joints, from the chain's poses, the links' inertias
    and the plant's gravity (read once), with no call into Drake and no
    context to set. Buffers as :class:`ChainMassMatrix`'s: each call
    overwrites the last one's result.
    """

    def __init__(self, arm: ArmKinematics):
        n = arm.num_joints
        self._gravity = np.array(arm.plant.gravity_field().gravity_vector(), dtype=float)
        self._wrenches, self._bias = np.zeros((n, 6)), np.zeros(n)
        super().__init__(arm)
        if self._kernel:
            self.mass_and_bias(np.zeros(n), np.zeros(n))  # loads the kernel now

    @property
    def gravity(self) -> np.ndarray:
        """(3,) the world's gravity vector the bias torque uses [m/s²]."""
        return self._gravity

    def mass_and_bias(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, C v - tau_g) at joint values ``q`` and rates ``v`` (n,), chain order."""
        if not self._kernel:
            poses = self._forward.poses(np.asarray(q, dtype=float))
            mass = chain_mass_matrix(poses, self._prismatic, self._inertias, self._reflected)
            v = np.asarray(v, dtype=float)
            return mass, chain_bias_torque(poses, self._prismatic, self._inertias, v, self._gravity)
        chain_dynamics_into(
            self._terms,
            np.ascontiguousarray(q, dtype=float),
            np.ascontiguousarray(v, dtype=float),
            self._prismatic,
            self._inertias,
            self._reflected,
            self._gravity,
            self._poses,
            self._links,
            self._wrenches,
            self._out,
            self._bias,
        )
        return self._out, self._bias

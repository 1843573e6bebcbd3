"""LeafSystem building the inputs of Drake's DiffIK from a scenario's signals."""

from __future__ import annotations

from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import BasicVector, BusValue, InputPort, LeafSystem, OutputPort

from oac_drake.core.obstacles import ObstacleSet


class DiffIkInputs(LeafSystem):
    """Builds DiffIK's ``position`` and ``desired_cartesian_velocities`` inputs.

    .. pydrake_system::

        name: DiffIkInputs
        input_ports:
        - state
        - ee_reference
        - obstacles
        output_ports:
        - position
        - desired_cartesian_velocities

    ``position`` is the full position vector of the checker's plant: the arm's
    measured joint angles at ``arm_position_indices`` and, at
    ``obstacle_position_indices[j]``, the centre of obstacle j (its x/y/z
    prismatic joints) when it is present, predicted ``lookahead`` seconds
    ahead at its current velocity, or ``parked[j]`` when it is absent.
    Non-finite joint angles are replaced by the nominal posture so the value
    stays finite (DiffIK throws on non-finite positions; the sampler holds
    the arm in that case).

    ``desired_cartesian_velocities`` holds one entry, keyed ``frame_key``:
    the spatial velocity with zero angular part and translational part
    ``dX_d + position_gain * (X_d - X)``, clamped to ``max_speed`` per axis,
    where X is the tip position at the measured joint angles.

    Args:
        plant: the checker's plant (finalized); a private context of it is used
            as scratch to compute X.
        tip_frame: the end-effector frame of that plant.
        frame_key: fully scoped name of ``tip_frame``.
        arm_position_indices: (n,) full-vector index of each of the arm's
            instance-ordered positions (the order of the state port).
        obstacle_position_indices: (k, 3) full-vector indices of each obstacle's
            x, y, z joints.
        parked: (k, 3) where absent obstacles are put.
        nominal_positions: (nq,) full positions used where the arm's are not finite.
        position_gain: K of the position correction [1/s].
        max_speed: clamp on each translational component of the desired velocity [m/s].
        lookahead: how far ahead obstacle centres are predicted [s].
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        tip_frame: Frame,
        frame_key: str,
        arm_position_indices,
        obstacle_position_indices,
        parked,
        nominal_positions,
        position_gain: float,
        max_speed: float,
        lookahead: float = 0.0,
    ):
        super().__init__()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        self._tip = tip_frame
        self._key = frame_key
        self._arm_idx = np.asarray(arm_position_indices, dtype=int)
        self._obs_idx = np.asarray(obstacle_position_indices, dtype=int).reshape(-1, 3)
        self._obs_flat = self._obs_idx.ravel()
        self._parked = np.asarray(parked, dtype=float).reshape(-1, 3)
        self._nominal = np.asarray(nominal_positions, dtype=float).copy()
        self._gain = float(position_gain)
        self._max_speed = float(max_speed)
        self._lookahead = float(lookahead)
        # _obstacle_positions' memory: the last set and its answer, the last shape ids' grouping.
        self._last_set: ObstacleSet | None = None
        self._last_positions = np.zeros(0)
        self._last_shapes: np.ndarray | None = None
        self._grouping: tuple = ()
        n = self._arm_idx.size
        self._n = n
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._reference_port = self.DeclareVectorInputPort("ee_reference", 9)
        self._obstacles_port = self.DeclareAbstractInputPort(
            "obstacles", Value[object](ObstacleSet.empty())
        )
        self._position_port = self.DeclareVectorOutputPort(
            "position",
            BasicVector(self._nominal.size),
            self._calc_position,
            prerequisites_of_calc={
                self._state_port.ticket(),
                self._obstacles_port.ticket(),
            },
        )
        bus = BusValue()
        bus.Set(self._key, AbstractValue.Make(SpatialVelocity(np.zeros(3), np.zeros(3))))  # type: ignore[arg-type]  # pydrake stub
        self._velocity_port = self.DeclareAbstractOutputPort(
            "desired_cartesian_velocities",
            lambda: Value[BusValue](bus),
            self._calc_velocity,
            prerequisites_of_calc={
                self._state_port.ticket(),
                self._reference_port.ticket(),
            },
        )

    def get_state_input_port(self) -> InputPort:
        return self._state_port

    def get_ee_reference_input_port(self) -> InputPort:
        return self._reference_port

    def get_obstacles_input_port(self) -> InputPort:
        return self._obstacles_port

    def get_position_output_port(self) -> OutputPort:
        return self._position_port

    def get_desired_cartesian_velocities_output_port(self) -> OutputPort:
        return self._velocity_port

    def full_positions(self, arm_q, obstacles: ObstacleSet) -> np.ndarray:
        """The checker-plant position vector for arm positions and obstacles.

        Args:
            arm_q: (n,) the arm's positions, instance order; non-finite entries
                take the nominal posture's value.
            obstacles: the obstacles present; shape j is model obstacle j, and a
                shape id outside [0, k) is ignored.

        Returns:
            (nq,) positions of the checker's plant.
        """
        q = self._nominal.copy()
        arm_q = np.asarray(arm_q, dtype=float)
        if np.isfinite(arm_q.sum()):  # every entry finite: one reduction, not a mask
            q[self._arm_idx] = arm_q
        else:
            finite = np.isfinite(arm_q)
            q[self._arm_idx[finite]] = arm_q[finite]
        if self._obs_flat.size:
            q[self._obs_flat] = self._obstacle_positions(obstacles)
        return q

    def _obstacle_positions(self, obstacles: ObstacleSet) -> np.ndarray:
        """(3k,) the model obstacles' positions for ``obstacles``; absent ones parked.

        Obstacle j of the model is shape j; a shape arrives as the spheres
        covering it, whose centres average to the shape's centre (the covers
        are symmetric about it). The last set's answer is kept (fixed
        obstacles are one set all run), and the grouping of the last shape
        ids (shared by the sets a moving source makes from one another).
        """
        if obstacles is self._last_set:
            return self._last_positions
        centers = self._parked.copy()
        if obstacles.count:
            shapes = obstacles.shape_ids
            if shapes is not self._last_shapes:
                starts = np.flatnonzero(np.r_[True, shapes[1:] != shapes[:-1]])
                counts = np.diff(np.r_[starts, shapes.size])[:, None]
                ids = shapes[starts]
                known = (ids >= 0) & (ids < centers.shape[0])
                single = bool(np.all(counts == 1))
                self._grouping = (starts, counts, ids[known], known, single)
                self._last_shapes = shapes
            starts, counts, targets, known, single = self._grouping
            predicted = obstacles.centers + self._lookahead * obstacles.velocities
            # A one-sphere shape's mean is the sphere's centre, to the bit.
            means = predicted if single else np.add.reduceat(predicted, starts, axis=0) / counts
            centers[targets] = means[known]
        positions = centers.ravel()
        self._last_set, self._last_positions = obstacles, positions
        return positions

    def _calc_position(self, context, output):
        arm_q = cast(np.ndarray, self._state_port.Eval(context))[: self._n]
        obstacles = cast(ObstacleSet, self._obstacles_port.Eval(context))
        output.SetFromVector(self.full_positions(arm_q, obstacles))

    def tip_position(self, arm_q) -> np.ndarray:
        """World position of the tip frame at the given arm positions.

        Args:
            arm_q: (n,) the arm's positions, instance order (non-finite
                entries as in :meth:`full_positions`).

        Returns:
            (3,) the tip's position in the world frame [m].
        """
        q = self._nominal.copy()
        arm_q = np.asarray(arm_q, dtype=float)
        finite = np.isfinite(arm_q)
        q[self._arm_idx[finite]] = arm_q[finite]
        self._plant.SetPositions(self._scratch, q)  # type: ignore[arg-type]  # pydrake stub
        return self._tip.CalcPoseInWorld(self._scratch).translation()  # type: ignore[return-value]  # pydrake stub

    def desired_velocity(self, arm_q, reference) -> np.ndarray:
        """The translational velocity DiffIK is asked for.

        Args:
            arm_q: (n,) the arm's positions, instance order.
            reference: (9,) [X_d; dX_d; ddX_d].

        Returns:
            (3,) ``dX_d + K (X_d - X)`` clamped to the maximum speed per axis;
            zero if the reference is not finite.
        """
        reference = np.asarray(reference, dtype=float)
        if not np.all(np.isfinite(reference)):
            return np.zeros(3)
        v = reference[3:6] + self._gain * (reference[:3] - self.tip_position(arm_q))
        return np.clip(v, -self._max_speed, self._max_speed)

    def _calc_velocity(self, context, output):
        arm_q = cast(np.ndarray, self._state_port.Eval(context))[: self._n]
        v = self.desired_velocity(arm_q, self._reference_port.Eval(context))
        bus = output.get_mutable_value()
        bus.Set(self._key, AbstractValue.Make(SpatialVelocity(np.zeros(3), v)))  # type: ignore[arg-type]  # pydrake stub

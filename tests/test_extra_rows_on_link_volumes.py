"""Extra rows (joint limits) join the active set of an arm with link volumes (capsules)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import MultibodyPlant
from serial_arm import write_serial_arm

from oac_drake.core.extra_rows import ROW_JOINT_LIMIT, ROW_OBSTACLE
from oac_drake.core.joint_limit_rows import UPPER_LIMIT_ID, JointLimitRows
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.model.arm import add_arm
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem


def _active(system, arm, q, obstacles):
    context = system.CreateDefaultContext()
    system.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
    state = np.zeros(2 * arm.num_joints)
    state[arm.position_indices] = q
    system.get_state_input_port().FixValue(context, state)
    return system.get_active_constraints_output_port().Eval(context)


def test_joint_limit_rows_rank_with_capsule_pairs(tmp_path):
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, write_serial_arm(tmp_path, 7), link_volumes="capsules")
    assert arm.link_segments is not None
    n = arm.num_joints
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    q = np.linspace(0.1, 0.6, n)
    q[2] = upper[2] - 0.005  # inside joint 3's margin: its upper-limit row is active
    points, _ = arm.forward.chain_points(q)
    obstacles = ObstacleSet(0.5 * (points[3] + points[4])[None, :] + 0.05, soi_radii=0.06)
    limits = JointLimitRows(lower, upper, 0.05)
    plain = ObstacleConstraintSystem(arm, max_rows=5, overload_policy="closest")
    both = ObstacleConstraintSystem(arm, max_rows=5, overload_policy="closest", extra_rows=[limits])
    pairs = _active(plain, arm, q, obstacles)
    merged = _active(both, arm, q, obstacles)
    assert pairs.count >= 1
    assert merged.count == pairs.count + 1
    is_limit = merged.kinds == ROW_JOINT_LIMIT
    assert is_limit.sum() == 1 and (merged.kinds[~is_limit] == ROW_OBSTACLE).all()
    row = np.flatnonzero(is_limit)[0]
    assert merged.links[row] == 2 and merged.obstacle_ids[row] == UPPER_LIMIT_ID
    expected = np.zeros(n)
    expected[2] = -1.0  # g = theta_max - theta - margin falls as joint 3 rises
    np.testing.assert_allclose(merged.jacobian[row], expected * limits.scale[2])
    assert merged.g[row] < 0
    # The capsule rows are those of the pairs alone, in the same order.
    for name in ("g", "jacobian", "links", "obstacle_ids", "points"):
        np.testing.assert_allclose(
            getattr(merged, name)[~is_limit], getattr(pairs, name), rtol=1e-7, atol=1e-12
        )
    # One selection: the rows come closest first, whatever their kind.
    assert np.all(np.diff(merged.g) >= 0)

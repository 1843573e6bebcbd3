"""What a scenario asks that its build can do but not deliver: said in the log, not refused."""

from __future__ import annotations

import logging

import numpy as np

from oac_drake.model.arm import ArmKinematics
from oac_drake.model.arm_geometry import arm_geometry_ids
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.adaptive_start import gravity_holding_torque
from oac_drake.systems.pair_distance import pair_signed_distance

_log = logging.getLogger(__name__)


def warn_if_position_only(scenario: Scenario, controller_name: str, config: object) -> None:
    """Logs a full-pose scenario given to a controller that tracks the position only.

    The controllers with a ``task_dimension`` (adaptive, qp) track the full
    pose; the others are fed the position part of the reference.
    """
    if scenario.task_dimension == 6 and not hasattr(config, "task_dimension"):
        _log.warning(
            "scenario %r asks for the tip's full pose; %s tracks its position only and "
            "leaves the orientation free (ee_rot_* metrics report it)",
            scenario.name,
            controller_name,
        )


def warn_if_gravity_exceeds_effort(scenario: Scenario, arm: ArmKinematics, q0: np.ndarray) -> None:
    """Logs the joint whose effort limit falls farthest below what gravity asks at ``q0``."""
    holding = np.abs(gravity_holding_torque(arm, q0))
    effort = arm.effort_limits()
    short = np.flatnonzero(holding > effort)
    if short.size:
        i = int(short[np.argmax(holding[short] / effort[short])])
        unit = "N" if arm.prismatic[i] else "N m"
        _log.warning(
            "scenario %r: joint %s needs %.3g %s to hold the start pose against gravity; its "
            "effort limit is %.3g %s: no controller can hold the arm there",
            scenario.name, arm.joints[i].name(), holding[i], unit, effort[i], unit,
        )  # fmt: skip


def warn_if_obstacle_overlaps_arm(
    scenario: Scenario, arm: ArmKinematics, diagram, scene_graph, shapes=None
) -> None:
    """Logs each obstacle present at the start that overlaps one of the arm's links.

    Measured against the links' collision geometry in SceneGraph at the
    scenario's initial joint angles: a sphere exactly, another shape as the
    geometry ``shapes`` (the scenario's ObstacleGeometry, which registers
    every shape but a sphere) registered for it. The constraint system's own
    warning measures to the links' constraint volumes, which on the shipped
    arm are its centre lines: a link 41 mm into an obstacle passed it.
    """
    present = [(j, o) for j, o in enumerate(scenario.obstacles) if o.appear_time <= 0.0]
    if not present:
        return
    root = diagram.CreateDefaultContext()
    plant = arm.plant
    q = np.zeros(arm.num_joints)
    q[arm.position_indices] = scenario.initial_positions
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), arm.model_instance, q)  # type: ignore[arg-type]  # pydrake stub
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(root))
    links = arm_geometry_ids(arm)
    link_set = set(links)
    for j, obstacle in present:
        if obstacle.kind == "sphere":
            found = query.ComputeSignedDistanceToPoint(np.asarray(obstacle.center), np.inf)
            r = obstacle.physical_radius
            gaps = [(d.distance - r, d.id_G) for d in found if d.id_G in link_set]
        elif shapes is not None:
            gaps = _shape_gaps(query, shapes.geometry_ids[j], links)
        else:
            continue
        gap, link = min(gaps, default=(np.inf, None), key=lambda pair: pair[0])
        if gap < 0.0:
            inspector = query.inspector()
            _log.warning(
                "scenario %r: obstacles[%d] overlaps the arm's %s by %.1f mm at the start: the "
                "run starts in collision, and avoidance can only push the link out",
                scenario.name,
                j,
                inspector.GetName(inspector.GetFrameId(link)),
                -1e3 * gap,
            )


def _shape_gaps(query, shape, links) -> list:
    """(signed distance, link geometry) of ``shape`` to each link SceneGraph can measure it to."""
    gaps = []
    for link in links:
        try:
            gaps.append((pair_signed_distance(query, shape, link), link))
        except RuntimeError:  # a pair of shapes SceneGraph has no distance for: no warning
            continue
    return gaps

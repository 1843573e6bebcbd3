"""The arm's own constraint rows a controller's settings ask for, for its constraint system.

A controller's ``joint_limit_constraints`` and ``self_collision`` settings act
through the rows its ObstacleConstraintSystem offers it: the controller
itself only sees rows. ``build_scenario_diagram`` wires them; a diagram of
your own passes ``extra_rows=adaptive_arm_limit_sources(config, arm,
scene_graph)`` (or :func:`qp_arm_limit_sources`) to the constraint system.
"""

from __future__ import annotations

from oac_drake.core.extra_rows import NearerThan, RowSource
from oac_drake.core.self_collision_rows import SelfCollisionSettings
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.model.self_pairs import self_collision_rows, self_pair_row_scales
from oac_drake.systems.adaptive_config import (
    AdaptiveControllerConfig,
    joint_limit_rows,
    zone_lead,
)
from oac_drake.systems.arm_gains import sample_arm
from oac_drake.systems.default_gains import gains_task_mass
from oac_drake.systems.qp_config import QpControllerConfig

#: Broadphase margin beyond the influence distance [m], as the builder's constraint systems have.
PRUNE_MARGIN = 0.1


def self_collision_sources(
    arm: ArmKinematics,
    scene_graph,
    settings: SelfCollisionSettings | None,
    influence_distance: float,
    gains_arm: ArmKinematics | None = None,
) -> list[RowSource]:
    """The arm's self-collision rows, [] when ``settings`` is None or no pair is left to check.

    The capsules are fitted to the arm's collision geometry in ``scene_graph``
    (a SceneGraph, or None only with ``settings`` None). Pairs farther than
    ``influence_distance`` plus :data:`PRUNE_MARGIN` are pruned by their
    bounding spheres, as the obstacles are.

    ``gains_arm``: the rows are for the adaptive controller, whose constraint
    gains are a bandwidth on that arm's task mass; each pair's rows are
    scaled to it (:func:`~oac_drake.model.self_pairs.self_pair_row_scales`
    over the arm's gain samples). None: unscaled rows (the QP's barriers do
    not depend on a row's scale).

    Raises:
        InvalidInputError: ``settings`` without a ``scene_graph``, or a
            ``scene_graph`` that is not the arm's plant's.
    """
    if settings is None:
        return []
    if scene_graph is None:
        raise InvalidInputError(
            "self-collision rows are fitted to the arm's collision geometry: pass the "
            "SceneGraph the arm's plant is registered with"
        )
    if not callable(getattr(scene_graph, "model_inspector", None)):
        raise InvalidInputError(
            "self-collision rows take the SceneGraph the arm's plant is registered with; "
            f"got a {type(scene_graph).__name__}"
        )
    source = arm.plant.get_source_id() if arm.plant.geometry_source_is_registered() else None
    if source is None or not scene_graph.model_inspector().SourceIsRegistered(source):
        raise InvalidInputError(
            "self-collision rows are fitted to the arm's collision geometry, and this "
            "SceneGraph does not hold it: pass the SceneGraph the arm's plant is registered "
            "with (AddMultibodyPlantSceneGraph's second value)"
        )
    scale = None
    if gains_arm is not None:
        samples = sample_arm(gains_arm)
        mass = gains_task_mass(gains_arm, samples)
        configurations = [sample.q for sample in samples]
        masses = [sample.mass for sample in samples]

        def scale(rows):
            return self_pair_row_scales(rows, gains_arm, configurations, masses, mass)

    rows = self_collision_rows(
        arm,
        scene_graph.model_inspector(),
        settings.margin,
        settings.skip,
        max(influence_distance, 0.0) + PRUNE_MARGIN,
        scale,
    )
    return [rows] if rows.num_pairs else []


def adaptive_arm_limit_sources(
    config: AdaptiveControllerConfig,
    arm: ArmKinematics,
    scene_graph=None,
    nominal: ArmKinematics | None = None,
) -> list[RowSource]:
    """The joint-limit and self-collision rows an AdaptiveController of ``config`` on ``arm`` takes.

    For its ObstacleConstraintSystem's ``extra_rows``. The rows keep the
    activation zone where obstacle pairs widen theirs by approach speed
    (the constraint system's influence distance is then the widest zone).

    Args:
        config: the controller's settings.
        arm: the arm it drives.
        scene_graph: the SceneGraph of the arm's plant; needed with
            ``config.self_collision`` only.
        nominal: the arm model the controller's gains come from (its
            ``nominal``); ``arm`` if None.

    Raises:
        InvalidInputError: a joint-limit margin the arm cannot take, or
            self-collision rows without a SceneGraph.
    """
    zone = config.activation_zone
    limits = joint_limit_rows(config, arm, nominal)
    sources: list[RowSource] = [] if limits is None else [limits]
    sources += self_collision_sources(arm, scene_graph, config.self_collision, zone, nominal or arm)
    widened = max(zone, zone_lead(config)[1]) > zone
    return [NearerThan(rows, zone) if widened else rows for rows in sources]


def qp_arm_limit_sources(
    config: QpControllerConfig, arm: ArmKinematics, scene_graph=None
) -> list[RowSource]:
    """The self-collision rows a QpController of ``config`` on ``arm`` takes.

    The QP's joint limits are rows of its own, not the constraint system's.

    Raises:
        InvalidInputError: self-collision rows without a SceneGraph.
    """
    return self_collision_sources(
        arm, scene_graph, config.self_collision, config.influence_distance
    )

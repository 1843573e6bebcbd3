"""The link volumes an arm's critical points are taken on: its chain, or capsules."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.core.link_segments import LinkSegments, make_link_segments
from oac_drake.errors import InvalidInputError, InvalidModelError
from oac_drake.model.arm import ArmKinematics, add_arm, is_shipped_arm
from oac_drake.model.capsules import LinkCapsule, fit_link_capsules

#: How :func:`~oac_drake.model.add_arm` describes the link volumes.
LINK_VOLUME_MODES: tuple[str, ...] = ("auto", "capsules", "chain")


def attach_link_volumes(
    arm: ArmKinematics,
    mode: str,
    model: str | Path | None,
    base_frame: str | None,
    tip_frame: str,
    tip_in_body: tuple[str, Sequence[float]] | None,
) -> ArmKinematics:
    """``arm`` with its link volumes, as ``mode`` asks.

    "chain": the segments between consecutive joint origins, radius 0 (the
    method's links, exact for an arm whose links lie on those segments, as the
    shipped one's do). "capsules": the capsules of
    :func:`~oac_drake.model.fit_link_capsules`, one per body with collision
    geometry, fitted to the model's collision geometry (loaded once per model
    in a plant of its own, so the caller's plant needs no SceneGraph); a link
    without collision geometry has none. "auto": capsules for every model that
    has collision geometry on its chain, except the shipped arm, which keeps its
    exact chain.

    Raises:
        InvalidInputError: ``mode`` is not one of :data:`LINK_VOLUME_MODES`.
        InvalidModelError: "capsules" for a model without collision geometry.
    """
    if mode not in LINK_VOLUME_MODES:
        raise InvalidInputError(f"link_volumes must be one of {LINK_VOLUME_MODES}; got {mode!r}")
    if mode == "chain" or (mode == "auto" and is_shipped_arm(arm)):
        return arm
    tip = None if tip_in_body is None else (tip_in_body[0], tuple(map(float, tip_in_body[1])))
    capsules = _model_capsules(None if model is None else str(model), base_frame, tip_frame, tip)
    if not capsules:
        if mode == "capsules":
            raise InvalidModelError(
                f"{arm.model_source}: no collision geometry on the chain's links to fit "
                "capsules to; use link_volumes='chain'"
            )
        return arm
    return dataclasses.replace(arm, link_segments=capsule_segments(arm, capsules))


def prefit_link_volumes(
    mode: str,
    model: str | Path | None,
    base_frame: str | None,
    tip_frame: str,
    tip_in_body: tuple[str, Sequence[float]] | None,
) -> None:
    """Fits the capsules :func:`attach_link_volumes` will attach, while the model's file is there.

    For ``add_arm(finalize=False)``: the arm is described later, perhaps
    after a temporary model file is gone, and perhaps at a tip of its own;
    the capsules (per body) are fitted with ``add_arm``'s tip.
    """
    if mode == "chain" or model is None:  # the shipped arm's "auto" is its chain
        return
    tip = None if tip_in_body is None else (tip_in_body[0], tuple(map(float, tip_in_body[1])))
    _model_capsules(str(model), base_frame, tip_frame, tip)


def capsule_segments(arm: ArmKinematics, capsules: Sequence[LinkCapsule]) -> LinkSegments:
    """The capsules as the flat per-segment arrays of the per-step path."""
    return make_link_segments(
        np.array([c.link for c in capsules], dtype=np.intp),
        np.array([c.p0 for c in capsules]).reshape(-1, 3),
        np.array([c.p1 for c in capsules]).reshape(-1, 3),
        np.array([c.radius for c in capsules], dtype=float),
        frames_from_bodies(arm),
    )


def frames_from_bodies(arm: ArmKinematics) -> np.ndarray:
    """(n, 4, 4) pose of each chain body in its link's kinematic frame.

    The kinematic frame of link i is the one whose world pose is
    ``arm.forward.poses(q)[i]``; both are fixed in the body, so one
    configuration (the plant's default) gives the constant transform.
    """
    plant = arm.plant
    context = plant.CreateDefaultContext()
    q = plant.GetPositions(context, arm.model_instance)[arm.position_indices]
    frames = arm.forward.poses(q)[: arm.num_joints]
    bodies = np.array([plant.EvalBodyPoseInWorld(context, b).GetAsMatrix4() for b in arm.bodies])
    return np.linalg.solve(frames, bodies)


@lru_cache(maxsize=32)
def _model_capsules(
    model: str | None,
    base_frame: str | None,
    tip_frame: str,
    tip_in_body: tuple[str, tuple[float, ...]] | None,
) -> tuple[LinkCapsule, ...]:
    """The model's link capsules, fitted in a plant and SceneGraph of their own."""
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    _, arm = add_arm(
        plant,
        model,
        base_frame=base_frame,
        tip_frame=tip_frame,
        tip_in_body=tip_in_body,
        link_volumes="chain",
    )
    assert arm is not None
    return fit_link_capsules(arm, scene_graph.model_inspector())

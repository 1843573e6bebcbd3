"""Finding the serial chain of an arm model in a MultibodyPlant."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import Frame, PrismaticJoint, RevoluteJoint

from oac_drake.errors import InvalidFrameError, InvalidModelError
from oac_drake.model.robots import fixed_joints_hint


def find_frame(plant, instance, name: str, source: str) -> Frame:
    """The frame ``name`` of ``instance``; the error lists the frames there are."""
    if plant.HasFrameNamed(name, instance):
        return plant.GetFrameByName(name, instance)
    names = sorted(plant.get_frame(i).name() for i in plant.GetFrameIndices(instance))
    raise InvalidFrameError(
        f"{source} has no frame named {name!r}; its frames are: {', '.join(names)}"
    )


def root_body(plant, instance, source: str):
    """The one body of ``instance`` that no joint of the instance moves."""
    children = {plant.get_joint(j).child_body().index() for j in plant.GetJointIndices(instance)}
    roots = [b for b in plant.GetBodyIndices(instance) if b not in children]
    if len(roots) != 1:
        names = [plant.get_body(b).name() for b in roots]
        raise InvalidModelError(
            f"{source} must have one root body to weld; found {names or 'none'} "
            "(add_arm's base_frame= chooses one)"
        )
    return plant.get_body(roots[0])


def weld_base(plant, instance, base_frame, X_WBase, source: str) -> None:
    """Welds the model's base to the world, unless the model does it itself (a "world" link)."""
    world = plant.world_body().index()
    anchors = [
        plant.get_joint(j).name()
        for j in plant.GetJointIndices(instance)
        if plant.get_joint(j).parent_body().index() == world
    ]
    if anchors and (base_frame is not None or X_WBase is not None):
        raise InvalidModelError(
            f"{source} joins its base to the world itself (joint {anchors[0]!r} from its "
            "'world' link): its base cannot be welded again or moved; place it in the model"
        )
    if anchors:
        return
    if base_frame is not None:
        frame = find_frame(plant, instance, base_frame, source)
    else:
        frame = root_body(plant, instance, source).body_frame()
    plant.WeldFrames(plant.world_frame(), frame, X_WBase or RigidTransform())


def welded_bodies(plant, body) -> set:
    """Indices of ``body`` and of every body welded to it."""
    return {b.index() for b in plant.GetBodiesWeldedTo(body)} | {body.index()}


def check_chain_joint(joint, source: str) -> None:
    """Refuses a joint the chain cannot hold: not revolute or prismatic, or unable to move.

    A joint whose limits leave it no motion (equal position limits, a zero
    velocity limit) is a weld written as a joint: the controllers would give
    it a task row and limit rows that contradict each other (the QP's bounds
    cross, the adaptive law's two limit rows push against each other).
    """
    if not isinstance(joint, (RevoluteJoint, PrismaticJoint)):
        raise InvalidModelError(
            f"{source}: joint {joint.name()!r} is a {joint.type_name()} joint; "
            "only revolute and prismatic joints are supported in a serial chain"
        )
    lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
    speed = min(-joint.velocity_lower_limits()[0], joint.velocity_upper_limits()[0])
    if lower == upper:
        raise InvalidModelError(
            f"{source}: joint {joint.name()!r} has equal lower and upper position limits "
            f"({lower:g}) and cannot move; make it a fixed joint in the model, or give it "
            "a range"
        )
    if speed <= 0.0:
        raise InvalidModelError(
            f"{source}: joint {joint.name()!r} has a velocity limit of {speed:g} and cannot "
            "move; make it a fixed joint in the model, or give it a velocity limit > 0"
        )


def order_chain(plant, joints, source: str) -> list:
    """Orders the joints from base to tip; refuses anything but one chain."""
    world = plant.world_body()
    by_parent_group: dict = {}
    for joint in joints:
        by_parent_group.setdefault(frozenset(welded_bodies(plant, joint.parent_body())), []).append(
            joint
        )
    for children in by_parent_group.values():
        if len(children) > 1:
            raise InvalidModelError(
                f"{source} is not a serial chain: joints "
                f"{[j.name() for j in children]} share one parent. A gripper's "
                f"fingers branch the chain that way: {fixed_joints_hint(source)}"
            )
    ordered = []
    group = frozenset(welded_bodies(plant, world))
    while group in by_parent_group:
        joint = by_parent_group.pop(group)[0]
        ordered.append(joint)
        group = frozenset(welded_bodies(plant, joint.child_body()))
    if by_parent_group or not ordered:
        stray = [j.name() for js in by_parent_group.values() for j in js]
        raise InvalidModelError(
            f"{source} is not a serial chain from the welded base: joints {stray} "
            "are not reached from it (is the base welded to the world?)"
        )
    return ordered


def instance_indices(plant, instance, ordered) -> tuple[np.ndarray, np.ndarray]:
    """Where each chain joint sits in the model instance's positions and velocities."""
    marker_q = np.zeros(plant.num_positions())
    marker_v = np.zeros(plant.num_velocities())
    for i, joint in enumerate(ordered):
        marker_q[joint.position_start()] = i + 1
        marker_v[joint.velocity_start()] = i + 1
    local_q = plant.GetPositionsFromArray(instance, marker_q)
    local_v = plant.GetVelocitiesFromArray(instance, marker_v)
    position_indices = np.array(
        [int(np.flatnonzero(local_q == i + 1)[0]) for i in range(len(ordered))]
    )
    velocity_indices = np.array(
        [int(np.flatnonzero(local_v == i + 1)[0]) for i in range(len(ordered))]
    )
    if len(local_q) != len(ordered) or len(local_v) != len(ordered):
        raise InvalidModelError("the arm's model instance has degrees of freedom outside its chain")
    return position_indices, velocity_indices


def tip_off_the_chain(plant, ordered, tip: Frame, tip_frame: str, source: str) -> str:
    """Why ``tip`` cannot end the chain ``ordered``: the joints that move past it, if any."""
    last_body = ordered[-1].child_body()
    message = (
        f"{source}: tip frame {tip_frame!r} is on body {tip.body().name()!r}, "
        f"which is not welded to the last link {last_body.name()!r}"
    )
    first = next(
        (k for k, joint in enumerate(ordered)
         if tip.body().index() in welded_bodies(plant, joint.parent_body())),
        None,
    )  # fmt: skip
    if first is not None:
        past = [joint.name() for joint in ordered[first:]]
        message += f": joints {past} move past the tip; {fixed_joints_hint(source)}"
    return message

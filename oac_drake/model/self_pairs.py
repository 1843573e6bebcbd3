"""Which parts of an arm can collide with each other: its links, and the pairs worth checking.

A link is a chain body with every body of the arm's model instance welded to
it (a flange, a hand, a payload); the base is the root body's welded group,
link :data:`BASE_LINK`. Adjacent links touch at their joint by construction
(their collision shapes usually overlap there), so they are skipped by
default; a model whose shapes overlap elsewhere names more pairs to skip.
"""

from __future__ import annotations

from collections.abc import Iterable

from pydrake.geometry import GeometryId
from pydrake.multibody.tree import RigidBody

from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics

#: Link index of the arm's base (the chain's links are 0..n-1).
BASE_LINK = -1


def link_bodies(arm: ArmKinematics) -> dict[int, list[RigidBody]]:
    """The bodies of each link, :data:`BASE_LINK` first, then chain order.

    Bodies of other model instances (the world, a table) are not the arm's.
    """
    plant = arm.plant
    groups: dict[int, list[RigidBody]] = {}
    roots = [arm.joints[0].parent_body(), *arm.bodies]
    for link, root in zip(range(BASE_LINK, arm.num_joints), roots):
        welded = [root, *plant.GetBodiesWeldedTo(root)]
        seen: set = set()
        groups[link] = []
        for body in welded:
            if body.index() in seen or body.model_instance() != arm.model_instance:
                continue
            seen.add(body.index())
            groups[link].append(body)
    return groups


def link_pairs(
    links: Iterable[int], skip: Iterable[tuple[int, int]] | None = None
) -> list[tuple[int, int]]:
    """The pairs (a, b), a < b, of ``links`` to check for self-collision.

    Args:
        links: link indices (:data:`BASE_LINK` for the base).
        skip: pairs never checked, in either order; None: adjacent links
            (|a - b| = 1, the base being next to link 0).
    """
    ordered = sorted(set(links))
    if skip is None:
        skipped = {(a, a + 1) for a in ordered}
    else:
        skipped = set()
        for pair in skip:
            if len(pair) != 2:
                raise InvalidInputError(f"a skipped pair names two links; got {pair!r}")
            a, b = int(pair[0]), int(pair[1])
            skipped.add((min(a, b), max(a, b)))
    return [
        (a, b) for i, a in enumerate(ordered) for b in ordered[i + 1 :] if (a, b) not in skipped
    ]


def self_collision_geometry_pairs(
    arm: ArmKinematics, skip: Iterable[tuple[int, int]] | None = None
) -> list[tuple[GeometryId, GeometryId]]:
    """Collision geometry pairs of the links :func:`link_pairs` checks.

    Args:
        arm: the arm, in a plant registered with a SceneGraph.
        skip: see :func:`link_pairs`.
    """
    plant = arm.plant
    geometry = {
        link: [gid for body in bodies for gid in plant.GetCollisionGeometriesForBody(body)]
        for link, bodies in link_bodies(arm).items()
    }
    with_geometry = [link for link, ids in geometry.items() if ids]
    return [
        (ga, gb)
        for a, b in link_pairs(with_geometry, skip)
        for ga in geometry[a]
        for gb in geometry[b]
    ]

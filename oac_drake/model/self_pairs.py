"""Which parts of an arm can collide with each other: its links, and the pairs worth checking.

A link is a chain body with every body of the arm's model instance welded to
it (a flange, a hand, a payload); the base is the root body's welded group,
link :data:`BASE_LINK`. Adjacent links touch at their joint by construction
(their collision shapes usually overlap there), so they are skipped by
default, and so are the pairs whose capsules already overlap at the arm's
home configuration: across a short link (a wrist) two links can overlap in
every configuration, which no controller can change (the "always in
collision" pairs a motion planner's set-up disables). A model whose shapes
overlap elsewhere names the pairs to skip itself.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from pydrake.geometry import GeometryId, SceneGraphInspector
from pydrake.multibody.tree import RigidBody
from scipy.optimize import minimize

from oac_drake.core.extra_rows import ChainState
from oac_drake.core.jacobians import point_jacobians
from oac_drake.core.self_collision_rows import BASE_LINK, DEFAULT_SELF_MARGIN, SelfCollisionRows
from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.model.capsules import LinkCapsule, fit_base_capsules, fit_link_capsules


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


def self_collision_rows(
    arm: ArmKinematics,
    inspector: SceneGraphInspector,
    margin: float = DEFAULT_SELF_MARGIN,
    skip: Iterable[tuple[int, int]] | None = None,
    prune_distance: float | None = None,
    scale=None,
) -> SelfCollisionRows:
    """The self-collision rows of the arm's link capsules (fitted to its collision geometry).

    A body whose one collision shape is a capsule or a sphere has that shape
    as its capsule (``exact_shapes`` of
    :func:`~oac_drake.model.capsules.fit_link_capsules`): an enclosure would
    reach a radius past each end and make pairs across a joint look in
    contact where their shapes are centimetres apart.

    Args:
        arm: the arm, in a plant registered with a SceneGraph.
        inspector: that SceneGraph's ``model_inspector()``.
        margin: [m] the clearance the rows keep between capsules.
        skip: link pairs never checked; None: :func:`default_skipped_pairs`
            with a clearance of twice the margin (pairs whose rows would be
            active, or nearly, in the arm's rest pose) and the pairs across
            one link that never come within the margin.
        prune_distance: see :class:`~oac_drake.core.self_collision_rows.SelfCollisionRows`.
        scale: see :class:`~oac_drake.core.self_collision_rows.SelfCollisionRows`;
            a callable takes the unscaled rows and returns the scales
            (:func:`self_pair_row_scales` with its other arguments bound).
    """
    capsules, links, ends, radii = _capsules_in_joint_frames(arm, inspector)
    skipped = (
        default_skipped_pairs(arm, inspector, 2.0 * margin, never_within=margin)
        if skip is None
        else list(skip)
    )
    checked = set(link_pairs(set(links.tolist()), skipped))
    pairs = [
        (i, j)
        for i in range(len(capsules))
        for j in range(i + 1, len(capsules))
        if (min(links[i], links[j]), max(links[i], links[j])) in checked
    ]
    rows = SelfCollisionRows(arm.num_joints, links, ends, radii, pairs, margin, prune_distance)
    if callable(scale):
        scale = scale(rows)
    if scale is not None:
        rows = SelfCollisionRows(
            arm.num_joints, links, ends, radii, pairs, margin, prune_distance, scale
        )
    rows.built_for = arm.signature()
    return rows


def self_pair_row_scales(
    rows: SelfCollisionRows,
    arm: ArmKinematics,
    configurations: Iterable[np.ndarray],
    mass_matrices: Iterable[np.ndarray],
    task_mass: float,
) -> np.ndarray:
    """(P,) the factor min(1, sqrt(m_p / m)) that puts each pair's rows on the constraint gains.

    The constraint gains are a bandwidth on the task mass m, and their
    damping is near its discrete bound there. A pair's row pushes the
    relative motion of its two closest points; m_p is the least inertia of
    that motion, 1 / lambda_max((J_b - J_a) M^-1 (J_b - J_a)^T) over the
    sampled configurations and the four pairs of segment ends (J of a point
    fixed on its link, zero on the base). Rows times sqrt(m_p / m) give a pair
    lighter than m (a hand against the base) the bandwidth the gains give m,
    as the joint-limit rows' levers do; heavier pairs keep the gains.

    Args:
        rows: the pairs, unscaled.
        arm: their arm (its chain kinematics).
        configurations: sampled q, chain order.
        mass_matrices: M at each, chain order.
        task_mass: m [kg] > 0.
    """
    lightest = np.full(rows.num_pairs, np.inf)
    a, b = rows.pairs[:, 0], rows.pairs[:, 1]
    link_a, link_b = rows._link_a, rows._link_b
    for q, mass in zip(configurations, mass_matrices):
        poses = arm.forward.poses(np.asarray(q, float))
        origins, axes = poses[:-1, :3, 3], poses[:-1, :3, 2]
        prismatic = arm.prismatic if arm.prismatic.any() else None
        segments = rows.segments(poses)
        inverse = np.linalg.inv(mass)
        for end_a in (0, 1):
            for end_b in (0, 1):
                jac_b = point_jacobians(segments[b, end_b], link_b, origins, axes, prismatic)
                jac_a = point_jacobians(
                    segments[a, end_a], np.maximum(link_a, 0), origins, axes, prismatic
                )
                relative = jac_b - jac_a * (link_a >= 0)[:, None, None]
                mobility = np.linalg.eigvalsh(relative @ inverse @ relative.transpose(0, 2, 1))
                with np.errstate(divide="ignore"):
                    lightest = np.minimum(lightest, 1.0 / mobility[:, -1])
    return np.minimum(1.0, np.sqrt(lightest / float(task_mass)))


def default_skipped_pairs(
    arm: ArmKinematics,
    inspector: SceneGraphInspector,
    clearance: float = 0.0,
    never_within: float | None = None,
) -> list[tuple[int, int]]:
    """Adjacent links, links closer than ``clearance`` [m] at home, and links that never near.

    Home is the arm's :meth:`~oac_drake.model.arm.ArmKinematics.home_positions`
    (a registry arm's q0, else the middle of its limits). With
    ``never_within`` [m], a pair of links across one link (a and a + 2, whose
    relative pose depends only on the two joints between them) is skipped too
    when its capsules cannot come within that distance anywhere in those two
    joints' ranges (:func:`closest_across_one_link`): its row could never
    bind, but across a short link it would sit in the activation zone in
    every configuration, a small weight on the controller for good.
    """
    capsules, links, ends, radii = _capsules_in_joint_frames(arm, inspector)
    adjacent = {(a, a + 1) for a in range(BASE_LINK, arm.num_joints - 1)}
    candidates = [
        (i, j)
        for i in range(len(capsules))
        for j in range(i + 1, len(capsules))
        if links[i] != links[j]
        and (min(links[i], links[j]), max(links[i], links[j])) not in adjacent
    ]
    skipped = set(adjacent)
    if candidates:
        rows = SelfCollisionRows(arm.num_joints, links, ends, radii, candidates, 0.0)
        home = arm.home_positions()
        poses = arm.forward.poses(home)
        state = ChainState(home, np.zeros_like(home), poses, poses[:, :3, 3], poses[:-1, :3, 2])
        g = rows.values(state).min(axis=0)
        for (i, j), value in zip(candidates, g):
            if value < clearance:
                skipped.add((min(links[i], links[j]), max(links[i], links[j])))
    if never_within is not None:
        for pair, nearest in closest_across_one_link(arm, links, ends, radii).items():
            if pair not in skipped and nearest >= never_within + NEVER_WITHIN_TOLERANCE:
                skipped.add(pair)
    return sorted(skipped)


#: [m] how much nearer than found a pair across one link is taken to come
#: (the search's resolution), before it is skipped as never within reach.
NEVER_WITHIN_TOLERANCE = 0.002
#: Grid points per joint of :func:`closest_across_one_link`'s search.
ACROSS_GRID = 37


def closest_across_one_link(
    arm: ArmKinematics, links: np.ndarray, ends: np.ndarray, radii: np.ndarray
) -> dict[tuple[int, int], float]:
    """The least clearance d - r_a - r_b [m] of each pair of links across one link.

    Links a and a + 2 (the base, -1, and link 1 too) move relative to each
    other only through joints a + 1 and a + 2, so their least clearance is a
    search over those two joints' ranges (infinite limits: one turn): a
    37 x 37 grid, then a bounded local minimisation from its best point.
    The other joints stay at home. Cached per arm geometry.

    Args:
        arm: the arm.
        links: (k,) each capsule's link.
        ends: (k, 2, 3) capsule ends in their links' joint frames.
        radii: (k,) capsule radii.
    """
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    home = arm.home_positions()
    key = (
        arm.forward.terms.tobytes(), links.tobytes(), ends.tobytes(), radii.tobytes(),
        lower.tobytes(), upper.tobytes(), home.tobytes(),
    )  # fmt: skip
    if key in _ACROSS_CACHE:
        return _ACROSS_CACHE[key]
    n = arm.num_joints
    lower = np.where(np.isfinite(lower), lower, -np.pi)
    upper = np.where(np.isfinite(upper), upper, np.pi)
    found: dict[tuple[int, int], float] = {}
    for a in range(BASE_LINK, n - 2):
        capsule_pairs = [
            (i, j) for i in np.flatnonzero(links == a) for j in np.flatnonzero(links == a + 2)
        ]
        if not capsule_pairs:
            continue
        rows = SelfCollisionRows(n, links, ends, radii, capsule_pairs, 0.0)
        joints = np.array([a + 1, a + 2])

        def clearance(x, rows=rows, joints=joints):
            q = home.copy()
            q[joints] = x
            poses = arm.forward.poses(q)
            state = ChainState(q, np.zeros(n), poses, poses[:, :3, 3], poses[:-1, :3, 2])
            return float(rows.values(state).min())

        grids = [np.linspace(lower[j], upper[j], ACROSS_GRID) for j in joints]
        best = min((clearance(np.array([x, y])), (x, y)) for x in grids[0] for y in grids[1])
        refined = minimize(
            clearance, np.array(best[1]), method="L-BFGS-B",
            bounds=list(zip(lower[joints], upper[joints])),
        )  # fmt: skip
        found[(a, a + 2)] = min(best[0], float(refined.fun))
    _ACROSS_CACHE[key] = found
    return found


_ACROSS_CACHE: dict[tuple, dict[tuple[int, int], float]] = {}


def _capsules_in_joint_frames(arm: ArmKinematics, inspector: SceneGraphInspector):
    """The base's and links' capsules, their links, their ends in their joint frames, radii."""
    plant = arm.plant
    capsules: list[LinkCapsule] = [
        *fit_base_capsules(arm, inspector, exact_shapes=True),
        *fit_link_capsules(arm, inspector, exact_shapes=True),
    ]
    context = plant.CreateDefaultContext()
    home = arm.home_positions()
    positions = plant.GetPositions(context, arm.model_instance)
    positions[arm.position_indices] = home
    plant.SetPositions(context, arm.model_instance, positions)
    poses = arm.forward.poses(home)
    ends = np.empty((len(capsules), 2, 3))
    for k, capsule in enumerate(capsules):
        X_WB = plant.EvalBodyPoseInWorld(context, plant.get_body(capsule.body_index)).GetAsMatrix4()
        X_FW = np.eye(4) if capsule.link == BASE_LINK else np.linalg.inv(poses[capsule.link])
        local = X_FW @ X_WB
        ends[k] = (local[:3, :3] @ np.stack([capsule.p0, capsule.p1]).T).T + local[:3, 3]
    links = np.array([capsule.link for capsule in capsules], dtype=int)
    radii = np.array([capsule.radius for capsule in capsules])
    return capsules, links, ends, radii

"""The shipped arm's self-collision pairs: capsule shapes, scaled rows, the pairs skipped."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Capsule
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from oac_drake.core.extra_rows import ChainState
from oac_drake.core.self_collision_rows import SelfCollisionRows
from oac_drake.model.arm import add_arm, arm_kinematics
from oac_drake.model.capsules import fit_link_capsules
from oac_drake.model.self_pairs import (
    NEVER_WITHIN_TOLERANCE,
    _capsules_in_joint_frames,
    closest_across_one_link,
    default_skipped_pairs,
    link_bodies,
    self_collision_rows,
    self_pair_row_scales,
)
from oac_drake.systems.arm_gains import SHIPPED_TASK_MASS, sample_arm


@pytest.fixture(scope="module")
def scene():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant, finalize=False)
    plant.Finalize()
    return builder.Build(), plant, scene_graph, arm_kinematics(plant, instance)


def _state(arm, q):
    poses = arm.forward.poses(q)
    return ChainState(q, np.zeros_like(q), poses, poses[:, :3, 3], poses[:-1, :3, 2])


def test_capsule_shapes_are_their_own_capsules(scene):
    """The rows' g at margin 0 is SceneGraph's distance of the arm's capsule shapes."""
    diagram, plant, scene_graph, arm = scene
    inspector = scene_graph.model_inspector()
    rows = self_collision_rows(arm, inspector, margin=0.0)
    geometry = {
        link: [gid for body in bodies for gid in plant.GetCollisionGeometriesForBody(body)]
        for link, bodies in link_bodies(arm).items()
    }
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    rng = np.random.default_rng(3)
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    compared = 0
    for _ in range(4):
        q = rng.uniform(lower, upper)
        plant.SetPositions(plant_context, arm.model_instance, q)
        query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
        g = rows.values(_state(arm, q)).min(axis=0)
        for p, (a, b) in enumerate(rows.pairs):
            (ga,), (gb,) = geometry[rows._links[a]], geometry[rows._links[b]]
            if not all(isinstance(inspector.GetShape(x), Capsule) for x in (ga, gb)):
                continue  # the base is a cylinder: its capsule encloses it
            if g[p] > 1e-3:  # apart (SceneGraph's penetration depths take long)
                distance = query.ComputeSignedDistancePairClosestPoints(ga, gb).distance
                assert g[p] == pytest.approx(distance, abs=1e-5)  # FCL to ~1 um
                compared += 1
    assert compared > 20
    # The enclosure (the default) reaches a radius past each end of a capsule shape.
    enclosed = fit_link_capsules(arm, inspector)
    exact = fit_link_capsules(arm, inspector, exact_shapes=True)
    for wide, own in zip(enclosed, exact):
        stretch = np.linalg.norm(wide.p1 - wide.p0) - np.linalg.norm(own.p1 - own.p0)
        assert stretch == pytest.approx(2 * own.radius, abs=1e-3)


def test_pair_scales_keep_every_pair_at_most_as_light_as_the_task_mass(scene):
    """scale_p^2 / m_p(q, ends) <= 1 / m everywhere sampled, with equality where scale_p < 1.

    m_p from Jacobians by finite differences of the capsules' segment ends.
    """
    _, _, scene_graph, arm = scene
    rows = self_collision_rows(arm, scene_graph.model_inspector())
    samples = sample_arm(arm)
    scale = self_pair_row_scales(
        rows, arm, [s.q for s in samples], [s.mass for s in samples], SHIPPED_TASK_MASS
    )
    assert scale.shape == (rows.num_pairs,) and ((scale > 0) & (scale <= 1)).all()
    hand_base = [p for p, (a, b) in enumerate(rows.pairs) if rows._links[a] == -1
                 and rows._links[b] == arm.num_joints - 1]  # fmt: skip
    assert scale[hand_base] < 0.8  # the hand is lighter than the task mass
    lightest = np.full(rows.num_pairs, np.inf)
    h = 1e-6
    for sample in samples:
        ends = rows.segments(arm.forward.poses(sample.q))
        jacobian = np.empty((*ends.shape, arm.num_joints))
        for j in range(arm.num_joints):
            step = np.zeros(arm.num_joints)
            step[j] = h
            plus = rows.segments(arm.forward.poses(sample.q + step))
            minus = rows.segments(arm.forward.poses(sample.q - step))
            jacobian[..., j] = (plus - minus) / (2 * h)
        inverse = np.linalg.inv(sample.mass)
        for end_a in (0, 1):
            for end_b in (0, 1):
                relative = jacobian[rows.pairs[:, 1], end_b] - jacobian[rows.pairs[:, 0], end_a]
                mobility = np.linalg.eigvalsh(relative @ inverse @ relative.transpose(0, 2, 1))
                lightest = np.minimum(lightest, 1.0 / mobility[:, -1])
    assert (scale**2 / lightest <= 1.0 / SHIPPED_TASK_MASS * (1 + 1e-6)).all()
    softened = scale < 1.0
    assert softened.any()
    np.testing.assert_allclose(scale[softened] ** 2 / lightest[softened],
                               1.0 / SHIPPED_TASK_MASS, rtol=1e-5)  # fmt: skip


def test_the_least_clearance_across_one_link_bounds_random_configurations(scene):
    # Brute force over random values of the two joints between the links: no
    # sample comes nearer than the search found (to its tolerance).
    _, _, scene_graph, arm = scene
    inspector = scene_graph.model_inspector()
    _, links, ends, radii = _capsules_in_joint_frames(arm, inspector)
    found = closest_across_one_link(arm, links, ends, radii)
    assert set(found) == {(a, a + 2) for a in range(-1, arm.num_joints - 2)}
    lower, upper = arm.lower_position_limits(), arm.upper_position_limits()
    home, n = arm.home_positions(), arm.num_joints
    rng = np.random.default_rng(5)
    for (a, b), nearest in found.items():
        pairs = [(i, j) for i in np.flatnonzero(links == a) for j in np.flatnonzero(links == b)]
        rows = SelfCollisionRows(n, links, ends, radii, pairs, 0.0)
        joints = [a + 1, a + 2]
        sampled = np.inf
        for _ in range(3000):
            q = home.copy()
            q[joints] = rng.uniform(lower[joints], upper[joints])
            sampled = min(sampled, float(rows.values(_state(arm, q)).min()))
        assert nearest <= sampled + 1e-9
        assert nearest >= sampled - NEVER_WITHIN_TOLERANCE, (a, b)


def test_only_pairs_that_never_come_within_reach_are_skipped(scene):
    _, _, scene_graph, arm = scene
    inspector = scene_graph.model_inspector()
    _, links, ends, radii = _capsules_in_joint_frames(arm, inspector)
    found = closest_across_one_link(arm, links, ends, radii)
    before = set(default_skipped_pairs(arm, inspector, 0.04))
    margin = 0.02
    skipped = set(default_skipped_pairs(arm, inspector, 0.04, never_within=margin))
    added = skipped - before
    assert added, "the shipped arm has pairs across one link that never near"
    for pair in added:
        assert found[pair] >= margin + NEVER_WITHIN_TOLERANCE
    for pair, nearest in found.items():
        if pair not in before and nearest < margin + NEVER_WITHIN_TOLERANCE:
            assert pair not in skipped
    # A reach no pair keeps skips every pair across one link; none skips none.
    far = set(default_skipped_pairs(arm, inspector, 0.04, never_within=-1.0))
    assert set(found) <= far
    assert set(default_skipped_pairs(arm, inspector, 0.04, never_within=10.0)) == before

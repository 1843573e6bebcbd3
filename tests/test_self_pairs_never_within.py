"""Pairs across one link that never come within the margin are skipped, and only those."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from oac_drake.core.extra_rows import ChainState
from oac_drake.core.self_collision_rows import SelfCollisionRows
from oac_drake.model.arm import add_arm
from oac_drake.model.self_pairs import (
    NEVER_WITHIN_TOLERANCE,
    _capsules_in_joint_frames,
    closest_across_one_link,
    default_skipped_pairs,
)


@pytest.fixture(scope="module")
def shipped():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    _, arm = add_arm(plant)
    assert isinstance(scene_graph, SceneGraph)
    return arm, scene_graph.model_inspector()


def test_the_least_clearance_across_one_link_bounds_random_configurations(shipped):
    # Brute force over random values of the two joints between the links: no
    # sample comes nearer than the search found (to its tolerance).
    arm, inspector = shipped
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
            poses = arm.forward.poses(q)
            state = ChainState(q, np.zeros(n), poses, poses[:, :3, 3], poses[:-1, :3, 2])
            sampled = min(sampled, float(rows.values(state).min()))
        assert nearest <= sampled + 1e-9
        assert nearest >= sampled - NEVER_WITHIN_TOLERANCE, (a, b)


def test_only_pairs_that_never_come_within_reach_are_skipped(shipped):
    arm, inspector = shipped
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

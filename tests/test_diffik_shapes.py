"""The "diffik" controller's collision model of shapes: influence regions, gradients, a run."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.diagrams.diffik_collision import influence_shapes, make_collision_model
from oac_drake.scenarios.scenario import ObstacleConfig, load_scenario
from oac_drake.simulation import run_scenario
from oac_drake.systems.diffik_config import DiffIkConfig

MARGIN = DiffIkConfig().influence_margin


def _ball_union_distance(points, obstacle: ObstacleConfig, inflation: float) -> np.ndarray:
    # Distance from each point (relative to the obstacle's centre) to the
    # union of its cover's SOI spheres grown by ``inflation``, for points outside it.
    cover = obstacle.cover()
    centers = cover.centers @ obstacle.rotation.T
    radii = obstacle.soi_of(cover) + inflation
    gaps = np.linalg.norm(points[:, None, :] - centers[None, :, :], axis=2) - radii[None, :]
    return gaps.min(axis=1)


def _region_distance(model, scenario, points) -> np.ndarray:
    # The checker's own geometry: signed distance from world points to obstacle j's shapes.
    q = model.nominal_positions(scenario)
    for j, obstacle in enumerate(scenario.obstacles):
        q[model.obstacle_position_indices[j]] = obstacle.center
    context = model.checker.MakeStandaloneModelContext()
    model.checker.UpdateContextPositions(context, q)
    query = context.GetQueryObject()
    inspector = query.inspector()
    plant = model.plant
    out = np.full((len(scenario.obstacles), points.shape[1]), np.inf)
    for j, body in enumerate(model.obstacle_bodies):
        mine = set(plant.GetCollisionGeometriesForBody(body))
        for k, p in enumerate(points[j]):
            for result in query.ComputeSignedDistanceToPoint(p, 1.0):
                if result.id_G in mine:
                    out[j, k] = min(out[j, k], result.distance)
        shapes = influence_shapes(scenario.obstacles[j], model.distances.inflation)
        assert len(mine) == len(shapes)
        assert all(
            inspector.GetFrameId(g) == plant.GetBodyFrameIdOrThrow(body.index()) for g in mine
        )
    return out


@pytest.mark.parametrize("arm", [None, "ur5"])
@pytest.mark.parametrize(
    "obstacle",
    [
        ObstacleConfig(center=[0.3, 0.25, 0.75], kind="box", size=[0.2, 0.2, 0.04], soi_margin=0.1),
        ObstacleConfig(
            center=[0.5, 0.0, 0.4],
            kind="box",
            size=[0.1, 0.2, 0.3],
            rpy=[0.3, -0.2, 0.5],
            soi_margin=0.05,
        ),
        ObstacleConfig(
            center=[0.5, 0.1, 0.4],
            kind="capsule",
            size=[0.03, 0.2],
            rpy=[0.5, 0.2, 0.0],
            soi_margin=0.06,
        ),
        ObstacleConfig(center=[0.5, 0.1, 0.4], kind="cylinder", size=[0.04, 0.1], soi_margin=0.06),
        ObstacleConfig(center=[0.4, 0.0, 0.6], radius=0.05, soi_radius=0.17),
    ],
    ids=["table", "rotated_box", "capsule", "cylinder", "sphere"],
)
def test_influence_region_is_the_union_of_the_cover_sois(obstacle, arm):
    """The checker's shapes hold every grown cover SOI, and exceed the union by < 2 mm.

    The shipped arm's thinnest capsule (5 cm) is the margin: no inflation;
    ur5's links are meshes: the regions are the SOIs grown by the margin.
    """
    name = "elbow_sphere" if arm is None else f"{arm}_elbow"
    scenario = load_scenario(name).replace(obstacles=[obstacle])
    model = make_collision_model(scenario)
    inflation = model.distances.inflation
    assert inflation == pytest.approx(0.0 if arm is None else MARGIN, abs=1e-15)
    rng = np.random.default_rng(7)
    directions = rng.normal(size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    # Points around the obstacle from just outside its region to 15 cm beyond.
    reach = obstacle.physical_radius + obstacle.soi_of(obstacle.cover()).max() + inflation
    offsets = directions * rng.uniform(0.3 * reach, reach + 0.15, size=(300, 1))
    balls = _ball_union_distance(offsets, obstacle, inflation)
    outside = balls > 1e-3
    offsets, balls = offsets[outside], balls[outside]
    region = _region_distance(model, scenario, (offsets + obstacle.center)[None])[0]
    # Conservative: the region is never nearer than the union of balls is ...
    assert np.all(region <= balls + 1e-9)
    # ... and exceeds it only by the scallops between equal cover spheres.
    assert np.max(balls - region) < 2e-3


def _clearance_and_fd(model, q, influence=0.0, h=1e-4):
    # None if a row enters or leaves the influence distance within +-h.
    checker = model.checker
    arm = model.arm_position_indices
    clearance = checker.CalcRobotClearance(q, influence)
    jacobian = clearance.jacobians()[:, arm]
    numeric = np.zeros_like(jacobian)
    for c, k in enumerate(arm):
        plus, minus = q.copy(), q.copy()
        plus[k] += h
        minus[k] -= h
        above = checker.CalcRobotClearance(plus, influence).distances()
        below = checker.CalcRobotClearance(minus, influence).distances()
        if not above.size == below.size == clearance.size():
            return None
        numeric[:, c] = (above - below) / (2 * h)
    return clearance.distances(), jacobian, numeric


def test_table_and_bin_clearance_jacobians_match_finite_differences():
    """Rows of capsule against box, cylinder and sphere pieces: gradient right in sign and size.

    Measured (Drake 1.51.1): at most 3.6e-3 off with |J| ~0.3-0.6, about 1 %
    (the penetration normals of capsule against box and cylinder come from EPA).
    """
    scenario = load_scenario("table_and_bin")
    model = make_collision_model(scenario)
    q0 = model.nominal_positions(scenario)
    for j, obstacle in enumerate(scenario.obstacles):
        q0[model.obstacle_position_indices[j]] = obstacle.center
    rng = np.random.default_rng(0)
    rows = 0
    for _ in range(8):
        q = q0.copy()
        q[model.arm_position_indices] += rng.normal(0.0, 0.3, 7)
        checked = _clearance_and_fd(model, q)
        if checked is None:
            continue
        phi, jacobian, numeric = checked
        assert np.all(phi <= 1e-12)  # only pairs within the influence band
        np.testing.assert_allclose(jacobian, numeric, atol=5e-3)
        cosine = np.sum(jacobian * numeric, axis=1) / (
            np.linalg.norm(jacobian, axis=1) * np.linalg.norm(numeric, axis=1)
        )
        assert np.all(cosine > 0.999)
        rows += phi.size
    assert rows > 30


def test_drake_signs_a_padded_gradient_by_the_padded_distance():
    """Why no padding is positive: apart but within a positive padding, the gradient is reversed.

    SceneGraphCollisionChecker::DoCalcContextRobotClearance signs the witness
    direction with the padded distance. If this starts to fail, Drake signs it
    by the geometric distance and positive paddings are safe again.
    """
    scenario = load_scenario("elbow_sphere")
    model = make_collision_model(scenario)
    q = model.nominal_positions(scenario)
    link = model.arm.bodies[6]
    context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(context, q)
    tip = model.plant.EvalBodyPoseInWorld(context, link).translation()
    obstacle = model.obstacle_bodies[0]
    for body in model.arm.bodies:
        model.checker.SetPaddingBetween(body, obstacle, 0.2)
    # The influence sphere (0.17 m in radius) on the side of link 7, nearer
    # and nearer until a link is within the padding but not touching it.
    for gap in np.arange(0.6, 0.2, -0.02):
        q[model.obstacle_position_indices[0]] = tip + [0.0, gap, 0.0]
        phi, jacobian, numeric = _clearance_and_fd(model, q, influence=1.0)
        # Apart (geometric distance phi + 0.2 > 0), on a link the joints move.
        apart = (phi < 0.0) & (phi > -0.2) & (np.linalg.norm(numeric, axis=1) > 1e-6)
        if np.any(apart):
            break
    assert np.any(apart)
    jacobian, numeric = jacobian[apart], numeric[apart]
    cosine = np.sum(jacobian * numeric, axis=1) / (
        np.linalg.norm(jacobian, axis=1) * np.linalg.norm(numeric, axis=1)
    )
    np.testing.assert_allclose(cosine, -1.0, atol=1e-6)


@pytest.mark.slow
def test_table_and_bin_run_holds_the_shapes():
    """3 s of table_and_bin: the arm passes the table's edge and reaches over the bin.

    Measured (Drake 1.51.1, full 4 s run): status ok, no collision, SOI
    penetration 0.00 mm, min clearance 33.7 mm, ee RMS 0.12 mm.
    """
    result = run_scenario(load_scenario("table_and_bin"), "diffik", duration=3.0)
    m = result.metrics
    assert m["status"] == "ok"
    assert m["collisions"] == 0
    assert m["max_soi_penetration_m"] < 0.002
    assert m["min_clearance_m"] > 0.02
    assert m["ee_rms_error_m"] < 0.002


def test_an_arm_of_capsule_links_keeps_its_capsules_out_of_the_soi(tmp_path):
    """The metric's g is taken on the fitted capsules; diffik held the centre lines: 48 mm in."""
    from oac_drake.scenarios.scenario import Scenario
    from tests.serial_arm import serial_arm_urdf

    path = tmp_path / "ur_like6.urdf"
    path.write_text(serial_arm_urdf(6, axes=("0 0 1", "0 1 0", "0 1 0", "0 1 0", "0 0 1", "0 1 0")))
    scenario = Scenario(
        name="ur_like6",
        arm_model=str(path),
        tip_frame="ee",
        initial_positions=[0.0, -0.4, 1.0, 0.6, 0.3, 0.2],
        waypoints=[[0.554, 0.211, 0.769]],
        durations=[1.5],
        start_delay=0.3,
        duration=2.0,
        obstacles=[ObstacleConfig(center=(0.14, 0.15, 0.7), radius=0.04, soi_radius=0.1)],
    )
    metrics = run_scenario(scenario, "diffik").metrics
    assert metrics["status"] == "ok" and metrics["ee_rms_error_m"] < 1e-3
    assert metrics["max_soi_penetration_m"] < 0.015  # the capsules' radii are 40-60 mm

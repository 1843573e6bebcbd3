"""Registry arms: loading by name, mesh conversion, link capsules, a closed-loop move."""

from __future__ import annotations

import importlib.metadata
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from oac_drake.errors import InvalidModelError
from oac_drake.model import ROBOTS, add_arm, fit_link_capsules, nominal_arm
from oac_drake.model import robots as robots_module
from oac_drake.model.capsules import fit_capsule

try:
    importlib.metadata.distribution("example-robot-data")
    HAVE_ROBOT_DATA = True
except importlib.metadata.PackageNotFoundError:
    HAVE_ROBOT_DATA = False

needs_robot_data = pytest.mark.skipif(
    not HAVE_ROBOT_DATA,
    reason="example-robot-data is not installed (pip install 'oac-drake[robots]')",
)

EXPECTED = {
    "panda": (7, "panda_hand_tcp"),
    "xarm7": (7, "link_eef"),
    "ur5": (6, "tool0"),
    "z1": (6, "link06"),
}
#: Capsule volume over the volume of the convex hull it encloses, at most.
#: Measured: 1.6 to 3.1 per body on the registry arms (a convex hull of a
#: round link fills about 0.4 to 0.6 of its capsule); 1.3 to 1.5 on the shipped arm.
CAPSULE_SLACK = 3.5


@pytest.fixture(autouse=True, scope="module")
def private_cache(tmp_path_factory):
    """Keeps this module's conversions out of the user's cache."""
    previous = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if previous is None:
        os.environ.pop("XDG_CACHE_HOME")
    else:
        os.environ["XDG_CACHE_HOME"] = previous


def _arm_with_geometry(model):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    _, arm = add_arm(plant, model)
    return arm, scene_graph


def test_registry_has_two_seven_and_one_six_joint_arm():
    counts = [spec.num_joints for spec in ROBOTS.values()]
    assert len(ROBOTS) >= 4 and counts.count(7) >= 2 and counts.count(6) >= 1


@needs_robot_data
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_registry_arm_loads(name):
    joints, tip_body = EXPECTED[name]
    arm, _ = _arm_with_geometry(name)
    spec = ROBOTS[name]
    assert arm.num_joints == joints == spec.num_joints
    assert arm.tip_frame.name() == "ee"
    assert arm.tip_frame.body().name() == tip_body
    q0 = np.array(spec.q0)
    assert np.all(q0 > arm.lower_position_limits()) and np.all(q0 < arm.upper_position_limits())
    assert np.all(np.isfinite(arm.effort_limits()))  # every chain joint has an actuator
    assert len(arm.actuation_indices()) == joints


@needs_robot_data
def test_registry_frame_by_its_own_name():
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, "ur5", tip_frame="tool0")
    assert arm.tip_frame.name() == "tool0"


@needs_robot_data
def test_conversion_writes_obj_once(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    add_arm(AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.001)[0], "xarm7")
    meshes = sorted((tmp_path / "oac-drake" / "meshes").glob("*.obj"))
    assert len(meshes) == 16  # 8 visual, 8 collision hulls
    stamps = [m.stat().st_mtime_ns for m in meshes]

    import trimesh

    def refuse(*args, **kwargs):
        raise AssertionError("converted again")

    monkeypatch.setattr(trimesh, "load", refuse)
    add_arm(AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.001)[0], "xarm7")
    assert [m.stat().st_mtime_ns for m in meshes] == stamps


def _box_urdf(folder: Path, size: float) -> Path:
    import trimesh

    folder.mkdir(exist_ok=True)
    trimesh.creation.box([size, size, 0.3]).export(folder / "link.stl")
    links = "".join(
        f"""<link name="l{i}"><inertial><mass value="1"/>
        <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
        <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="link.stl"/></geometry>
        </collision></link>"""
        for i in range(3)
    )
    joints = "".join(
        f"""<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>
        <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10"
        velocity="1"/></joint>"""
        for i in range(1, 3)
    )
    path = folder / "arm.urdf"
    path.write_text(
        f'<robot name="box_arm">{links}{joints}<link name="ee"/>'
        '<joint name="ee_fix" type="fixed"><parent link="l2"/><child link="ee"/>'
        '<origin xyz="0 0 0.3"/></joint></robot>'
    )
    return path


def test_user_urdf_with_stl_meshes(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    urdf = _box_urdf(tmp_path / "model", 0.1)
    original = urdf.read_text()
    _, arm = add_arm(AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.001)[0], urdf)
    assert arm.num_joints == 2
    assert urdf.read_text() == original
    assert len(list((tmp_path / "cache" / "oac-drake" / "meshes").glob("link-*.obj"))) == 1
    _box_urdf(tmp_path / "model", 0.2)  # the mesh changes: converted again
    add_arm(AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.001)[0], urdf)
    assert len(list((tmp_path / "cache" / "oac-drake" / "meshes").glob("link-*.obj"))) == 2


def test_tip_offset_adds_a_frame():
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, tip_frame="tool", tip_in_body=("link7", (0.0, 0.0, 0.2)))
    reference = nominal_arm(None, "ee", 0.001)
    assert arm.tip_frame.name() == "tool"
    assert arm.tip_frame.body().name() == "link7"
    assert arm.tip_in_body[2] > reference.tip_in_body[2]


def test_missing_robot_data_names_the_extra(monkeypatch):
    def absent(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(robots_module.importlib.metadata, "distribution", absent)
    with pytest.raises(InvalidModelError, match=r"oac-drake\[robots\]"):
        add_arm(MultibodyPlant(0.001), "panda")


def test_scenario_keeps_a_registry_name(tmp_path):
    from oac_drake.scenarios.scenario import load_scenario

    path = tmp_path / "s.yaml"
    path.write_text(
        "name: s\narm_model: panda\ninitial_positions: [0, 0, 0, -1, 0, 1, 0]\n"
        "waypoints: []\ndurations: []\nduration: 1.0\n"
    )
    assert load_scenario(path).arm_model == "panda"


def _collision_vertices(name: str, arm) -> dict[int, list[np.ndarray]]:
    """Every collision vertex of the original model, in chain-body frames, by link."""
    import trimesh

    root = robots_module.robot_data_root()
    urdf = ET.parse(ROBOTS[name].urdf_path()).getroot()
    plant = arm.plant
    context = plant.CreateDefaultContext()
    by_link: dict[int, list[np.ndarray]] = {}
    for link_element in urdf.findall("link"):
        body_name = link_element.get("name")
        if not plant.HasBodyNamed(body_name, arm.model_instance):
            continue
        body = plant.GetBodyByName(body_name, arm.model_instance)
        welded = {b.index() for b in plant.GetBodiesWeldedTo(body)} | {body.index()}
        links = [i for i, b in enumerate(arm.bodies) if b.index() in welded]
        if not links:
            continue
        chain_body = arm.bodies[links[0]]
        X_CB = plant.CalcRelativeTransform(context, chain_body.body_frame(), body.body_frame())
        for collision in link_element.findall("collision"):
            origin = collision.find("origin")
            xyz = [
                float(v)
                for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
            ]
            rpy = [
                float(v)
                for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()
            ]
            X_BG = RigidTransform(RollPitchYaw(rpy), xyz)
            geometry = collision.find("geometry")[0]
            if geometry.tag == "mesh":
                path = root / geometry.get("filename").removeprefix("package://example-robot-data/")
                scale = [float(v) for v in geometry.get("scale", "1 1 1").split()]
                points = trimesh.load(str(path), force="mesh").vertices * scale
            elif geometry.tag == "cylinder":
                radius, length = float(geometry.get("radius")), float(geometry.get("length"))
                angles = np.linspace(0, 2 * np.pi, 720, endpoint=False)
                rim = np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1)
                points = np.vstack([np.c_[rim, np.full(720, z)] for z in (-length / 2, length / 2)])
            elif geometry.tag == "box":
                size = np.array([float(v) for v in geometry.get("size").split()])
                points = 0.5 * size * np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T
            else:
                raise AssertionError(f"untested collision shape {geometry.tag}")
            by_link.setdefault(links[0], []).append(X_CB.multiply(X_BG.multiply(points.T)).T)
    return by_link


@needs_robot_data
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_capsules_contain_every_collision_vertex(name):
    arm, scene_graph = _arm_with_geometry(name)
    capsules = fit_link_capsules(arm, scene_graph.model_inspector())
    vertices = _collision_vertices(name, arm)
    assert vertices
    for link, clouds in vertices.items():
        mine = [c for c in capsules if c.link == link]
        points = np.vstack(clouds)
        inside = np.min([c.distance(points) - c.radius for c in mine], axis=0)
        assert inside.max() <= 1e-9, f"{name} link {link}: a vertex {inside.max():.2e} m outside"


@needs_robot_data
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_capsules_are_not_much_larger(name):
    from scipy.spatial import ConvexHull

    arm, scene_graph = _arm_with_geometry(name)
    for capsule, cloud in zip(*_capsules_and_clouds(arm, scene_graph)):
        hull = ConvexHull(cloud).volume
        assert capsule.volume() <= CAPSULE_SLACK * hull, (
            f"{name} link {capsule.link}: capsule {capsule.volume():.2e} m^3, hull {hull:.2e} m^3"
        )


def _capsules_and_clouds(arm, scene_graph):
    """The capsules and the points each was fitted to, from the same shapes."""
    from oac_drake.model.capsules import _shape_points

    inspector = scene_graph.model_inspector()
    plant, context = arm.plant, arm.plant.CreateDefaultContext()
    capsules = fit_link_capsules(arm, inspector)
    chain = {b.index() for b in arm.bodies}
    clouds = []
    for chain_body in arm.bodies:
        bodies = [chain_body] + [
            b
            for b in plant.GetBodiesWeldedTo(chain_body)
            if b.index() not in chain and b.index() != plant.world_body().index()
        ]
        for body in bodies:
            X_CB = plant.CalcRelativeTransform(context, chain_body.body_frame(), body.body_frame())
            points = [
                X_CB.multiply(inspector.GetPoseInFrame(g).multiply(_shape_points(inspector, g)))
                for g in plant.GetCollisionGeometriesForBody(body)
            ]
            if points:
                clouds.append(np.hstack(points).T)
    assert len(clouds) == len(capsules)
    return capsules, clouds


def test_fit_capsule_of_a_segment_of_points():
    points = np.array([[0.0, 0.0, z] for z in np.linspace(0.0, 1.0, 11)])
    points = np.vstack([points + [0.1, 0, 0], points - [0.1, 0, 0]])
    p0, p1, radius = fit_capsule(points)
    assert radius == pytest.approx(0.1, rel=1e-6)
    assert sorted([p0[2], p1[2]]) == pytest.approx([0.0, 1.0], abs=1e-6)


@needs_robot_data
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_qp_tracks_a_free_move(name):
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    folder = Path(__file__).resolve().parents[1] / "oac_drake" / "scenarios" / "arms"
    result = run_scenario(load_scenario(folder / f"{name}_free.yaml"), "qp")
    assert result.metrics["status"] == "ok"
    assert result.metrics["ee_rms_error_m"] <= 1e-3

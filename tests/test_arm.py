"""add_arm / arm_kinematics with the shipped arm and small hand-written models."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant

from oac_drake.core.evaluation import evaluate_constraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.errors import InvalidFrameError, InvalidModelError
from oac_drake.model.arm import add_arm, arm_kinematics, default_arm_path

ZERO_CHAIN = np.array(
    [
        [0, 0, 0.1575],
        [0, 0, 0.36],
        [0, 0, 0.5645],
        [0, 0, 0.78],
        [0, 0, 0.9645],
        [0, 0, 1.18],
        [0, 0, 1.261],
        [0, 0, 1.306],
    ]
)
ZERO_AXES = np.array(
    [[0, 0, 1], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]], float
)

INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
)


def _link(name):
    return f'<link name="{name}">{INERTIAL}</link>'


def _revolute(
    name, parent, child, xyz, axis,
    limit='lower="-3" upper="3" effort="10" velocity="1"', kind="revolute",
):  # fmt: skip
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
        f'<child link="{child}"/><origin xyz="{xyz}"/><axis xyz="{axis}"/>'
        f"<limit {limit}/></joint>"
    )


def _fixed(name, parent, child, xyz):
    return (
        f'<joint name="{name}" type="fixed"><parent link="{parent}"/>'
        f'<child link="{child}"/><origin xyz="{xyz}"/></joint>'
    )


def _write(tmp_path, name, *parts):
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?><robot name="{path.stem}">{"".join(parts)}</robot>')
    return path


def _coincident_model(tmp_path):
    """Chain base -j1(z)-> l1 -j2(y, same origin)-> l2 -j3(y)-> l3 -fixed-> ee."""
    return _write(
        tmp_path,
        "coincident.urdf",
        _link("base"),
        _link("l1"),
        _link("l2"),
        _link("l3"),
        _link("ee"),
        _revolute("j1", "base", "l1", "0 0 0.1", "0 0 1"),
        _revolute("j2", "l1", "l2", "0 0 0", "0 1 0"),
        _revolute("j3", "l2", "l3", "0 0 0.3", "0 1 0"),
        _fixed("tip", "l3", "ee", "0 0 0.2"),
    )


def test_shipped_arm_chain_at_zero(shipped_arm, arm_context):
    plant, instance, arm = shipped_arm
    assert arm.num_joints == 7
    assert arm.model_instance == instance
    assert [j.name() for j in arm.joints] == [f"joint{i}" for i in range(1, 8)]
    X, axes = arm.chain_points(arm_context)
    np.testing.assert_allclose(X, ZERO_CHAIN, rtol=0, atol=1e-12)
    np.testing.assert_allclose(axes, ZERO_AXES, rtol=0, atol=1e-12)
    assert not arm.prismatic.any()
    np.testing.assert_array_equal(arm.position_indices, np.arange(7))
    np.testing.assert_array_equal(arm.velocity_indices, np.arange(7))
    assert arm.tip_frame.name() == "ee"


def test_limits_in_chain_order(shipped_arm):
    _, _, arm = shipped_arm
    np.testing.assert_allclose(
        arm.upper_position_limits(), [2.96, 2.09, 2.96, 2.09, 2.96, 2.09, 3.05]
    )
    np.testing.assert_allclose(arm.lower_position_limits(), -arm.upper_position_limits())
    np.testing.assert_allclose(arm.velocity_limits(), [1.48, 1.48, 1.75, 1.31, 2.27, 2.36, 2.36])
    np.testing.assert_allclose(arm.effort_limits(), [320, 320, 176, 176, 110, 40, 40])


def test_chain_points_match_drake_joint_frames(shipped_arm, arm_context):
    plant, instance, arm = shipped_arm
    rng = np.random.default_rng(8)
    for _ in range(10):
        q = rng.uniform(-2.0, 2.0, 7)
        plant.SetPositions(arm_context, instance, q)
        X, axes = arm.chain_points(arm_context)
        for i, joint in enumerate(arm.joints):
            X_WJ = joint.frame_on_child().CalcPoseInWorld(arm_context)
            np.testing.assert_allclose(X[i], X_WJ.translation(), atol=1e-12)
            np.testing.assert_allclose(
                axes[i], X_WJ.rotation().matrix() @ joint.revolute_axis(), atol=1e-12
            )
            # the joint origin is also fixed on the parent link (no gap)
            X_WP = joint.frame_on_parent().CalcPoseInWorld(arm_context)
            np.testing.assert_allclose(X[i], X_WP.translation(), atol=1e-12)
        tip = arm.tip_frame.CalcPoseInWorld(arm_context).translation()
        np.testing.assert_allclose(X[-1], tip, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-12)


def test_base_pose_and_two_copies():
    plant = MultibodyPlant(0.001)
    X_W2 = RigidTransform(RollPitchYaw(0.0, 0.0, np.pi / 2), [1.0, -0.5, 0.2])
    first, none = add_arm(plant, finalize=False)
    assert none is None
    second, none = add_arm(plant, model_name="arm2", X_WBase=X_W2, finalize=False)
    assert none is None
    plant.Finalize()
    arm1 = arm_kinematics(plant, first)
    arm2 = arm_kinematics(plant, second)
    assert plant.num_positions() == 14
    context = plant.CreateDefaultContext()
    q2 = np.linspace(-1.0, 1.0, 7)
    plant.SetPositions(context, second, q2)
    X1, _ = arm1.chain_points(context)
    np.testing.assert_allclose(X1, ZERO_CHAIN, atol=1e-12)
    X2, axes2 = arm2.chain_points(context)
    # arm 2 at q2 is arm 1 at q2 moved by X_W2
    plant.SetPositions(context, first, q2)
    X1, axes1 = arm1.chain_points(context)
    np.testing.assert_allclose(
        X2, (X_W2.rotation().matrix() @ X1.T).T + X_W2.translation(), atol=1e-12
    )
    np.testing.assert_allclose(axes2, (X_W2.rotation().matrix() @ axes1.T).T, atol=1e-12)
    np.testing.assert_array_equal(arm2.position_indices, np.arange(7))


def test_unknown_tip_frame_lists_existing_frames():
    with pytest.raises(InvalidFrameError) as info:
        add_arm(MultibodyPlant(0.001), tip_frame="gripper")
    message = str(info.value)
    assert "gripper" in message
    for name in ("ee", "base", "link1", "link7"):
        assert name in message
    assert isinstance(info.value, InvalidModelError)


def test_unknown_tip_frame_in_arm_kinematics(shipped_arm):
    plant, instance, _ = shipped_arm
    with pytest.raises(InvalidFrameError, match="link4"):
        arm_kinematics(plant, instance, tip_frame="no_such_frame")


def test_unknown_base_frame():
    with pytest.raises(InvalidFrameError, match="no_base"):
        add_arm(MultibodyPlant(0.001), base_frame="no_base")


def test_missing_file_names_the_path(tmp_path):
    path = tmp_path / "does_not_exist.urdf"
    with pytest.raises(InvalidModelError) as info:
        add_arm(MultibodyPlant(0.001), path)
    assert str(path) in str(info.value)


def test_unparsable_file(tmp_path):
    path = tmp_path / "garbage.urdf"
    path.write_text("this is not a robot")
    with pytest.raises(InvalidModelError, match="garbage.urdf"):
        add_arm(MultibodyPlant(0.001), path)


def test_finalized_plant_is_refused(shipped_arm):
    plant, _, _ = shipped_arm
    with pytest.raises(InvalidModelError):
        add_arm(plant)


def test_arm_kinematics_needs_a_finalized_plant():
    plant = MultibodyPlant(0.001)
    instance, _ = add_arm(plant, finalize=False)
    with pytest.raises(InvalidModelError):
        arm_kinematics(plant, instance)


@pytest.mark.parametrize("volumes", ["auto", "chain"])
def test_an_arm_described_after_finalize_gets_the_link_volumes_add_arm_was_asked_for(
    tmp_path, volumes
):
    """The README's own-diagram recipe gave a capsule arm radius-0 segments, silently.

    Obstacles inside its links then made no rows, with the controller's status OK.
    """
    from tests.serial_arm import write_serial_arm

    path = write_serial_arm(tmp_path, 6)
    _, whole = add_arm(MultibodyPlant(0.001), path, link_volumes=volumes)
    plant = MultibodyPlant(0.001)
    instance, _ = add_arm(plant, path, finalize=False, link_volumes=volumes)
    plant.Finalize()
    later = arm_kinematics(plant, instance)
    assert (later.link_segments is None) == (volumes == "chain")
    if volumes == "auto":
        np.testing.assert_array_equal(later.link_segments.radius, whole.link_segments.radius)
        np.testing.assert_array_equal(
            later.link_segments.start_in_body, whole.link_segments.start_in_body
        )
        assert later.link_segments.radius.min() > 0.03
    # Given a source of its own, the chain is described as it is, without volumes.
    assert arm_kinematics(plant, instance, source=str(path)).link_segments is None


def test_an_arm_described_later_at_a_tip_of_its_own_from_a_file_since_removed(tmp_path):
    """A tip frame the user adds, and a model file deleted before Finalize, are fine.

    The capsules are fitted when the arm is added, with add_arm's own tip.
    """
    from pydrake.multibody.tree import FixedOffsetFrame

    from tests.serial_arm import write_serial_arm

    path = write_serial_arm(tmp_path, 6)
    plant = MultibodyPlant(0.001)
    instance, _ = add_arm(plant, path, finalize=False)
    last = plant.GetBodyByName("link6", instance)
    plant.AddFrame(FixedOffsetFrame("tool", last.body_frame(), RigidTransform([0, 0, 0.3])))
    path.unlink()
    plant.Finalize()
    arm = arm_kinematics(plant, instance, "tool")
    assert arm.tip_frame.name() == "tool" and arm.link_segments.radius.min() > 0.03


def test_branching_model_is_not_a_serial_chain(tmp_path):
    path = _write(
        tmp_path,
        "branch.urdf",
        _link("base"),
        _link("a"),
        _link("b"),
        _link("ee"),
        _revolute("ja", "base", "a", "0 0 0.1", "0 0 1"),
        _revolute("jb", "base", "b", "0 0 0.2", "0 1 0"),
        _fixed("tip", "a", "ee", "0 0 0.3"),
    )
    with pytest.raises(InvalidModelError, match="serial chain") as error:
        add_arm(MultibodyPlant(0.001), path)
    # A user's own file: the way out, without a registry name to offer.
    assert "make those joints fixed in the model" in str(error.value)
    assert "registry" not in str(error.value)


def test_tip_not_on_last_link_is_refused(tmp_path):
    path = _write(
        tmp_path,
        "midtip.urdf",
        _link("base"),
        _link("l1"),
        _link("l2"),
        _link("ee"),
        _revolute("j1", "base", "l1", "0 0 0.1", "0 0 1"),
        _revolute("j2", "l1", "l2", "0 0 0.2", "0 1 0"),
        _fixed("tip", "l1", "ee", "0 0 0.1"),
    )
    with pytest.raises(InvalidModelError, match="ee") as error:
        add_arm(MultibodyPlant(0.001), path)
    assert "joints ['j2'] move past the tip" in str(error.value)


def test_unsupported_joint_type_is_refused(tmp_path):
    path = _write(
        tmp_path,
        "planar.urdf",
        _link("base"),
        _link("l1"),
        _link("ee"),
        '<joint name="jp" type="planar"><parent link="base"/><child link="l1"/>'
        '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/></joint>',
        _fixed("tip", "l1", "ee", "0 0 0.1"),
    )
    with pytest.raises(InvalidModelError, match="jp"):
        add_arm(MultibodyPlant(0.001), path)


def test_default_weld_uses_root_body_even_if_listed_later(tmp_path):
    path = _write(
        tmp_path,
        "reordered.urdf",
        _link("link1"),
        _link("base"),
        _link("link2"),
        _link("ee"),
        _revolute("j1", "base", "link1", "0 0 0.1", "0 0 1"),
        _revolute("j2", "link1", "link2", "0 0 0.2", "0 1 0"),
        _fixed("tip", "link2", "ee", "0 0 0.3"),
    )
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, path)
    X, _ = arm.chain_points(plant.CreateDefaultContext())
    np.testing.assert_allclose(X, [[0, 0, 0.1], [0, 0, 0.3], [0, 0, 0.6]], atol=1e-12)


def test_same_file_with_explicit_base_frame_loads(tmp_path):
    path = _write(
        tmp_path,
        "reordered.urdf",
        _link("link1"),
        _link("base"),
        _link("link2"),
        _link("ee"),
        _revolute("j1", "base", "link1", "0 0 0.1", "0 0 1"),
        _revolute("j2", "link1", "link2", "0 0 0.2", "0 1 0"),
        _fixed("tip", "link2", "ee", "0 0 0.3"),
    )
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, path, base_frame="base")
    X, _ = arm.chain_points(plant.CreateDefaultContext())
    np.testing.assert_allclose(X, [[0, 0, 0.1], [0, 0, 0.3], [0, 0, 0.6]], atol=1e-12)


def test_coincident_joint_origins_load_and_give_finite_constraints(tmp_path):
    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant, _coincident_model(tmp_path))
    assert arm.num_joints == 3
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(4)
    for q in [np.zeros(3), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)]:
        plant.SetPositions(context, arm.model_instance, q)
        X, axes = arm.chain_points(context)
        np.testing.assert_allclose(X[0], X[1], atol=1e-15)
        centers = np.array(
            [
                X[0] + [0.05, 0.0, 0.0],  # beside the zero-length link
                X[0],  # exactly on the coincident joint origins
                0.5 * (X[1] + X[2]),  # exactly on link 1
                X[2] + [0.0, 0.04, 0.02],
            ]
        )
        obstacles = ObstacleSet(centers, soi_radii=0.1)
        evaluation = evaluate_constraints(X, axes, rng.uniform(-1, 1, 3), obstacles, 3, "closest")
        for value in (*evaluation.critical, evaluation.g, *evaluation.active[:8]):
            assert np.all(np.isfinite(value))
        assert evaluation.g.shape == (3, 4)
        assert evaluation.active.count >= 3
        assert evaluation.active.jacobian.shape == (len(evaluation.active.g), 3)
        np.testing.assert_allclose(
            np.linalg.norm(evaluation.active.normals, axis=1), 1.0, atol=1e-12
        )
        # the zero-length link's pairs sit on the shared joint: never a row
        assert 0 not in evaluation.active.links.tolist()


def test_default_arm_path_exists():
    assert default_arm_path().is_file()
    assert default_arm_path().name == "oac_arm7.urdf"


def _assert_forward_matches_drake(plant, instance, arm, rng, trials=20):
    context = plant.CreateDefaultContext()
    for _ in range(trials):
        q_chain = rng.uniform(-2.5, 2.5, arm.num_joints)
        q = np.zeros(arm.num_joints)
        q[arm.position_indices] = q_chain
        plant.SetPositions(context, instance, q)
        X_drake, axes_drake = arm.chain_points(context)
        X, axes = arm.forward.chain_points(q_chain)
        np.testing.assert_allclose(X, X_drake, rtol=0, atol=1e-12)
        np.testing.assert_allclose(axes, axes_drake, rtol=0, atol=1e-12)


def test_numpy_forward_kinematics_matches_drake(shipped_arm):
    plant, instance, arm = shipped_arm
    _assert_forward_matches_drake(plant, instance, arm, np.random.default_rng(3))


def test_numpy_forward_kinematics_of_a_moved_copy():
    plant = MultibodyPlant(0.001)
    add_arm(plant, finalize=False)
    X_W2 = RigidTransform(RollPitchYaw(0.3, -0.2, 1.1), [1.0, -0.5, 0.2])
    second, _ = add_arm(plant, model_name="arm2", X_WBase=X_W2, finalize=False)
    plant.Finalize()
    arm2 = arm_kinematics(plant, second)
    _assert_forward_matches_drake(plant, second, arm2, np.random.default_rng(4))


def test_numpy_forward_kinematics_with_prismatic_and_tilted_joints(tmp_path):
    """Prismatic joints, tilted axes, rotated joint origins and fixed links between."""
    path = _write(
        tmp_path,
        "mixed.urdf",
        *(_link(name) for name in ("base", "l1", "l1b", "l2", "l3", "l4", "l5", "ee")),
        _revolute("j1", "base", "l1", "0 0 0.1", "0 0 1"),
        '<joint name="bend" type="fixed"><parent link="l1"/><child link="l1b"/>'
        '<origin xyz="0.05 0 0.2" rpy="0.3 0.5 -0.2"/></joint>',
        '<joint name="slide" type="prismatic"><parent link="l1b"/><child link="l2"/>'
        '<origin xyz="0 0.1 0.1" rpy="0 0.4 0"/><axis xyz="1 1 0"/>'
        '<limit lower="-3" upper="3" effort="10" velocity="1"/></joint>',
        _revolute("j3", "l2", "l3", "0.2 0 0", "0.6 0 0.8"),
        '<joint name="lift" type="prismatic"><parent link="l3"/><child link="l4"/>'
        '<origin xyz="0 0 0.15" rpy="1.0 0 0.3"/><axis xyz="0 0 1"/>'
        '<limit lower="-3" upper="3" effort="10" velocity="1"/></joint>',
        _revolute("j5", "l4", "l5", "0 0.1 0.1", "-1 0 0.1"),
        '<joint name="tip" type="fixed"><parent link="l5"/><child link="ee"/>'
        '<origin xyz="0.1 -0.05 0.2" rpy="0.2 0 0"/></joint>',
    )
    plant = MultibodyPlant(0.001)
    instance, arm = add_arm(plant, path)
    np.testing.assert_array_equal(arm.prismatic, [False, True, False, True, False])
    _assert_forward_matches_drake(plant, instance, arm, np.random.default_rng(5))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"axes": [[0.0, 0.0, 2.0]]}, "unit vectors"),
        ({"fixed": np.eye(3)[None]}, "fixed transforms"),
        ({"prismatic": [False, True]}, "prismatic"),
        ({"tip": [0.0, np.nan, 0.0]}, "tip position"),
        (
            {"axes": np.zeros((0, 3)), "fixed": np.zeros((0, 4, 4)), "prismatic": []},
            "1 to 1023 joints",
        ),
    ],
)
def test_numpy_forward_kinematics_refuses_bad_chains(change, message):
    from oac_drake.core.forward_kinematics import SerialChainKinematics
    from oac_drake.errors import InvalidInputError

    arguments = {
        "fixed": np.eye(4)[None],
        "axes": [[0.0, 0.0, 1.0]],
        "prismatic": [False],
        "tip": [0.0, 0.0, 0.1],
    }
    arguments.update(change)
    with pytest.raises(InvalidInputError, match=message):
        SerialChainKinematics(**arguments)


def test_state_selectors_pick_chain_order_from_the_instance_state(shipped_arm):
    import dataclasses

    _, _, arm = shipped_arm
    state = np.arange(14.0)
    q_take, v_take = arm.state_selectors()
    assert isinstance(q_take, slice) and isinstance(v_take, slice)  # views per step
    np.testing.assert_array_equal(state[q_take], state[arm.position_indices])
    np.testing.assert_array_equal(state[v_take], state[7 + arm.velocity_indices])
    order = np.array([2, 0, 1, 3, 4, 6, 5])
    shuffled = dataclasses.replace(arm, position_indices=order, velocity_indices=order[::-1])
    q_take, v_take = shuffled.state_selectors()
    np.testing.assert_array_equal(state[q_take], order)
    np.testing.assert_array_equal(state[v_take], 7 + order[::-1])


def test_package_meshes_of_a_ros_style_model_resolve(tmp_path):
    """A model in a ROS-style package folder may refer to package://NAME/ meshes.

    The folder has a package.xml above the model, as most arm descriptions do.
    """
    package = tmp_path / "my_arm_description"
    (package / "meshes").mkdir(parents=True)
    (package / "urdf").mkdir()
    (package / "package.xml").write_text(
        '<?xml version="1.0"?><package format="2"><name>my_arm_description</name>'
        "<version>0.0.0</version><description>x</description>"
        '<maintainer email="a@b.c">a</maintainer><license>MIT</license></package>'
    )
    (package / "meshes" / "box.obj").write_text(
        "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    text = default_arm_path().read_text()
    mesh = '<visual><geometry><mesh filename="package://my_arm_description/meshes/box.obj"/>'
    text = text.replace("</link>", mesh + "</geometry></visual></link>", 1)
    (package / "urdf" / "arm.urdf").write_text(text)
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    # With a SceneGraph, so that the parser loads (and resolves) the geometry.
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.001)
    _, arm = add_arm(plant, package / "urdf" / "arm.urdf")
    assert arm.num_joints == 7


@pytest.mark.parametrize(
    "limit, message",
    [
        ('lower="0.5" upper="0.5" effort="10" velocity="1"', "equal lower and upper"),
        ('lower="-3" upper="3" effort="10" velocity="0"', "velocity limit of 0.*limit > 0"),
    ],
)
def test_a_joint_that_cannot_move_is_refused_by_name(tmp_path, limit, message):
    """A weld written as a joint would give the controllers contradicting limit rows."""
    path = _write(
        tmp_path,
        "locked.urdf",
        _link("base"),
        _link("l1"),
        _link("l2"),
        _link("ee"),
        _revolute("j1", "base", "l1", "0 0 0.1", "0 0 1"),
        _revolute("jlocked", "l1", "l2", "0 0 0.2", "0 1 0", limit),
        _fixed("tip", "l2", "ee", "0 0 0.1"),
    )
    with pytest.raises(InvalidModelError, match="'jlocked'.*fixed joint"):
        add_arm(MultibodyPlant(0.001), path)
    with pytest.raises(InvalidModelError, match=message):
        add_arm(MultibodyPlant(0.001), path)


def test_joints_without_position_or_velocity_limits_load(tmp_path):
    """A continuous joint and a revolute joint with no velocity limit are not refused."""
    path = _write(
        tmp_path,
        "open.urdf",
        _link("base"),
        _link("l1"),
        _link("l2"),
        _link("ee"),
        _revolute("jc", "base", "l1", "0 0 0.1", "0 0 1", 'effort="10" velocity="1"', "continuous"),
        _revolute("jr", "l1", "l2", "0 0 0.2", "0 1 0", 'lower="-1" upper="1" effort="10"'),
        _fixed("tip", "l2", "ee", "0 0 0.1"),
    )
    _, arm = add_arm(MultibodyPlant(0.001), path)
    assert arm is not None and arm.num_joints == 2
    assert np.isinf(arm.lower_position_limits()[0])

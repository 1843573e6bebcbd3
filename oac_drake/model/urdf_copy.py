"""A processed copy of a URDF that Drake can load as an arm; the original is never edited.

The copy lives in the mesh cache (:func:`~oac_drake.model.mesh_cache.cache_dir`),
named by a digest of its own text, and differs from the source only in:

* mesh filenames: absolute paths, STL/DAE meshes replaced by cached OBJ
  copies (a collision mesh by its convex hull, which is what Drake's
  distance and point-contact queries use of a mesh; a DAE visual is dropped
  when pycollada is not installed; collision geometry is always kept);
* for a registry arm (:mod:`oac_drake.model.robots`): its finger joints made
  fixed, a ``world`` link and its joint removed (``add_arm`` welds the base),
  a SimpleTransmission (so an actuator) on every chain joint that lacks one,
  the arm's self-collisions filtered (obstacles are the method's concern),
  and the tags Drake ignores with a warning removed;
* for any other URDF: a SimpleTransmission on every moving joint that lacks
  one (hand-written models often have none, and Drake gives such a joint no
  actuator).
"""

from __future__ import annotations

import hashlib
import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

from oac_drake.errors import InvalidModelError
from oac_drake.model.mesh_cache import (
    CONVERTED_MESH_SUFFIXES,
    cache_dir,
    obj_copy,
    write_atomically,
)
from oac_drake.model.robots import ROBOT_DATA_DISTRIBUTION, RobotSpec, robot_data_root

DRAKE_NAMESPACE = "http://drake.mit.edu"
ET.register_namespace("drake", DRAKE_NAMESPACE)
_MOVING_TYPES = ("revolute", "continuous", "prismatic")


def loadable_source(source: str, package_map, robot: RobotSpec | None = None) -> str:
    """``source``, or the path of a processed copy when Drake needs one.

    A URDF whose meshes Drake reads and whose moving joints all have a
    transmission, and that is no registry arm, is returned unchanged; so are
    SDF files and remote URLs.

    Raises:
        InvalidModelError: a mesh file is missing or cannot be converted.
    """
    path = local_path(source, package_map)
    if path is None or path.suffix.lower() != ".urdf" or not path.is_file():
        return source
    try:
        tree = ET.parse(path)
    except ET.ParseError as error:
        raise InvalidModelError(f"cannot parse URDF {path}: {error}") from error
    root = tree.getroot()
    meshes = root.findall("link/visual/geometry/mesh") + root.findall(
        "link/collision/geometry/mesh"
    )
    needs_conversion = any(
        Path(m.get("filename", "")).suffix.lower() in CONVERTED_MESH_SUFFIXES for m in meshes
    )
    # Hand-written URDFs often leave out <transmission>: Drake then gives the
    # joint no actuator, and a chain needs one on every joint.
    unactuated = _unactuated_joints(root)
    if robot is None and not needs_conversion and not unactuated:
        return source
    if (robot is not None or _in_robot_data(path)) and not package_map.Contains(
        ROBOT_DATA_DISTRIBUTION
    ):
        # Its meshes say package://example-robot-data; its package.xml names
        # the package otherwise. So does a registry arm's file given by path.
        package_map.Add(ROBOT_DATA_DISTRIBUTION, str(robot_data_root()))
    _rewrite_meshes(root, path, package_map)
    if robot is not None:
        _fix_joints(root, robot)
        _remove_world_link(root)
        _actuate_chain(root)
        _filter_self_collisions(root)
        _remove_ignored_tags(root)
    elif unactuated:
        _actuate_chain(root)
    text = ET.tostring(root, encoding="unicode")
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    target = cache_dir() / "urdf" / f"{path.stem}-{digest}.urdf"
    if not target.is_file():
        write_atomically(target, text.encode())
    return str(target)


def _in_robot_data(path: Path) -> bool:
    """Whether ``path`` lies in the installed example-robot-data (False if it is not installed)."""
    try:
        return path.resolve().is_relative_to(robot_data_root().resolve())
    except InvalidModelError:
        return False


def local_path(source: str, package_map) -> Path | None:
    """The file ``source`` names on this machine (a path, file:// or package:// URL), else None."""
    if source.startswith("file://"):
        return Path(source.removeprefix("file://"))
    if source.startswith("package://"):
        return _package_path(source, package_map, source)
    if "://" in source:
        return None
    return Path(source)


def _package_path(url: str, package_map, where) -> Path:
    package, _, relative = url.removeprefix("package://").partition("/")
    if not package_map.Contains(package):
        raise InvalidModelError(
            f"{where}: package {package!r} of {url} is unknown; add its folder to "
            "ROS_PACKAGE_PATH or put the model inside its package (next to package.xml)"
        )
    return Path(package_map.GetPath(package)) / relative


def _rewrite_meshes(root, urdf: Path, package_map) -> None:
    can_read_dae = importlib.util.find_spec("collada") is not None
    for link in root.findall("link"):
        for role in ("visual", "collision"):
            for element in link.findall(role):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                filename = mesh.get("filename", "")
                if filename.startswith("package://"):
                    mesh_path = _package_path(filename, package_map, urdf)
                elif filename.startswith("file://"):
                    mesh_path = Path(filename.removeprefix("file://"))
                else:
                    mesh_path = urdf.parent / filename
                if not mesh_path.is_file():
                    raise InvalidModelError(f"{urdf}: mesh file {mesh_path} not found")
                suffix = mesh_path.suffix.lower()
                if role == "visual" and suffix == ".dae" and not can_read_dae:
                    link.remove(element)
                    continue
                if suffix in CONVERTED_MESH_SUFFIXES:
                    mesh_path = obj_copy(mesh_path, convex_hull=role == "collision")
                mesh.set("filename", str(mesh_path.resolve()))


def _fix_joints(root, robot: RobotSpec) -> None:
    joints = {j.get("name"): j for j in root.findall("joint")}
    missing = [name for name in robot.fixed_joints if name not in joints]
    if missing:
        raise InvalidModelError(
            f"arm {robot.name!r}: its model has no joints {missing} to fix; "
            f"its joints are {sorted(joints)}"
        )
    for name in robot.fixed_joints:
        joint = joints[name]
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
            for child in joint.findall(tag):
                joint.remove(child)
    for transmission in root.findall("transmission"):
        if any(j.get("name") in robot.fixed_joints for j in transmission.findall("joint")):
            root.remove(transmission)


def _remove_world_link(root) -> None:
    for link in root.findall("link"):
        if link.get("name") == "world":
            root.remove(link)
    for joint in root.findall("joint"):
        parent = joint.find("parent")
        if parent is not None and parent.get("link") == "world":
            root.remove(joint)


def _unactuated_joints(root) -> list[str]:
    """The moving joints no <transmission> names."""
    actuated = {j.get("name") for t in root.findall("transmission") for j in t.findall("joint")}
    return [
        joint.get("name")
        for joint in root.findall("joint")
        if joint.get("type") in _MOVING_TYPES and joint.get("name") not in actuated
    ]


def _actuate_chain(root) -> None:
    for name in _unactuated_joints(root):
        transmission = ET.SubElement(root, "transmission", name=f"{name}_transmission")
        ET.SubElement(transmission, "type").text = "transmission_interface/SimpleTransmission"
        ET.SubElement(transmission, "joint", name=name)
        ET.SubElement(transmission, "actuator", name=f"{name}_motor")


def _filter_self_collisions(root) -> None:
    group = ET.SubElement(root, f"{{{DRAKE_NAMESPACE}}}collision_filter_group", name="oac_arm_self")
    for link in root.findall("link"):
        ET.SubElement(group, f"{{{DRAKE_NAMESPACE}}}member", link=link.get("name"))
    ignored = f"{{{DRAKE_NAMESPACE}}}ignored_collision_filter_group"
    ET.SubElement(group, ignored, name="oac_arm_self")


def _remove_ignored_tags(root) -> None:
    for joint in root.findall("joint"):
        for child in joint.findall("safety_controller"):
            joint.remove(child)
        for dynamics in joint.findall("dynamics"):
            dynamics.attrib.pop("friction", None)
    for actuator in root.findall("transmission/actuator"):
        for reduction in actuator.findall("mechanicalReduction"):
            actuator.remove(reduction)

"""Scenarios as data: a dataclass loadable from YAML or a built-in name."""

from __future__ import annotations

import dataclasses
import math
import numbers
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from oac_drake.core.active_set import OVERLOAD_POLICIES
from oac_drake.errors import ScenarioError, excerpt
from oac_drake.scenarios.obstacle_config import OBSTACLE_SOURCES, CameraConfig, ObstacleConfig
from oac_drake.scenarios.run_length import MAX_STEPS, check_run_length
from oac_drake.scenarios.strict_yaml import MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, read_yaml

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_NODES",
    "MAX_STEPS",
    "CameraConfig",
    "ObstacleConfig",
    "Scenario",
    "check_run_length",
    "load_scenario",
    "scenario_from_dict",
]

#: The longest control period [s]: a controller slower than 10 Hz does not
#: avoid anything moving, and the period must fit the run many times.
MAX_CONTROL_PERIOD = 0.1
#: The longest plant time step [s]: the metrics are sampled at this step.
MAX_TIME_STEP = 0.01
#: The most obstacles a scenario may hold: every step costs O(k n).
MAX_OBSTACLES = 256
#: The heaviest payload [kg]: beyond it the mass matrix is not positive-definite
#: to working precision.
MAX_PAYLOAD = 1000.0
#: The largest obstacle coordinate, radius [m] or speed [m/s] (finite and far
#: beyond any arm's reach, so sums and squares of them stay finite).
MAX_DISTANCE = 1000.0
#: The latest time a scenario may name (delays, segment ends, appearances) [s].
MAX_TIME = 1e9
#: The longest scenario name: it makes the plot and replay file names.
MAX_NAME_LENGTH = 100
#: The arm's own limits a scenario can turn into constraint rows.
ARM_LIMIT_ROWS = ("joint_limits", "self_collision")


@dataclass
class Scenario:
    """Everything one simulation needs besides the controller.

    Attributes:
        name: short name, used in reports.
        description: what the scenario tests.
        arm_model: URDF/SDF path or URL, or a registry arm's name (``panda``,
            see ``oac-drake arms``); null for the shipped 7-DOF arm.
        tip_frame: end-effector frame of the model.
        initial_positions: joint angles at t = 0 [rad], chain order.
        waypoints: end-effector positions to visit after the start [m]; the
            path starts at the end effector's position in the initial pose.
        durations: one duration per waypoint [s] (minimum-jerk segments).
        orientations: one end-effector orientation per waypoint (a world
            rotation vector [rad]); given, the task is the full pose (m = 6),
            starting from the initial pose's orientation; null: position (m = 3).
        start_delay: time the end effector holds its start before moving [s].
        obstacles: the obstacles.
        duration: simulated time [s].
        payload_mass: a point mass added at the end effector, unknown to
            the controllers [kg].
        control_period: controller period [s].
        time_step: discrete plant time step [s].
        overload_policy: "abort" or "closest", when more than r constraints
            are active.
        position_noise: standard deviation of the joint position noise the
            controllers measure [rad] (fault injection).
        velocity_noise: same for joint velocities [rad/s].
        noise_seed: seed of that noise.
        torque_saturation: clip the commanded torques at the model's effort
            limits before the plant.
        actuation_delay_steps: control periods of delay between a
            controller's torque and the plant.
        obstacle_source: what the controllers' obstacles come from: ``list``
            (the obstacles as listed), ``scene`` (SceneGraph's geometry of
            them, :class:`~oac_drake.systems.scene_graph_obstacles.SceneGraphObstacles`)
            or ``camera`` (a depth camera's view of them,
            :class:`~oac_drake.systems.point_cloud_obstacles.PointCloudObstacles`).
        camera: the depth camera, for ``obstacle_source: camera``.
        arm_limit_rows: the arm's own limits that the adaptive controller and
            the QP keep as constraint rows besides their configs' settings:
            ``joint_limits``, ``self_collision`` (docs/limits.md).
    """

    name: str
    initial_positions: list[float]
    waypoints: list[list[float]]
    durations: list[float]
    duration: float
    orientations: list[list[float]] | None = None
    description: str = ""
    arm_model: str | None = None
    tip_frame: str = "ee"
    start_delay: float = 0.0
    obstacles: list[ObstacleConfig] = field(default_factory=list)
    payload_mass: float = 0.0
    control_period: float = 0.001
    time_step: float = 0.001
    overload_policy: str = "abort"
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    noise_seed: int = 0
    torque_saturation: bool = False
    actuation_delay_steps: int = 0
    obstacle_source: str = "list"
    camera: CameraConfig | None = None
    arm_limit_rows: list[str] = field(default_factory=list)

    def __post_init__(self):
        _coerce_fields(self, "scenario")
        _check(self)

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def checked(self) -> Scenario:
        """A copy validated again, for a scenario whose fields may have been set since it was made.

        Fields are plain attributes: ``scenario.duration = nan`` goes past the
        checks of construction, and would reach the simulator (a NaN duration
        never ends, a NaN joint value stops Drake's process).
        """
        obstacles = [dataclasses.replace(obstacle) for obstacle in self.obstacles]
        camera = None if self.camera is None else dataclasses.replace(self.camera)
        return dataclasses.replace(self, obstacles=obstacles, camera=camera)

    @property
    def task_dimension(self) -> int:
        """m: 6 with orientations (the full pose), 3 without (the position)."""
        return 3 if self.orientations is None else 6

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with oac-drake."""
    folder = resources.files("oac_drake") / "scenarios" / "builtin"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def arm_scenarios() -> list[str]:
    """Names of the scenarios on the registry arms (``oac-drake arms``).

    Loadable by name like the built-ins, but not among them: "all" in
    ``oac-drake compare`` is the shipped arm's built-ins.
    """
    folder = resources.files("oac_drake") / "scenarios" / "arms"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in or registry-arm scenario by name, or a scenario from a YAML file.

    Raises:
        ScenarioError: the name is unknown, the file is missing, or a field
            is unknown, missing, of the wrong type or impossible.
    """
    text = str(name_or_path)
    if text in builtin_scenarios():
        path = Path(str(resources.files("oac_drake") / "scenarios" / "builtin" / f"{text}.yaml"))
    elif text in arm_scenarios():
        path = Path(str(resources.files("oac_drake") / "scenarios" / "arms" / f"{text}.yaml"))
    else:
        path = Path(text)
        try:
            found = path.is_file()
        except OSError:  # e.g. a name too long for the file system
            found = False
        if not found:
            raise ScenarioError(
                f"no scenario file or built-in scenario {excerpt(text)}; "
                f"built-ins: {', '.join(builtin_scenarios() + arm_scenarios())}"
            )
    data = read_yaml(path)
    scenario = scenario_from_dict(data, source=str(path))
    model = scenario.arm_model
    # A bare name (no separator, no suffix) is a registry arm, not a file.
    is_path = model is not None and ("/" in model or "\\" in model or "." in model)
    if is_path and model is not None and "://" not in model and not Path(model).is_absolute():
        # A model path in a scenario file is relative to that file.
        scenario = scenario.replace(arm_model=str((path.parent / model).resolve()))
    return scenario


def scenario_from_dict(data, source: str = "scenario") -> Scenario:
    """Builds a :class:`Scenario` from plain data, strictly."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a mapping; got {type(data).__name__}")
    values = _typed_fields(Scenario, data, source)
    values["obstacles"] = [
        ObstacleConfig.from_mapping(item, _typed_fields, f"{source}: obstacles[{i}]")
        for i, item in enumerate(values.get("obstacles") or [])
    ]
    try:
        return Scenario(**values)
    except ScenarioError as error:
        raise ScenarioError(f"{source}: {error}") from None


def _typed_fields(cls, data, where: str) -> dict:
    if not isinstance(data, dict):
        raise ScenarioError(f"{where} must be a mapping; got {excerpt(data)}")
    hints = _hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [key for key in data if key not in known]
    if unknown:
        raise ScenarioError(
            f"{where}: unknown field(s) {excerpt(unknown)}; allowed: {sorted(known)}"
        )
    required = [
        name
        for name, f in known.items()
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    missing = [name for name in required if name not in data]
    if missing:
        raise ScenarioError(f"{where}: missing required field(s) {missing}")
    values = {}
    for name, value in data.items():
        if name == "obstacles":
            if value is not None and not isinstance(value, list):
                raise ScenarioError(
                    f"{where}: field 'obstacles' must be a list; got {excerpt(value)}"
                )
            if value is not None and len(value) > MAX_OBSTACLES:
                raise ScenarioError(
                    f"{where}: field 'obstacles' has {len(value)} entries; "
                    f"at most {MAX_OBSTACLES} are allowed"
                )
            values[name] = value
            continue
        values[name] = _coerce(value, hints[name], f"{where}: field {name!r}")
    return values


#: Each config dataclass's resolved field types, by class.
_HINTS: dict[type, dict] = {}


def _hints(cls: type) -> dict:
    # A dict rather than functools.cache: mypy does not take a class as Hashable.
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = typing.get_type_hints(cls)
    return hints


def _coerce_fields(instance, where: str) -> None:
    """Checks (and normalises) the type of every field of a dataclass instance."""
    hints = _hints(type(instance))
    for f in dataclasses.fields(instance):
        value = getattr(instance, f.name)
        if f.name == "obstacles":
            value = _obstacle_list(value)
        else:
            value = _coerce(value, hints[f.name], f"field {f.name!r}")
        object.__setattr__(instance, f.name, value)


def _obstacle_list(value) -> list:
    """``obstacles`` as a list of ObstacleConfig (mappings are converted)."""
    if value is None:
        return []
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"field 'obstacles' must be a list; got {excerpt(value)}")
    if len(value) > MAX_OBSTACLES:
        raise ScenarioError(
            f"field 'obstacles' has {len(value)} entries; at most {MAX_OBSTACLES} are allowed"
        )
    obstacles = []
    for i, item in enumerate(value):
        if isinstance(item, dict):
            item = ObstacleConfig.from_mapping(item, _typed_fields, f"obstacles[{i}]")
        elif not isinstance(item, ObstacleConfig):
            raise ScenarioError(
                f"field 'obstacles[{i}]' must be an ObstacleConfig or a mapping; "
                f"got {excerpt(item)}"
            )
        obstacles.append(item)
    return obstacles


def _coerce(value, hint, where: str):
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(value, inner, where)
    if origin is list:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{where} must be a list; got {excerpt(value)}")
        return [_coerce(v, args[0], where) for v in value]
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if isinstance(value, hint):
            return value
        try:
            return hint(**_typed_fields(hint, value, where))
        except ScenarioError as error:  # its own checks name the field, not the file
            text = str(error)
            raise ScenarioError(text if text.startswith(where) else f"{where}: {text}") from None
    if hint is float:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ScenarioError(f"{where} must be a number; got {excerpt(value)}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond float range
            raise ScenarioError(f"{where} must be a finite number; got {excerpt(value)}") from None
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where} must be a string; got {excerpt(value)}")
        return value
    if hint is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ScenarioError(f"{where} must be true or false; got {excerpt(value)}")
        return bool(value)
    if hint is int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
            raise ScenarioError(f"{where} must be an integer; got {excerpt(value)}")
        return int(value)
    return value


def _check(s: Scenario) -> None:
    def positive(name, value, limit=math.inf):
        if not (math.isfinite(value) and 0 < value <= limit):
            allowed = "> 0" if limit == math.inf else f"in (0, {limit:g}]"
            raise ScenarioError(f"field {name!r} must be a finite number {allowed}; got {value!r}")

    def in_range(name, value, low, high):
        if not (math.isfinite(value) and low <= value <= high):
            raise ScenarioError(
                f"field {name!r} must be a finite number >= {low:g} and <= {high:g}; got {value!r}"
            )

    def one_of(name, value, allowed):
        if value not in allowed:
            raise ScenarioError(f"field {name!r} must be one of {allowed}; got {excerpt(value)}")

    def point(name, value, limit=MAX_DISTANCE):
        if len(value) != 3 or not all(math.isfinite(c) and abs(c) <= limit for c in value):
            raise ScenarioError(
                f"field {name!r} must be 3 finite numbers within ±{limit:g}; got {excerpt(value)}"
            )

    # Tables, file names and logs carry the name, on one line.
    if not (0 < len(s.name) <= MAX_NAME_LENGTH and s.name.isprintable()):
        raise ScenarioError(
            f"field 'name' must be 1 to {MAX_NAME_LENGTH} printable characters on one line; "
            f"got {len(s.name)}: {excerpt(s.name)}"
        )
    positive("duration", s.duration)
    positive("control_period", s.control_period, MAX_CONTROL_PERIOD)
    positive("time_step", s.time_step, MAX_TIME_STEP)
    check_run_length(s.duration, s.time_step, s.control_period)
    in_range("payload_mass", s.payload_mass, 0.0, MAX_PAYLOAD)
    in_range("position_noise", s.position_noise, 0.0, math.pi)
    in_range("velocity_noise", s.velocity_noise, 0.0, 100.0)
    if not 0 <= s.actuation_delay_steps <= 100:
        raise ScenarioError(
            f"field 'actuation_delay_steps' must be an integer in [0, 100]; "
            f"got {excerpt(s.actuation_delay_steps)}"
        )
    if not 0 <= s.noise_seed < 2**63:
        raise ScenarioError(
            f"field 'noise_seed' must be an integer in [0, 2**63); got {excerpt(s.noise_seed)}"
        )
    in_range("start_delay", s.start_delay, 0.0, MAX_TIME)
    if len(s.waypoints) != len(s.durations):
        raise ScenarioError(
            f"fields 'waypoints' and 'durations' must have the same length; got "
            f"{len(s.waypoints)} waypoints and {len(s.durations)} durations"
        )
    for i, d in enumerate(s.durations):
        positive(f"durations[{i}]", d)
    if math.fsum(s.durations) > MAX_TIME:
        raise ScenarioError(
            f"field 'durations' must add up to at most {MAX_TIME:g} s; got {excerpt(s.durations)}"
        )
    for i, w in enumerate(s.waypoints):
        point(f"waypoints[{i}]", w)
    if s.orientations is not None:
        if len(s.orientations) != len(s.waypoints):
            raise ScenarioError(
                f"field 'orientations' needs one rotation vector per waypoint "
                f"({len(s.waypoints)}); got {len(s.orientations)}"
            )
        for i, w in enumerate(s.orientations):
            point(f"orientations[{i}]", w, math.pi)
    if not all(math.isfinite(c) for c in s.initial_positions):
        raise ScenarioError(
            f"field 'initial_positions' must be finite; got {excerpt(s.initial_positions)}"
        )
    one_of("overload_policy", s.overload_policy, OVERLOAD_POLICIES)
    for i, o in enumerate(s.obstacles):
        where = f"obstacles[{i}]"
        point(f"{where}.center", o.center)
        point(f"{where}.velocity", o.velocity, 100.0)
        if o.kind != "sphere":
            for j, extent in enumerate(o.size):
                in_range(f"{where}.size[{j}]", extent, 0.0, MAX_DISTANCE)
            positive(f"{where}.soi_margin", float(o.soi_margin or 0.0), MAX_DISTANCE)
        elif o.radius is None or o.soi_radius is None:
            raise ScenarioError(f"field '{where}': a sphere needs 'radius' and 'soi_radius'")
        else:
            positive(f"{where}.radius", o.radius, MAX_DISTANCE)
            positive(f"{where}.soi_radius", o.soi_radius, MAX_DISTANCE)
            if o.radius > o.soi_radius:
                raise ScenarioError(
                    f"field '{where}.radius' ({o.radius}) must not exceed "
                    f"'{where}.soi_radius' ({o.soi_radius}): the SOI encloses the obstacle"
                )
        in_range(f"{where}.appear_time", o.appear_time, -MAX_TIME, MAX_TIME)
        if o.vanish_time is not None and not (
            math.isfinite(o.vanish_time) and o.vanish_time > o.appear_time
        ):
            raise ScenarioError(
                f"field '{where}.vanish_time' ({o.vanish_time}) must be finite and after "
                f"appear_time ({o.appear_time}), or null for never"
            )
    one_of("obstacle_source", s.obstacle_source, OBSTACLE_SOURCES)
    for kind in s.arm_limit_rows:
        one_of("arm_limit_rows", kind, ARM_LIMIT_ROWS)
    if s.obstacle_source == "camera" and s.camera is None:
        raise ScenarioError("'obstacle_source: camera' needs field 'camera'")

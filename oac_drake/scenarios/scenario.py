"""Scenarios as data: a dataclass loadable from YAML or a built-in name."""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import yaml

from oac_drake.core.active_set import OVERLOAD_POLICIES
from oac_drake.errors import ScenarioError


@dataclass
class ObstacleConfig:
    """A spherical obstacle of a scenario.

    Attributes:
        center: centre at t = 0 (or at ``appear_time``) [m].
        radius: physical radius [m]; the measured clearance is to this sphere.
        soi_radius: radius of the sphere of influence [m], >= radius.
        velocity: constant velocity of the centre [m/s].
        appear_time: the obstacle exists from this time [s] ...
        vanish_time: ... until this time [s]; null for never.
    """

    center: list[float]
    radius: float
    soi_radius: float
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    appear_time: float = 0.0
    vanish_time: float | None = None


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
    """

    name: str
    initial_positions: list[float]
    waypoints: list[list[float]]
    durations: list[float]
    duration: float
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

    def __post_init__(self):
        _check(self)

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with oac-drake."""
    folder = resources.files("oac_drake") / "scenarios" / "builtin"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario from a YAML file.

    Raises:
        ScenarioError: the name is unknown, the file is missing, or a field
            is unknown, missing, of the wrong type or impossible.
    """
    text = str(name_or_path)
    if text in builtin_scenarios():
        path = Path(str(resources.files("oac_drake") / "scenarios" / "builtin" / f"{text}.yaml"))
    else:
        path = Path(text)
        if not path.is_file():
            raise ScenarioError(
                f"no scenario file {text!r}, and no built-in scenario of that name; "
                f"built-ins: {', '.join(builtin_scenarios())}"
            )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ScenarioError(f"{path}: not valid YAML: {error}") from error
    scenario = scenario_from_dict(data, source=str(path))
    model = scenario.arm_model
    # A bare name (no separator, no suffix) is a registry arm, not a file.
    is_path = model and ("/" in model or "\\" in model or "." in model)
    if is_path and "://" not in model and not Path(model).is_absolute():
        # A model path in a scenario file is relative to that file.
        scenario = scenario.replace(arm_model=str((path.parent / model).resolve()))
    return scenario


def scenario_from_dict(data, source: str = "scenario") -> Scenario:
    """Builds a :class:`Scenario` from plain data, strictly."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a mapping; got {type(data).__name__}")
    values = _typed_fields(Scenario, data, source)
    values["obstacles"] = [
        ObstacleConfig(**_typed_fields(ObstacleConfig, item, f"{source}: obstacles[{i}]"))
        for i, item in enumerate(values.get("obstacles") or [])
    ]
    try:
        return Scenario(**values)
    except ScenarioError as error:
        raise ScenarioError(f"{source}: {error}") from None


def _typed_fields(cls, data, where: str) -> dict:
    if not isinstance(data, dict):
        raise ScenarioError(f"{where} must be a mapping; got {data!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ScenarioError(f"{where}: unknown field(s) {unknown}; allowed: {sorted(known)}")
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
                raise ScenarioError(f"{where}: field 'obstacles' must be a list; got {value!r}")
            values[name] = value
            continue
        values[name] = _coerce(value, hints[name], f"{where}: field {name!r}")
    return values


def _coerce(value, hint, where: str):
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(value, inner, where)
    if origin is list:
        if not isinstance(value, list):
            raise ScenarioError(f"{where} must be a list; got {value!r}")
        return [_coerce(v, args[0], where) for v in value]
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where} must be a number; got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where} must be a string; got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where} must be true or false; got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where} must be an integer; got {value!r}")
        return value
    return value


def _check(s: Scenario) -> None:
    def positive(name, value):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ScenarioError(f"field {name!r} must be a finite number > 0; got {value!r}")

    for name in ("duration", "control_period", "time_step"):
        positive(name, getattr(s, name))
    if not (math.isfinite(s.payload_mass) and s.payload_mass >= 0):
        raise ScenarioError(f"field 'payload_mass' must be >= 0; got {s.payload_mass!r}")
    for name in ("position_noise", "velocity_noise"):
        value = getattr(s, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ScenarioError(f"field {name!r} must be a finite number >= 0; got {value!r}")
    if not (isinstance(s.actuation_delay_steps, int) and 0 <= s.actuation_delay_steps <= 100):
        raise ScenarioError(
            f"field 'actuation_delay_steps' must be an integer in [0, 100]; "
            f"got {s.actuation_delay_steps!r}"
        )
    if not (isinstance(s.noise_seed, int) and s.noise_seed >= 0):
        raise ScenarioError(f"field 'noise_seed' must be an integer >= 0; got {s.noise_seed!r}")
    if not (math.isfinite(s.start_delay) and s.start_delay >= 0):
        raise ScenarioError(f"field 'start_delay' must be >= 0; got {s.start_delay!r}")
    if len(s.waypoints) != len(s.durations):
        raise ScenarioError(
            f"fields 'waypoints' and 'durations' must have the same length; got "
            f"{len(s.waypoints)} waypoints and {len(s.durations)} durations"
        )
    for i, d in enumerate(s.durations):
        positive(f"durations[{i}]", d)
    for i, w in enumerate(s.waypoints):
        if len(w) != 3 or not all(math.isfinite(c) for c in w):
            raise ScenarioError(f"field 'waypoints[{i}]' must be 3 finite numbers; got {w!r}")
    if not all(math.isfinite(c) for c in s.initial_positions):
        raise ScenarioError(
            f"field 'initial_positions' must be finite; got {s.initial_positions!r}"
        )
    if s.overload_policy not in OVERLOAD_POLICIES:
        raise ScenarioError(
            f"field 'overload_policy' must be one of {OVERLOAD_POLICIES}; got {s.overload_policy!r}"
        )
    for i, o in enumerate(s.obstacles):
        where = f"obstacles[{i}]"
        if len(o.center) != 3 or not all(math.isfinite(c) for c in o.center):
            raise ScenarioError(
                f"field '{where}.center' must be 3 finite numbers; got {o.center!r}"
            )
        if len(o.velocity) != 3 or not all(math.isfinite(c) for c in o.velocity):
            raise ScenarioError(
                f"field '{where}.velocity' must be 3 finite numbers; got {o.velocity!r}"
            )
        positive(f"{where}.radius", o.radius)
        positive(f"{where}.soi_radius", o.soi_radius)
        if o.radius > o.soi_radius:
            raise ScenarioError(
                f"field '{where}.radius' ({o.radius}) must not exceed "
                f"'{where}.soi_radius' ({o.soi_radius}): the SOI encloses the obstacle"
            )
        if o.vanish_time is not None and o.vanish_time <= o.appear_time:
            raise ScenarioError(
                f"field '{where}.vanish_time' ({o.vanish_time}) must be after "
                f"appear_time ({o.appear_time})"
            )

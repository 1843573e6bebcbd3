"""Where a controller plugs into a scenario diagram, and what adding one returns."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort, System

from oac_drake.errors import InvalidInputError
from oac_drake.model.arm import ArmKinematics
from oac_drake.scenarios.scenario import Scenario
from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem


class _PeriodConfig(Protocol):
    @property
    def period(self) -> float | None: ...


class _TaskConfig(Protocol):
    @property
    def task_dimension(self) -> int | None: ...


Config = TypeVar("Config", bound=_PeriodConfig)
TaskConfig = TypeVar("TaskConfig", bound=_TaskConfig)
SystemT = TypeVar("SystemT", bound=System)


@dataclass(frozen=True)
class ControllerWiring:
    """Where a controller plugs into a scenario diagram.

    Attributes:
        builder: the diagram being built; add systems to it by name.
        plant: the simulated plant (finalized).
        arm: the arm's chain in ``plant``.
        scenario: the scenario being built.
        state: the measured arm state [q; v] (after any fault injection).
        ee_reference: the end-effector position reference [X_d; dX_d; ddX_d] (9).
        obstacles: the ObstacleSet (abstract).
        actuation: where the controller's torques go (per-instance
            actuation order, before any injected delay or saturation).
        scene_graph: the plant's SceneGraph, whose collision geometry the
            self-collision rows are fitted to; None: no self-collision rows.
        ee_pose_reference: the full-pose reference (18, see
            MinimumJerkTrajectorySource) when the scenario has orientations,
            for the controllers that track it; None otherwise.
        state_is_finite: ``state`` is finite by construction (the plant's
            state, or that state plus Gaussian noise), so a tracker needs no
            filter for missing measurements. False (the safe default) for a
            state from anywhere else.
    """

    builder: DiagramBuilder
    plant: MultibodyPlant
    arm: ArmKinematics
    scenario: Scenario
    state: OutputPort
    ee_reference: OutputPort
    obstacles: OutputPort
    actuation: InputPort
    scene_graph: SceneGraph | None = None
    ee_pose_reference: OutputPort | None = None
    state_is_finite: bool = False

    def add(self, name: str, system: SystemT) -> SystemT:
        """Adds ``system`` to the builder under ``name``; returns it, as its own type."""
        self.builder.AddNamedSystem(name, system)
        return system


@dataclass(frozen=True)
class AddedController:
    """What an ``add_<name>_controller`` function returns.

    Attributes:
        actuation: the torques it drives ``wiring.actuation`` with.
        status: [ControllerStatus code, count].
        redundancy: r = n - m of its task.
        step_times_us: the wall-clock duration of each control period's
            computation so far [us], one entry per period.
        constraints: its ObstacleConstraintSystem, if it has one.
        solve_times_us: the solver's share of each step [us], if it has a solver.
        relaxed_steps: the number of steps whose task was relaxed, if it
            relaxes its task.
        systems: the systems it added, by role (e.g. ``"controller"``).
    """

    actuation: OutputPort
    status: OutputPort
    redundancy: int
    step_times_us: Callable[[], np.ndarray]
    constraints: ObstacleConstraintSystem | None = None
    solve_times_us: Callable[[], np.ndarray] | None = None
    relaxed_steps: Callable[[], int] | None = None
    systems: Mapping[str, object] = field(default_factory=dict)


def with_scenario_task(config: TaskConfig, scenario: Scenario) -> TaskConfig:
    """``config`` with the scenario's ``task_dimension``: the scenario's reference decides the task.

    Raises:
        InvalidInputError: the config sets another task dimension than the
            scenario's (a full pose for a position reference, or the reverse).
    """
    if config.task_dimension is None:
        return dataclasses.replace(config, task_dimension=scenario.task_dimension)  # type: ignore[type-var]
    # A value that is no task dimension at all gets the controller's own error.
    if config.task_dimension in (3, 6) and config.task_dimension != scenario.task_dimension:
        task = {3: "the tip's position", 6: "the tip's full pose"}
        raise InvalidInputError(
            f"{type(config).__name__}.task_dimension = {config.task_dimension} differs from "
            f"scenario {scenario.name!r}'s {scenario.task_dimension} (its reference is "
            f"{task.get(scenario.task_dimension, 'another task')}); leave the config's "
            "task_dimension None (the scenario's) or set it to the scenario's"
        )
    return config


def with_scenario_period(config: Config, scenario: Scenario) -> Config:
    """``config`` with its ``period`` set to the scenario's control period.

    Args:
        config: a controller config with a ``period`` field; None there
            means the scenario's control period.
        scenario: the scenario the controller runs in.

    Returns:
        ``config`` itself if its period already is the scenario's, else a
        copy with ``period=scenario.control_period``.

    Raises:
        InvalidInputError: the config sets another period than the scenario's.
    """
    if config.period is None:
        return dataclasses.replace(config, period=scenario.control_period)  # type: ignore[type-var]
    if config.period != scenario.control_period:
        raise InvalidInputError(
            f"{type(config).__name__}.period = {config.period} s differs from scenario "
            f"{scenario.name!r}'s control_period = {scenario.control_period} s; leave the "
            "config's period None (the scenario's) or set it to the scenario's"
        )
    return config

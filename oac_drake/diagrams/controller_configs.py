"""The controllers a scenario diagram can have: one name -> default config table."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from oac_drake.diagrams.adaptive_wiring import add_adaptive_controller
from oac_drake.diagrams.controller_wiring import AddedController, ControllerWiring
from oac_drake.diagrams.diffik_wiring import add_diffik_controller
from oac_drake.diagrams.khatib_wiring import add_khatib_controller
from oac_drake.diagrams.potential_wiring import add_potential_controller
from oac_drake.diagrams.qp_wiring import add_qp_controller
from oac_drake.errors import InvalidInputError
from oac_drake.systems.adaptive_controller import AdaptiveControllerConfig
from oac_drake.systems.diffik_config import DiffIkConfig
from oac_drake.systems.khatib_config import KhatibControllerConfig
from oac_drake.systems.potential_controller import PotentialControllerConfig
from oac_drake.systems.qp_controller import QpControllerConfig

#: A config of one of the controllers.
ControllerConfig = (
    AdaptiveControllerConfig
    | QpControllerConfig
    | DiffIkConfig
    | PotentialControllerConfig
    | KhatibControllerConfig
)

#: Every controller name with its default config, in listing order:
#:
#: - "adaptive": model-free adaptive configuration control with obstacle constraints;
#: - "none": the same adaptive controller with its obstacle rows unconnected;
#: - "qp": OSQP quadratic program with second-order barriers on g, model-based torques;
#: - "diffik": Drake's DifferentialInverseKinematicsSystem with its
#:   CollisionConstraint, tracked by inverse dynamics;
#: - "potential": null-space repulsive velocities (Maciejewski and Klein 1985) on
#:   the same critical points, tracked by inverse dynamics;
#: - "khatib": Khatib's operational-space control (1986) with FIRST repulsion
#:   of the same critical points, model-based torques.
#:
#: A period of None is the scenario's control period.
DEFAULT_CONFIGS: Mapping[str, ControllerConfig] = MappingProxyType(
    {
        "adaptive": AdaptiveControllerConfig(),
        "none": AdaptiveControllerConfig(obstacle_constraints=False),
        "qp": QpControllerConfig(period=None),
        "diffik": DiffIkConfig(),
        "potential": PotentialControllerConfig(),
        "khatib": KhatibControllerConfig(),
    }
)


def controller_names() -> list[str]:
    """The names :func:`resolve_controller` accepts, in listing order."""
    return list(DEFAULT_CONFIGS)


def resolve_controller(controller: str | ControllerConfig) -> tuple[str, ControllerConfig]:
    """(name, config) of a controller given by name or by config.

    Raises:
        InvalidInputError: an unknown name, or an object that is no controller config.
    """
    if isinstance(controller, str):
        if controller not in DEFAULT_CONFIGS:
            raise InvalidInputError(
                f"unknown controller {controller!r}; choose one of {sorted(DEFAULT_CONFIGS)}"
            )
        return controller, DEFAULT_CONFIGS[controller]
    if isinstance(controller, AdaptiveControllerConfig):
        return ("adaptive" if controller.obstacle_constraints else "none"), controller
    if isinstance(controller, QpControllerConfig):
        return "qp", controller
    if isinstance(controller, DiffIkConfig):
        return "diffik", controller
    if isinstance(controller, PotentialControllerConfig):
        return "potential", controller
    if isinstance(controller, KhatibControllerConfig):
        return "khatib", controller
    raise InvalidInputError(
        f"controller must be a name ({', '.join(DEFAULT_CONFIGS)}) or one of their configs "
        f"(AdaptiveControllerConfig, QpControllerConfig, DiffIkConfig, "
        f"PotentialControllerConfig, KhatibControllerConfig); got {controller!r}"
    )


def add_controller(wiring: ControllerWiring, config: ControllerConfig) -> AddedController:
    """Adds the controller ``config`` configures (see the ``add_*_controller`` functions)."""
    if isinstance(config, AdaptiveControllerConfig):
        return add_adaptive_controller(wiring, config)
    if isinstance(config, QpControllerConfig):
        return add_qp_controller(wiring, config)
    if isinstance(config, DiffIkConfig):
        return add_diffik_controller(wiring, config)
    if isinstance(config, PotentialControllerConfig):
        return add_potential_controller(wiring, config)
    if isinstance(config, KhatibControllerConfig):
        return add_khatib_controller(wiring, config)
    raise InvalidInputError(f"not a controller config: {config!r}")

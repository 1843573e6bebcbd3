"""oac-drake: configuration control with obstacle constraints, on Drake."""

from oac_drake.errors import (
    InvalidFrameError,
    InvalidInputError,
    InvalidModelError,
    OacDrakeError,
    ScenarioError,
)

__version__ = "0.1.0"

__all__ = [
    "InvalidFrameError",
    "InvalidInputError",
    "InvalidModelError",
    "OacDrakeError",
    "ScenarioError",
    "__version__",
]

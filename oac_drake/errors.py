"""Exception types raised by oac-drake.

Every error the package raises on bad input derives from :class:`OacDrakeError`,
so a caller can catch them all at once, and from the matching builtin
(``ValueError``) so generic handlers keep working.
"""

from __future__ import annotations


class OacDrakeError(Exception):
    """Base class of every error raised by oac-drake."""


class InvalidInputError(OacDrakeError, ValueError):
    """An argument has the wrong shape, a non-finite value or an impossible value."""


class InvalidModelError(OacDrakeError, ValueError):
    """A robot model cannot be used: missing file, not a serial chain, unsupported joint."""


class InvalidFrameError(InvalidModelError):
    """A frame name does not exist in the model; the message lists the frames that do."""


class ScenarioError(InvalidInputError):
    """A scenario file or dictionary is malformed; the message names the field."""

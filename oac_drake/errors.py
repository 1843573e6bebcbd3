"""Exception types raised by oac-drake.

Every error the package raises on bad input derives from :class:`OacDrakeError`,
so a caller can catch them all at once, and from the matching builtin
(``ValueError``) so generic handlers keep working.
"""

from __future__ import annotations

import reprlib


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


#: The longest excerpt of a value an error message quotes [characters].
EXCERPT_LENGTH = 80


def excerpt(value, limit: int = EXCERPT_LENGTH) -> str:
    """A repr of ``value`` of at most ``limit`` characters, for error messages.

    Containers are abbreviated element-wise (reprlib), so a huge or deeply
    nested value costs no more to quote than a short one; the result is then
    cut to ``limit`` characters with "...".
    """
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _ShortRepr(reprlib.Repr):
    def repr_int(self, value, level):
        # Python refuses to print integers of more than ~4300 digits.
        if value.bit_length() > 256:
            return f"<integer of {value.bit_length()} bits>"
        return super().repr_int(value, level)


def _make_repr() -> reprlib.Repr:
    short = _ShortRepr()
    short.maxlevel = 3
    short.maxstring = short.maxother = short.maxlong = EXCERPT_LENGTH
    return short


_REPR = _make_repr()

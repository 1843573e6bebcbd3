"""A URDF's joint limits, checked before Drake parses it.

Drake ends the process (SystemExit, from an assertion) on a joint whose lower
limit is above its upper one, or whose velocity limit is negative: a user's
script would exit instead of getting an error it can catch.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from oac_drake.errors import InvalidModelError
from oac_drake.model.robots import fixed_joints_hint
from oac_drake.model.urdf_copy import local_path

#: The URDF joint types whose <limit> Drake reads.
_LIMITED_TYPES = ("revolute", "prismatic", "continuous")


def check_urdf_limits(source: str, package_map=None, fixed_joints=()) -> None:
    """Refuses a URDF joint whose limits Drake would assert on while parsing, or a mimic joint.

    Drake ends the process (SystemExit) on a joint with lower > upper, or a
    negative velocity limit, even on a continuous joint; SDF files and
    unreadable values get a parse error from Drake itself, so they pass here.
    A moving joint with a ``<mimic>`` tag (but those in ``fixed_joints``, which
    the loader makes fixed) is coupled to another by Drake, where the
    controllers take every moving joint of the arm as independent.

    Raises:
        InvalidModelError: naming the file, the joint and its limits.
    """
    path = local_path(source, package_map) if package_map is not None else Path(source)
    if path is None or path.suffix.lower() != ".urdf" or not path.is_file():
        return
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return  # loadable_source and Drake report it
    except OSError as error:
        raise InvalidModelError(
            f"cannot read arm model {source}: {error.strerror or error}"
        ) from None
    for joint in root.iter("joint"):
        mimic = joint.find("mimic")
        name = joint.get("name")
        if mimic is not None and joint.get("type") != "fixed" and name not in fixed_joints:
            raise InvalidModelError(
                f"{source}: joint {name!r} mimics joint {mimic.get('joint')!r} (a <mimic> "
                "tag); the controllers take every moving joint of the arm as independent: "
                f"{fixed_joints_hint(source)}"
            )
        limit = joint.find("limit")
        # Drake reads the limits of the joints that move; a fixed joint's are ignored.
        if limit is None or joint.get("type") not in _LIMITED_TYPES:
            continue
        lower, upper, velocity = (_number(limit.get(key)) for key in ("lower", "upper", "velocity"))
        if lower is not None and upper is not None and lower > upper:
            raise InvalidModelError(
                f"{source}: joint {name!r} has lower limit {lower:g} above its upper "
                f"limit {upper:g}; the limits must satisfy lower <= upper"
            )
        if velocity is not None and velocity < 0:
            raise InvalidModelError(
                f"{source}: joint {name!r} has velocity limit {velocity:g}; it must be >= 0"
            )


def _number(text: str | None) -> float | None:
    """``text`` as a finite float, or None: anything else is Drake's to refuse."""
    try:
        value = float(text) if text is not None else None
    except ValueError:
        return None
    return value if value is not None and math.isfinite(value) else None

"""One spherical obstacle as scenarios write it and obstacle sources emit it."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ObstacleConfig:
    """A spherical obstacle moving at constant velocity within a time window.

    The field names are those of a scenario file's ``obstacles`` entries.

    Attributes:
        center: centre at t = 0 (or at ``appear_time``) [m].
        radius: physical radius [m]; the measured clearance is to this sphere.
        soi_radius: radius of the sphere of influence [m], >= radius.
        velocity: constant velocity of the centre [m/s].
        appear_time: the obstacle exists from this time [s] ...
        vanish_time: ... until this time [s]; None (null) for never.
    """

    center: list[float]
    radius: float
    soi_radius: float
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    appear_time: float = 0.0
    vanish_time: float | None = None

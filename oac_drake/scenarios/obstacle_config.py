"""The obstacles and the depth camera of a scenario, as data."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from oac_drake.core.compiled.track_kernels import MAX_VELOCITY_MEMORY
from oac_drake.core.sphere_cover import SHAPE_KINDS, SphereCover, shape_size_count, sphere_cover
from oac_drake.errors import InvalidInputError, ScenarioError, excerpt

#: Where the controllers' obstacles come from: the scenario's list itself,
#: SceneGraph's geometry of the shapes, or a depth camera looking at them.
OBSTACLE_SOURCES = ("list", "scene", "camera")


def rpy_matrix(rpy) -> np.ndarray:
    """The rotation of roll-pitch-yaw angles [rad].

    ``Rz(yaw) Ry(pitch) Rx(roll)``, Drake's ``RollPitchYaw`` (about the
    fixed x, then y, then z axes).
    """
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _bounding_radius(kind: str, size: list[float]) -> float:
    """The smallest sphere about a shape's centre that holds it (box, cylinder, capsule) [m]."""
    if kind == "box":
        return 0.5 * math.hypot(*size)
    radius, length = size
    return math.hypot(radius, length / 2.0) if kind == "cylinder" else radius + length / 2.0


@dataclass
class ObstacleConfig:
    """An obstacle of a scenario: a sphere (the default), box, cylinder or capsule.

    A sphere is given by ``radius`` and ``soi_radius`` (or ``soi_margin``).
    Another shape is given by ``kind``, ``size`` and ``rpy`` and an
    ``soi_margin``; the controllers see it as the spheres covering it within
    ``cover_margin`` (:func:`~oac_drake.core.sphere_cover.sphere_cover`), each
    with an SOI ``soi_margin`` larger than itself, and the clearance is
    measured to the shape itself.

    Attributes:
        center: centre at t = 0 (or at ``appear_time``) [m].
        radius: a sphere's physical radius [m]; for another kind, the radius
            of a sphere about its centre that bounds the shape, at least its
            cover's reach from the centre (that reach if not given).
        soi_radius: a sphere's SOI radius [m], >= radius.
        velocity: constant velocity of the centre [m/s].
        appear_time: the obstacle exists from this time [s] ...
        vanish_time: ... until this time [s]; null for never.
        kind: one of ``sphere``, ``box``, ``cylinder``, ``capsule``.
        size: box: [x, y, z] full widths; cylinder and capsule: [radius,
            length] (the cylindrical part, along the shape's z) [m].
        rpy: orientation, roll-pitch-yaw about the fixed x, y, z axes [rad]
            (Drake's ``RollPitchYaw``).
        soi_margin: how far each covering sphere's SOI reaches beyond it [m];
            for a sphere, an alternative to ``soi_radius``.
        cover_margin: how far the covering spheres may reach beyond the shape [m].
    """

    center: list[float]
    radius: float | None = None
    soi_radius: float | None = None
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    appear_time: float = 0.0
    vanish_time: float | None = None
    kind: str = "sphere"
    size: list[float] = field(default_factory=list)
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    soi_margin: float | None = None
    cover_margin: float = 0.01

    @classmethod
    def from_mapping(cls, item: dict, typed_fields, where: str) -> ObstacleConfig:
        """The obstacle of a mapping; every error names ``where`` it is (file, index).

        ``typed_fields`` checks the keys and types (the scenario module's).
        """
        try:
            return cls(**typed_fields(cls, item, where))
        except ScenarioError as error:
            text = str(error)
            raise ScenarioError(text if text.startswith(where) else f"{where}: {text}") from None

    def __post_init__(self):
        from oac_drake.scenarios.scenario import _coerce_fields

        _coerce_fields(self, "obstacle")
        self._check_shape()

    def _check_shape(self) -> None:
        if self.kind not in SHAPE_KINDS:
            raise ScenarioError(
                f"field 'kind' must be one of {list(SHAPE_KINDS)}; got {excerpt(self.kind)}"
            )
        if len(self.rpy) != 3 or not all(math.isfinite(a) for a in self.rpy):
            raise ScenarioError(f"field 'rpy' must be 3 finite angles; got {excerpt(self.rpy)}")
        if self.kind == "sphere":
            if self.radius is None:
                raise ScenarioError("a sphere obstacle needs field 'radius'")
            if self.size:
                raise ScenarioError(
                    f"a sphere takes field 'radius', not 'size'; got size {excerpt(self.size)}"
                )
            soi, margin = self.soi_radius, self.soi_margin
            # Validation fills soi_radius in from soi_margin: a copy carries both, agreeing.
            if (
                soi is not None
                and margin is not None
                and not math.isclose(soi, self.radius + margin, rel_tol=1e-12, abs_tol=1e-15)
            ):
                raise ScenarioError(
                    "a sphere takes one of fields 'soi_radius' and 'soi_margin', not both "
                    f"(unless soi_radius = radius + soi_margin); got {excerpt(self.soi_radius)} "
                    f"and {excerpt(self.soi_margin)}"
                )
            if self.soi_radius is None and self.soi_margin is not None:
                if not (isinstance(margin, (int, float)) and margin >= 0.0):  # NaN is not >= 0
                    raise ScenarioError(
                        "field 'soi_margin' of a sphere must be a distance >= 0 [m] (its SOI "
                        f"reaches that far beyond its radius); got {excerpt(margin)}"
                    )
                self.soi_radius = self.radius + self.soi_margin
            if self.soi_radius is None:
                raise ScenarioError("a sphere obstacle needs field 'soi_radius' or 'soi_margin'")
            return
        count = shape_size_count(self.kind)
        if len(self.size) != count:
            raise ScenarioError(
                f"field 'size' of a {self.kind} must have {count} numbers; got {excerpt(self.size)}"
            )
        if self.kind == "capsule" and math.isfinite(self.size[1]) and self.size[1] <= 0:
            # Drake's Capsule (the scene's and the camera's view of it) needs a length.
            raise ScenarioError(
                f"a capsule's length (field 'size'[1]) must be > 0; got {excerpt(self.size[1])} "
                "(for length 0 use a sphere of the capsule's radius)"
            )
        if self.soi_radius is not None:
            raise ScenarioError(
                f"a {self.kind} takes field 'soi_margin' (its covering spheres' SOI "
                "beyond them), not 'soi_radius'"
            )
        if self.soi_margin is None or not (math.isfinite(self.soi_margin) and self.soi_margin > 0):
            raise ScenarioError(
                f"a {self.kind} needs field 'soi_margin' > 0; got {excerpt(self.soi_margin)}"
            )
        try:
            cover = self.cover()
        except InvalidInputError as error:
            raise ScenarioError(str(error)) from None
        if self.radius is None:
            self.radius = float((np.linalg.norm(cover.centers, axis=1) + cover.radii).max())
            return
        bound = _bounding_radius(self.kind, self.size)
        if not (math.isfinite(self.radius) and self.radius >= bound * (1.0 - 1e-9)):
            # The base-overlap check and the clearance bounds take it as a
            # bounding sphere: a smaller one would let the shape through.
            raise ScenarioError(
                f"field 'radius' of a {self.kind} is the radius of a sphere about its centre "
                f"that bounds it, at least {bound:.4g} m here; got {excerpt(self.radius)} "
                "(leave it out to have it computed)"
            )

    @property
    def physical_radius(self) -> float:
        """``radius``, set by validation for every kind (another shape's bounding sphere) [m]."""
        return _validated(self.radius, "radius")

    @property
    def sphere_soi_radius(self) -> float:
        """A sphere's ``soi_radius``, set by validation (from ``soi_margin`` if not given) [m]."""
        return _validated(self.soi_radius, "soi_radius")

    @property
    def shape_soi_margin(self) -> float:
        """A shape other than a sphere's ``soi_margin``, which validation requires [m]."""
        return _validated(self.soi_margin, "soi_margin")

    @property
    def rotation(self) -> np.ndarray:
        """R_WS, the shape's orientation in the world (3, 3)."""
        return rpy_matrix(self.rpy)

    def lifetime(self, duration: float) -> tuple[float, float] | None:
        """The first and last times [s] it exists in a run of ``duration``; None if never.

        It exists from ``appear_time`` until ``vanish_time``, as
        :class:`~oac_drake.systems.obstacle_source.ObstacleSource` shows it.
        """
        first = max(0.0, self.appear_time)
        vanish = math.inf if self.vanish_time is None else self.vanish_time
        if first > duration or vanish <= first:
            return None
        return first, min(duration, vanish)

    def center_at(self, t: float) -> np.ndarray:
        """Its centre at time ``t`` [s] of its lifetime: from ``center``, at ``velocity`` [m]."""
        elapsed = t - max(0.0, self.appear_time)
        return np.asarray(self.center, dtype=float) + elapsed * np.asarray(self.velocity, float)

    def first_overlap(self, clearance, duration: float) -> tuple[float, float] | None:
        """A time [s] of a run of ``duration`` its centre's clearance is < 0, and that clearance.

        None if it stays >= 0 while the obstacle exists. ``clearance(point)``
        [m] must change no faster than the point moves (a distance less a
        radius): a stretch of the straight path whose ends are clear by c_a
        and c_b is then clear throughout if c_a + c_b covers its length;
        others are halved, down to 0.1 mm of travel.
        """
        lifetime = self.lifetime(duration)
        if lifetime is None:
            return None
        speed = float(np.linalg.norm(self.velocity))
        (first, c_first), end = [(t, float(clearance(self.center_at(t)))) for t in lifetime]
        if c_first < 0:
            return first, c_first
        stack = [(first, c_first, *end)]
        while stack:
            a, ca, b, cb = stack.pop()
            if ca + cb >= speed * (b - a) - 1e-4:
                continue
            mid = 0.5 * (a + b)
            cm = float(clearance(self.center_at(mid)))
            if cm < 0:
                return mid, cm
            stack += [(mid, cm, b, cb), (a, ca, mid, cm)]  # the earlier half first
        return end if end[1] < 0 else None

    def cover(self) -> SphereCover:
        """The spheres covering the shape, in the shape's frame."""
        size = [self.radius] if self.kind == "sphere" else self.size
        return sphere_cover(self.kind, size, self.cover_margin)

    def soi_of(self, cover: SphereCover) -> np.ndarray:
        """SOI radii of the covering spheres [m]."""
        if self.kind == "sphere":
            return np.full(len(cover.radii), self.sphere_soi_radius)
        return cover.radii + self.shape_soi_margin


def _validated(value: float | None, name: str) -> float:
    """``value`` of a field that validation sets, as a float.

    Raises:
        ScenarioError: the field is None, i.e. it was cleared after validation.
    """
    if value is None:
        raise ScenarioError(
            f"field {name!r} of this obstacle is unset; it must be a number (it was "
            "cleared after the obstacle was validated)"
        )
    return float(value)


@dataclass
class CameraConfig:
    """A depth camera looking at the scene, and how its points become obstacles.

    Attributes:
        position: the camera's position in the world [m].
        target: the point it looks at [m] (its image's up is the world's +z side).
        width: image width [pixels], in [2, 4096].
        height: image height [pixels], in [2, 4096].
        fov_y: vertical field of view [rad].
        rate: frames per second [Hz].
        depth_range: [nearest, farthest] measured depth [m].
        workspace_min: lower corner of the box points are kept in [m].
        workspace_max: upper corner of that box [m].
        voxel_size: edge of the voxels the cloud is downsampled to [m].
        point_soi: SOI radius of each point [m].
        max_points: the most points kept, those nearest the arm first.
        self_margin: points within a link's capsule plus this are the arm's own [m].
        cluster_distance: points closer than this are one obstacle (one shape) [m].
        cluster_velocity: give each cluster its track's velocity, its
            centroids filtered over frames (else the points are at rest).
        velocity_memory: the memory of each cluster's track, in [0, 0.95]
            (0: the raw difference of two centroids; ``PointCloudSettings``).
        predict: between frames, move the points with their cluster's velocity
            (needs ``cluster_velocity``) rather than hold them.
    """

    position: list[float]
    target: list[float]
    width: int = 320
    height: int = 240
    fov_y: float = 0.9
    rate: float = 30.0
    depth_range: list[float] = field(default_factory=lambda: [0.1, 4.0])
    workspace_min: list[float] = field(default_factory=lambda: [-1.0, -1.0, 0.05])
    workspace_max: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.6])
    voxel_size: float = 0.02
    point_soi: float = 0.12
    max_points: int = 256
    self_margin: float = 0.03
    cluster_distance: float = 0.05
    cluster_velocity: bool = False
    velocity_memory: float = 0.5
    predict: bool = False

    def __post_init__(self):
        from oac_drake.scenarios.scenario import _coerce_fields

        _coerce_fields(self, "camera")
        for name in ("position", "target", "workspace_min", "workspace_max"):
            value = getattr(self, name)
            if len(value) != 3 or not all(math.isfinite(v) and abs(v) <= 1000 for v in value):
                raise ScenarioError(
                    f"field 'camera.{name}' must be 3 finite numbers; got {excerpt(value)}"
                )
        if np.linalg.norm(np.subtract(self.target, self.position)) < 1e-6:
            raise ScenarioError("field 'camera.target' must differ from 'camera.position'")
        # Drake wants the image centre strictly inside the image, (0, width):
        # at 1 pixel it falls on the edge.
        if not (2 <= self.width <= 4096 and 2 <= self.height <= 4096):
            raise ScenarioError(
                f"fields 'camera.width' and 'camera.height' must be in [2, 4096] pixels; "
                f"got {self.width} x {self.height}"
            )
        for name, low, high in (
            ("fov_y", 1e-3, 3.0),
            ("rate", 0.1, 1000.0),
            ("voxel_size", 1e-3, 1.0),
            ("point_soi", 1e-3, 10.0),
            ("self_margin", 0.0, 1.0),
            ("cluster_distance", 1e-3, 10.0),
            ("velocity_memory", 0.0, MAX_VELOCITY_MEMORY),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high):
                raise ScenarioError(
                    f"field 'camera.{name}' must be in [{low:g}, {high:g}]; got {value!r}"
                )
        near_far = self.depth_range
        if len(near_far) != 2 or not (0 < near_far[0] < near_far[1] <= 100):
            raise ScenarioError(
                f"field 'camera.depth_range' must be [near, far] with 0 < near < far <= 100; "
                f"got {excerpt(near_far)}"
            )
        if not np.all(np.less(self.workspace_min, self.workspace_max)):
            raise ScenarioError("field 'camera.workspace_min' must be below 'workspace_max'")
        if self.predict and not self.cluster_velocity:
            raise ScenarioError(
                "field 'camera.predict' moves points with their cluster's velocity: "
                "it needs 'camera.cluster_velocity: true'"
            )
        if not 1 <= self.max_points <= 4096:
            raise ScenarioError(
                f"field 'camera.max_points' must be in [1, 4096]; got {self.max_points}"
            )

    @property
    def rotation(self) -> np.ndarray:
        """R_WC of the camera frame (z along the view, x right, y down in the image)."""
        z = np.subtract(self.target, self.position)
        z = z / np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        if np.linalg.norm(x) < 1e-6:  # looking straight up or down
            x = np.array([1.0, 0.0, 0.0])
        x = x / np.linalg.norm(x)
        return np.column_stack([x, np.cross(z, x), z])

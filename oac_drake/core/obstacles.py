"""A validated set of spherical obstacles, the value carried on obstacle ports.

A shape that is not a sphere arrives as the spheres covering it
(:mod:`oac_drake.core.sphere_cover`): each sphere has its own ``id`` and all
share the shape's ``shape_id``. Constraints are kept per (link, shape): of the
spheres of one shape only the nearest to a link is a candidate row
(:func:`nearest_per_shape`), and rows carry the shape id, so a constraint row
stays attached to the shape while its critical sphere changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from oac_drake.core.validation import as_array, as_positive
from oac_drake.errors import InvalidInputError, excerpt

#: Obstacle ids are in [0, MAX_OBSTACLE_ID): a pair's key (see :func:`pair_keys`)
#: is then an exact integer in a float64.
MAX_OBSTACLE_ID = 2**40
#: Chains have fewer joints than this.
MAX_LINKS = 1024


def pair_keys(links: np.ndarray, obstacle_ids: np.ndarray) -> np.ndarray:
    """A key per link/obstacle pair, unique, exact in float64, and never 0.

    (Controllers keep keys in their discrete state, 0 marking an empty slot).
    """
    return obstacle_ids * float(MAX_LINKS) + (links + 1.0)


def _is_scalar(value) -> bool:
    """Whether ``value`` is one number (a ragged list is not, and is refused later)."""
    try:
        return np.ndim(value) == 0
    except ValueError:
        return False


def _integers(value) -> np.ndarray:
    """``value`` as an array; a ragged one as an empty float array, which the checks refuse."""
    try:
        return np.asarray(value)
    except ValueError:  # a ragged list: numpy refuses to make an array of it
        return np.zeros(0)


@dataclass(frozen=True, init=False)
class ObstacleSet:
    """k spherical obstacles at one instant.

    Attributes:
        centers: (k, 3) centres X_o in the world frame [m].
        velocities: (k, 3) centre velocities dX_o/dt [m/s]; zeros if omitted.
        soi_radii: (k,) radii r_o of the spheres of influence [m], > 0.
        physical_radii: (k,) radii of the obstacles themselves [m], 0 < r <= r_o;
            defaults to the SOI radii. Only clearance metrics use them.
        ids: (k,) integer identities that stay with an obstacle while obstacles
            are added or removed, so a controller can tell that a constraint row
            still belongs to the same obstacle. Defaults to 0..k-1.
        shape_ids: (k,) the shape each sphere covers (see the module's
            docstring); the spheres of one shape are contiguous. Defaults to
            ``ids`` (every sphere is its own shape).

    Raises:
        InvalidInputError: on wrong shapes, non-finite values, radii <= 0,
            a physical radius larger than its SOI, repeated ids, or the
            spheres of a shape not contiguous.
    """

    # Always read-only arrays: the constructor fills in the defaults.
    centers: np.ndarray
    velocities: np.ndarray
    soi_radii: np.ndarray
    physical_radii: np.ndarray
    ids: np.ndarray
    shape_ids: np.ndarray

    def __init__(
        self,
        centers: ArrayLike,
        velocities: ArrayLike | None = None,
        soi_radii: ArrayLike = 0.1,
        physical_radii: ArrayLike | None = None,
        ids: ArrayLike | None = None,
        shape_ids: ArrayLike | None = None,
    ):
        """Validates the obstacles and stores them as read-only arrays.

        Args:
            centers: see the class's attributes.
            velocities: zeros if None.
            soi_radii: an array, or one radius for all.
            physical_radii: an array, or one radius for all; the SOI radii if None.
            ids: 0..k-1 if None.
            shape_ids: ``ids`` if None.
        """
        centers = as_array(centers, "obstacle centers", (None, 3))
        k = centers.shape[0]
        velocities = (
            np.zeros((k, 3))
            if velocities is None
            else as_array(velocities, "obstacle velocities", (k, 3))
        )
        if _is_scalar(soi_radii):  # one radius for all
            one = as_positive(soi_radii, "obstacle soi_radii", ())
            soi = np.full(k, float(one))
        else:
            soi = as_positive(soi_radii, "obstacle soi_radii", (k,))
        if physical_radii is None:
            physical = soi.copy()
        elif _is_scalar(physical_radii):  # one radius for all, as soi_radii takes
            physical = np.full(k, float(as_positive(physical_radii, "obstacle physical_radii", ())))
        else:
            physical = as_positive(physical_radii, "obstacle physical_radii", (k,))
        if np.any(physical > soi):
            j = int(np.argmax(physical > soi))
            raise InvalidInputError(
                f"obstacle {j}: physical radius {physical[j]} exceeds its SOI radius "
                f"{soi[j]}; the sphere of influence must enclose the obstacle"
            )
        given_ids = ids
        ids = np.arange(k) if given_ids is None else _integers(given_ids)
        if ids.shape != (k,) or not np.issubdtype(ids.dtype, np.integer):
            raise InvalidInputError(f"obstacle ids must be {k} integers; got {given_ids!r}")
        if np.unique(ids).size != k:
            raise InvalidInputError(f"obstacle ids must be unique; got {ids.tolist()}")
        if k and (ids.min() < 0 or ids.max() >= MAX_OBSTACLE_ID):
            raise InvalidInputError(
                f"obstacle ids must be in [0, 2**40) (controllers key a link/obstacle pair "
                f"exactly in one float); got {ids.tolist()}"
            )
        shapes = ids if shape_ids is None else _integers(shape_ids)
        if shapes.shape != (k,) or not np.issubdtype(shapes.dtype, np.integer):
            raise InvalidInputError(
                f"obstacle shape_ids must be {k} integers; got {excerpt(shape_ids)}"
            )
        if k and (shapes.min() < 0 or shapes.max() >= MAX_OBSTACLE_ID):
            raise InvalidInputError(
                f"obstacle shape_ids must be in [0, 2**40); got {excerpt(shapes.tolist())}"
            )
        runs = 1 + int(np.count_nonzero(shapes[1:] != shapes[:-1])) if k else 0
        if runs != np.unique(shapes).size:
            raise InvalidInputError(
                "the spheres of one shape must be contiguous in the set; got shape_ids "
                f"{excerpt(shapes.tolist())}"
            )
        for name, value in (
            ("centers", centers),
            ("velocities", velocities),
            ("soi_radii", soi),
            ("physical_radii", physical),
            ("ids", ids.astype(np.int64)),
            ("shape_ids", shapes.astype(np.int64)),
        ):
            value = np.array(value)
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    def __deepcopy__(self, memo) -> ObstacleSet:
        # Immutable (every array write-protected): a copy is the set itself.
        # Drake copies abstract state and port values with deepcopy, per step.
        return self

    def moved(self, centers: np.ndarray, keep: np.ndarray | slice | None = None) -> ObstacleSet:
        """The same obstacles (or those selected by ``keep``) at new centres.

        Only the new centres are checked (shape and finiteness): the other
        fields were validated when this set was made. Sources that move
        obstacles every step use this instead of the full constructor.

        Args:
            centers: (k', 3) new centres, k' the number of obstacles kept.
            keep: None (all), a slice, a (k,) bool mask, or distinct indices in [0, k).

        Raises:
            InvalidInputError: the centres have the wrong shape or a non-finite
                entry, or ``keep`` is not one of the above.
        """
        select = slice(None) if keep is None else keep
        if not isinstance(keep, (slice, type(None))):
            select = self._checked_keep(keep)
        velocities = self.velocities[select]
        if (
            not isinstance(centers, np.ndarray)
            or centers.shape != velocities.shape
            or not np.isfinite(centers).all()
        ):
            centers = as_array(centers, "obstacle centers", (velocities.shape[0], 3))
        centers = np.array(centers)
        centers.flags.writeable = False
        if keep is None:
            return self._at(centers)
        moved = object.__new__(ObstacleSet)
        object.__setattr__(moved, "centers", centers)
        for name, value in (
            ("velocities", velocities),
            ("soi_radii", self.soi_radii[select]),
            ("physical_radii", self.physical_radii[select]),
            ("ids", self.ids[select]),
            ("shape_ids", self.shape_ids[select]),
        ):
            value = np.array(value)
            value.flags.writeable = False
            object.__setattr__(moved, name, value)
        return moved

    def _shared(self) -> dict:
        """The fields and flags a moved set shares with this one, by name (made once)."""
        shared = self.__dict__.get("_shared_fields")
        if shared is None:
            names = ("velocities", "soi_radii", "physical_radii", "ids", "shape_ids")
            shared = {name: getattr(self, name) for name in names}
            # The flags depend on velocities and shape ids only: computed here once.
            shared.update(_static=self.static, _grouped=self.grouped)
            object.__setattr__(self, "_shared_fields", shared)
        return shared

    def _at(self, centers: np.ndarray) -> ObstacleSet:
        """This set at ``centers``, (k, 3) read-only and finite, taken as they are (no check).

        The other fields are this set's read-only arrays, shared, not copied:
        a source that moves every obstacle calls this every step.
        """
        moved = object.__new__(ObstacleSet)
        moved.__dict__.update(self._shared(), centers=centers)
        return moved

    def _in_motion(self, centers: np.ndarray, velocities: np.ndarray) -> ObstacleSet:
        """This set at ``centers`` moving at ``velocities``, both (k, 3), read-only and finite.

        Taken as they are (no check); the other fields are this set's arrays,
        shared: a source that poses and differences every obstacle calls this
        every step.
        """
        fields = dict(self._shared())
        del fields["_static"]  # of this set's velocities, not of these
        fields.update(centers=centers, velocities=velocities)
        moved = object.__new__(ObstacleSet)
        moved.__dict__.update(fields)
        return moved

    def moved_along(self, centers: np.ndarray) -> list[ObstacleSet]:
        """:meth:`moved` for each of T sets of centres: the same obstacles along a path.

        The centres are checked once for the whole stack and kept as one
        read-only array of which each set's are a view; the other fields are
        shared as in :meth:`moved`. For replaying a run's samples.

        Args:
            centers: (T, k, 3) the centres at each of the T instants.

        Raises:
            InvalidInputError: the stack has the wrong shape or a non-finite entry.
        """
        k = self.count
        try:
            stack = np.array(centers, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(
                f"obstacle centers along a path must be numbers; got {excerpt(centers)}"
            ) from None
        if stack.ndim != 3 or stack.shape[1:] != (k, 3):
            raise InvalidInputError(
                f"obstacle centers along a path must have shape (T, {k}, 3); got {stack.shape}"
            )
        if not np.isfinite(stack).all():
            raise InvalidInputError("obstacle centers along a path must be finite")
        stack.flags.writeable = False
        return [self._at(at) for at in stack]

    def _checked_keep(self, keep) -> np.ndarray:
        """``keep`` as an index array or mask valid for this set."""
        k = self.count
        keep = np.asarray(keep)
        if keep.dtype == bool:
            if keep.shape != (k,):
                raise InvalidInputError(
                    f"keep as a mask must have {k} entries (one per obstacle); "
                    f"got shape {keep.shape}"
                )
            return keep
        if keep.ndim != 1 or not (np.issubdtype(keep.dtype, np.integer) or keep.size == 0):
            raise InvalidInputError(
                f"keep must be a slice, a bool mask or integer indices; got {excerpt(keep)}"
            )
        keep = keep.astype(np.intp)
        if keep.size and (keep.min() < 0 or keep.max() >= k):
            raise InvalidInputError(
                f"keep must index the {k} obstacles, in [0, {k}); got {excerpt(keep.tolist())}"
            )
        if np.unique(keep).size != keep.size:  # ids must stay unique
            raise InvalidInputError(f"keep must not repeat an obstacle; got {keep.tolist()}")
        return keep

    @property
    def centers_by_axis(self) -> np.ndarray:
        """(3, k) centres, one contiguous row per axis (for the broadphase)."""
        cached = self.__dict__.get("_centers_by_axis")
        if cached is None:
            cached = np.ascontiguousarray(self.centers.T)
            object.__setattr__(self, "_centers_by_axis", cached)
        return cached

    @property
    def static(self) -> bool:
        """True when no obstacle moves (every velocity is zero)."""
        cached = self.__dict__.get("_static")
        if cached is None:
            cached = not self.velocities.any()
            object.__setattr__(self, "_static", cached)
        return cached

    @property
    def grouped(self) -> bool:
        """True when some shape is covered by more than one sphere."""
        cached = self.__dict__.get("_grouped")
        if cached is None:
            cached = self.count > 1 and bool(np.any(self.shape_ids[1:] == self.shape_ids[:-1]))
            object.__setattr__(self, "_grouped", cached)
        return cached

    @property
    def count(self) -> int:
        """Number of obstacles k."""
        return self.centers.shape[0]

    @classmethod
    def empty(cls) -> ObstacleSet:
        """A set with no obstacles."""
        return cls(np.zeros((0, 3)), soi_radii=np.zeros(0))


def nearest_per_shape(g: np.ndarray, shape_ids: np.ndarray) -> np.ndarray:
    """``g`` with every pair but the nearest of each (link, shape) set to +inf.

    Args:
        g: (n, k) constraint values of every (link, sphere) pair.
        shape_ids: (k,) each sphere's shape, the spheres of a shape contiguous.

    Returns:
        (n, k): per link and shape, the smallest g (the first, on a tie) kept,
        the others +inf, so a shape gives a link at most one candidate row.
    """
    k = shape_ids.shape[0]
    if k < 2:
        return g
    first_of_run = np.empty(k, dtype=bool)
    first_of_run[0] = True
    np.not_equal(shape_ids[1:], shape_ids[:-1], out=first_of_run[1:])
    starts = np.flatnonzero(first_of_run)
    run = np.cumsum(first_of_run) - 1
    smallest = np.minimum.reduceat(g, starts, axis=1)
    is_min = g == smallest[:, run]
    seen = np.cumsum(is_min, axis=1)
    before = np.zeros((g.shape[0], starts.size), dtype=seen.dtype)
    before[:, 1:] = seen[:, starts[1:] - 1]
    keep = is_min & (seen - before[:, run] == 1)
    return np.where(keep, g, np.inf)

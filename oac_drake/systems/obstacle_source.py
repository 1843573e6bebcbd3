"""LeafSystem that emits obstacles, fixed or moving on a prescribed path."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from oac_drake.core.obstacles import ObstacleSet
from oac_drake.core.validation import as_array, as_positive
from oac_drake.errors import InvalidInputError
from oac_drake.scenarios.scenario import ObstacleConfig


class ObstacleSource(LeafSystem):
    """Emits an :class:`~oac_drake.core.ObstacleSet` as a function of time.

    .. pydrake_system::

        name: ObstacleSource
        output_ports:
        - obstacles
        - centers

    Obstacle j sits at ``center_j + velocity_j * (t - max(appear_time_j, 0))``
    while ``appear_time_j <= t < vanish_time_j`` and is absent otherwise.
    ``obstacles`` holds those present at t, ``centers`` (3k) the centres of all
    k, present or not, for logging. A sphere is one sphere whose id is its
    index j in the list; another shape is the spheres covering it (see
    :meth:`~oac_drake.scenarios.obstacle_config.ObstacleConfig.cover`), with
    ids from k up, in list order, and shape id j.
    """

    def __init__(self, obstacles: Sequence[ObstacleConfig]):
        """Validates the obstacles once and declares the outputs.

        Args:
            obstacles: the obstacles, as a scenario lists them.

        Raises:
            InvalidInputError: naming the field of an obstacle that is not
                finite, not positive, or out of order in time.
        """
        super().__init__()
        k = len(obstacles)
        self._centers = (
            as_array([o.center for o in obstacles], "obstacle center", (k, 3))
            if k
            else np.zeros((0, 3))
        )
        self._velocities = (
            as_array([o.velocity for o in obstacles], "obstacle velocity", (k, 3))
            if k
            else np.zeros((0, 3))
        )
        covers = [o.cover() for o in obstacles]
        counts = np.array([len(c.radii) for c in covers], dtype=int)
        #: The shape of each covering sphere, and its offset from the shape's centre.
        self._sphere_shape = np.repeat(np.arange(k), counts)
        self._offsets = (
            np.vstack([c.centers @ o.rotation.T for c, o in zip(covers, obstacles)])
            if k
            else np.zeros((0, 3))
        )
        m = int(counts.sum())
        soi: np.ndarray | list = (
            np.concatenate([o.soi_of(c) for c, o in zip(covers, obstacles)]) if k else []
        )
        radii: np.ndarray | list = np.concatenate([c.radii for c in covers]) if k else []
        self._soi = as_positive(soi, "obstacle soi_radius", (m,))
        self._physical = as_positive(radii, "obstacle radius", (m,))
        self._appear = np.array([o.appear_time for o in obstacles], dtype=float)
        self._vanish = np.array(
            [np.inf if o.vanish_time is None else o.vanish_time for o in obstacles], dtype=float
        )
        if np.isnan(self._appear).any() or np.isnan(self._vanish).any():
            raise InvalidInputError("obstacle appear_time and vanish_time must not be NaN")
        if np.any(self._vanish <= self._appear):
            j = int(np.argmax(self._vanish <= self._appear))
            raise InvalidInputError(
                f"obstacle {j}: vanish_time {self._vanish[j]} must be after "
                f"appear_time {self._appear[j]}"
            )
        single = counts == 1
        self._ids = (
            np.where(
                single[self._sphere_shape],
                self._sphere_shape,
                k + np.arange(m) - single[self._sphere_shape].cumsum(),
            )
            if m
            else np.zeros(0, dtype=int)
        )
        self._always = bool(np.all(self._appear <= 0.0) and np.all(np.isinf(self._vanish)))
        self._static = not self._velocities.any()
        # Validates radii and shapes once; static obstacles reuse this value.
        self._initial = ObstacleSet(
            self._centers[self._sphere_shape] + self._offsets,
            self._velocities[self._sphere_shape],
            self._soi,
            self._physical,
            self._ids,
            self._sphere_shape,
        )
        self._sphere_centers = self._centers[self._sphere_shape]
        self._sphere_velocities = self._velocities[self._sphere_shape]
        # Obstacles that neither move nor come and go are one value for the
        # whole run: computed once, not once per step.
        changes = {self.nothing_ticket() if self._always and self._static else self.time_ticket()}
        self._obstacles_port = self.DeclareAbstractOutputPort(
            "obstacles",
            lambda: Value[object](self._initial),
            self._calc_obstacles,
            prerequisites_of_calc=changes,
        )
        self._centers_port = self.DeclareVectorOutputPort(
            "centers",
            BasicVector(3 * k),
            self._calc_centers,
            prerequisites_of_calc=changes,
        )

    @property
    def num_obstacles(self) -> int:
        """k, the number of obstacles (shapes) listed."""
        return self._centers.shape[0]

    @property
    def sphere_offsets(self) -> np.ndarray:
        """(m, 3) each covering sphere's offset from its shape's centre, world axes [m]."""
        return self._offsets

    def get_obstacles_output_port(self):
        return self._obstacles_port

    def get_centers_output_port(self):
        return self._centers_port

    def centers_at(self, t: float) -> np.ndarray:
        """(k, 3) centres of every obstacle at time t."""
        elapsed = np.maximum(t - np.maximum(self._appear, 0.0), 0.0)
        return self._centers + self._velocities * elapsed[:, None]

    def present_at(self, t: float) -> np.ndarray:
        """(k,) True for obstacles that exist at time t."""
        return (self._appear <= t) & (t < self._vanish)

    def obstacles_at(self, t: float) -> ObstacleSet:
        """The obstacles present at time t, shapes as their covering spheres."""
        if self._always and self._static:
            return self._initial
        if self._always:
            # Present all run: centres_at's arithmetic, in its order, on the
            # spheres' own rows gathered once.
            centers = self._sphere_centers + self._sphere_velocities * max(t, 0.0)
            centers += self._offsets
            # Finite: the validated centres, velocities and offsets, at a finite time.
            centers.flags.writeable = False
            return self._initial._at(centers)
        shape = self._sphere_shape
        present = None if self._always else self.present_at(t)[shape]
        centers = self.centers_at(t)[shape] + self._offsets
        return self._initial.moved(centers if present is None else centers[present], present)

    def obstacles_over(self, times: np.ndarray) -> list[ObstacleSet]:
        """:meth:`obstacles_at` at each of ``times``; sets present all run made at once.

        Fixed obstacles are one set for every time; moving ones present all
        run are placed for all times in one array operation (the arithmetic
        of :meth:`obstacles_at`, so the centres are the same to the bit).
        """
        if self._always and self._static:
            return [self._initial] * len(times)
        if not self._always:
            return [self.obstacles_at(float(t)) for t in times]
        elapsed = np.maximum(np.asarray(times, dtype=float), 0.0)[:, None, None]
        centers = self._sphere_centers + self._sphere_velocities * elapsed
        return self._initial.moved_along(centers + self._offsets)

    def _calc_obstacles(self, context, output):
        output.set_value(self.obstacles_at(context.get_time()))

    def _calc_centers(self, context, output):
        output.SetFromVector(self.centers_at(context.get_time()).ravel())

"""A run's obstacle sets packed for one replay kernel call, and that call."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oac_drake.core.obstacles import ObstacleSet


class PackedObstacleSets(NamedTuple):
    """The distinct obstacle sets of a run's samples, concatenated for one kernel call.

    Attributes:
        set_of_sample: (T,) int64, the set of each sample, -1 where it has no obstacle.
        offsets: (S + 1,) int64, where set j's rows start; the last the total.
        centers: (K, 3) the sets' centres, one after the other.
        velocities: (K, 3) their velocities.
        soi_radii: (K,) their SOI radii.
        shape_ids: (K,) int64, their shapes.
        grouped: (S,) each set's ``ObstacleSet.grouped``.
        largest: the most obstacles in one set.
    """

    set_of_sample: np.ndarray
    offsets: np.ndarray
    centers: np.ndarray
    velocities: np.ndarray
    soi_radii: np.ndarray
    shape_ids: np.ndarray
    grouped: np.ndarray
    largest: int

    @classmethod
    def of(cls, per_sample: list[ObstacleSet]) -> PackedObstacleSets:
        """Packs the samples' sets; a set given for several samples (the same object) once."""
        index: dict[int, int] = {}
        distinct: list[ObstacleSet] = []
        set_of_sample = np.full(len(per_sample), -1, dtype=np.int64)
        for i, obstacles in enumerate(per_sample):
            if not obstacles.count:
                continue
            j = index.get(id(obstacles))
            if j is None:
                j = index[id(obstacles)] = len(distinct)
                distinct.append(obstacles)
            set_of_sample[i] = j
        counts = np.array([o.count for o in distinct], dtype=np.int64)
        offsets = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)

        def stacked(name: str, shape: tuple[int, ...], dtype=float) -> np.ndarray:
            if not distinct:
                return np.zeros(shape, dtype)
            return np.ascontiguousarray(np.concatenate([getattr(o, name) for o in distinct]), dtype)

        return cls(
            set_of_sample,
            offsets,
            stacked("centers", (0, 3)),
            stacked("velocities", (0, 3)),
            stacked("soi_radii", (0,)),
            stacked("shape_ids", (0,), np.int64),
            np.array([o.grouped for o in distinct], dtype=np.bool_),
            int(counts.max()) if counts.size else 0,
        )


def replay_packed(
    kernel, terms: np.ndarray, q_all: np.ndarray, v_all: np.ndarray, sets, arrays: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """Runs a ``replay_kernels`` kernel on a run's samples and an evaluator's ``arrays``.

    Returns each sample's smallest g (+inf without obstacles) and active count.
    The obstacles' arrays go in read-only, as an ObstacleSet's do in a step:
    the kernels the replay shares with the step then have one type to
    compile for, not two.
    """
    smallest = np.full(q_all.shape[0], np.inf)
    count = np.zeros(q_all.shape[0], dtype=np.int64)
    kernel(
        terms,
        np.ascontiguousarray(q_all, dtype=float),
        np.ascontiguousarray(v_all, dtype=float),
        sets.set_of_sample,
        sets.offsets,
        _read_only(sets.centers),
        _read_only(sets.velocities),
        _read_only(sets.soi_radii),
        _read_only(sets.shape_ids),
        sets.grouped,
        *arrays,
        smallest,
        count,
    )
    return smallest, count


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only view of ``array``."""
    view = array.view()
    view.flags.writeable = False
    return view

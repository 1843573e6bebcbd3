"""numba kernels that evaluate a run's logged states after the run, one call for all samples.

The metrics replay each logged sample through the constraint evaluation (the
smallest g and the number of active pairs, as a controller would count them).
One Python call a sample costs ~25 µs in dispatch, obstacle look-ups and the
rows handed out; these loops call the per-step kernels themselves, sample
after sample, on the same arrays, so they give exactly what the per-sample
calls give.

The samples' obstacles come as ``sets``: the distinct obstacle sets of the
run, concatenated (``offsets[j]:offsets[j + 1]`` are set j's rows), and
``set_of_sample[i]`` the set of sample i (-1: no obstacle, nothing written).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from oac_drake.core.compiled.chain_kernels import chain_poses
from oac_drake.core.compiled.constraint_kernels import evaluate_chain
from oac_drake.core.compiled.segment_kernels import evaluate_segments


@njit(cache=True)
def replay_chain(
    terms,
    q_all,
    v_all,
    set_of_sample,
    offsets,
    centers,
    velocities,
    soi_radii,
    shape_ids,
    grouped,
    prismatic,
    settings,
    frames,
    segment_link,
    scratch,
    indices,
    rows,
    smallest_out,
    count_out,
):
    """The chain evaluator's smallest g and active count at every sample.

    Args:
        terms: the chain's constant terms (``SerialChainKinematics.terms``).
        q_all: (T, n) joint values, chain order, C-contiguous.
        v_all: (T, n) joint rates, chain order, C-contiguous.
        set_of_sample: (T,) each sample's obstacle set, -1 for none.
        offsets: (S + 1,) where each set's rows start, then the total.
        centers: (K, 3) the sets' centres, concatenated.
        velocities: (K, 3) their velocities.
        soi_radii: (K,) their SOI radii.
        shape_ids: (K,) their shapes.
        grouped: (S,) each set's ``ObstacleSet.grouped``.
        prismatic: the evaluator's (``CompiledEvaluator``) prismatic mask.
        settings: its settings.
        frames: its segment frames.
        segment_link: its segment links.
        scratch: its scratch, grown to the largest set.
        indices: its index scratch.
        rows: its row scratch.
        smallest_out: (T,) written: the smallest g of each sample with a set.
        count_out: (T,) written: the active pairs of each sample with a set.
    """
    n = q_all.shape[1]
    poses = np.empty((n + 1, 4, 4))
    for i in range(q_all.shape[0]):
        j = set_of_sample[i]
        if j < 0:
            continue
        lo, hi = offsets[j], offsets[j + 1]
        chain_poses(terms, q_all[i], poses)
        result = evaluate_chain(
            poses[:, :3, 3],
            poses[:-1, :3, 2],
            v_all[i],
            prismatic,
            centers[lo:hi],
            velocities[lo:hi],
            soi_radii[lo:hi],
            shape_ids[lo:hi],
            grouped[j],
            settings,
            frames,
            segment_link,
            scratch,
            indices,
            rows,
        )
        count_out[i] = result[1]
        smallest_out[i] = result[3]


@njit(cache=True)
def replay_segments(
    terms,
    q_all,
    v_all,
    set_of_sample,
    offsets,
    centers,
    velocities,
    soi_radii,
    shape_ids,
    grouped,
    prismatic,
    settings,
    layout,
    segment_link,
    ends,
    frames,
    scratch,
    indices,
    rows,
    smallest_out,
    count_out,
):
    """:func:`replay_chain` on link volumes (``CompiledSegmentEvaluator``'s arrays)."""
    n = q_all.shape[1]
    poses = np.empty((n + 1, 4, 4))
    for i in range(q_all.shape[0]):
        j = set_of_sample[i]
        if j < 0:
            continue
        lo, hi = offsets[j], offsets[j + 1]
        chain_poses(terms, q_all[i], poses)
        result = evaluate_segments(
            poses,
            v_all[i],
            prismatic,
            centers[lo:hi],
            velocities[lo:hi],
            soi_radii[lo:hi],
            shape_ids[lo:hi],
            grouped[j],
            settings,
            layout,
            segment_link,
            ends,
            frames,
            scratch,
            indices,
            rows,
        )
        count_out[i] = result[1]
        smallest_out[i] = result[3]

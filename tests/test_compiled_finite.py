"""The compiled FAULT checks against all_finite, and the speed check against its numpy twin."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from oac_drake.core.compiled.finite_kernels import (
    first_over_speed,
    inputs_finite,
    spans_finite,
    sum_finite,
)
from oac_drake.core.validation import all_finite
from oac_drake.systems.speed_report import numpy_first_over_speed

_SPOILERS = (np.nan, np.inf, -np.inf)


def _arrays(rng, rows: int, n: int):
    return (
        rng.normal(size=2 * n),
        rng.normal(size=9),
        rng.normal(size=rows),
        rng.normal(size=rows),
        rng.normal(size=(rows, n)),
    )


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    rows=st.integers(0, 4),
    spoiled=st.integers(-1, 4),
    spoiler=st.sampled_from(_SPOILERS),
)
def test_inputs_finite_matches_all_finite(seed, rows, spoiled, spoiler):
    rng = np.random.default_rng(seed)
    arrays = _arrays(rng, rows, 7)
    if spoiled >= 0 and arrays[spoiled].size:
        arrays[spoiled].flat[rng.integers(arrays[spoiled].size)] = spoiler
    assert inputs_finite(*arrays) == all_finite(*arrays)


def test_inputs_finite_rejects_each_kind_of_entry_in_each_array():
    rng = np.random.default_rng(0)
    assert inputs_finite(*_arrays(rng, 2, 7))
    for spoiled in range(5):
        for spoiler in _SPOILERS:
            arrays = _arrays(rng, 2, 7)
            arrays[spoiled].flat[-1] = spoiler
            assert not inputs_finite(*arrays), (spoiled, spoiler)


def test_inputs_finite_treats_an_overflowing_sum_as_all_finite_does():
    big = np.full(3, 1e308)
    empty = np.zeros(0)
    assert not inputs_finite(big, empty, empty, empty, np.zeros((0, 7)))
    with np.errstate(over="ignore"):
        assert not all_finite(big)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    cuts=st.lists(st.integers(0, 40), min_size=2, max_size=6),
    spoiled=st.integers(-1, 39),
    spoiler=st.sampled_from(_SPOILERS),
)
def test_spans_finite_matches_all_finite_on_the_slices(seed, cuts, spoiled, spoiler):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=40)
    if spoiled >= 0:
        x[spoiled] = spoiler
    bounds = sorted(cuts)
    spans = np.array(list(zip(bounds[:-1], bounds[1:])), dtype=np.int64).reshape(-1, 2)
    expected = all_finite(*[x[start:stop] for start, stop in spans]) if len(spans) else True
    assert spans_finite(x, spans) == expected


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    size=st.integers(0, 30),
    spoiled=st.integers(-1, 29),
    spoiler=st.sampled_from(_SPOILERS),
)
def test_sum_finite_matches_all_finite(seed, size, spoiled, spoiler):
    """The QP solution's check: a NaN or infinity anywhere, or a sum past 1e308, fails."""
    values = np.random.default_rng(seed).normal(size=size)
    if 0 <= spoiled < size:
        values[spoiled] = spoiler
    assert sum_finite(values) == all_finite(values)


def test_sum_finite_treats_an_overflowing_sum_as_non_finite():
    assert not sum_finite(np.full(3, 1e308))
    assert sum_finite(np.zeros(0))


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 9), unlimited=st.integers(-1, 8))
def test_first_over_speed_matches_the_numpy_check(seed, n, unlimited):
    """Rates about their limits, in a shuffled state order, one joint perhaps without a limit."""
    rng = np.random.default_rng(seed)
    limits = rng.uniform(0.5, 3.0, size=n)
    if unlimited < n:
        limits[unlimited] = np.inf
    rates = (n + rng.permutation(n)).astype(np.int64)
    state = rng.normal(size=2 * n)
    state[rates] = rng.choice([-1.0, 1.0], size=n) * limits * rng.uniform(0.0, 1.3, size=n)
    expected = numpy_first_over_speed(state, rates, limits)
    assert first_over_speed(state, rates, limits) == expected
    over = np.abs(state[rates]) > limits
    assert expected == (int(np.argmax(over)) if over.any() else -1)


def test_first_over_speed_is_strict_at_the_limit():
    limits, rates = np.array([1.0, 2.0]), np.array([2, 3], dtype=np.int64)
    assert first_over_speed(np.array([0.0, 0.0, -1.0, 2.0]), rates, limits) == -1
    assert first_over_speed(np.array([0.0, 0.0, -1.0, np.nextafter(2.0, 3.0)]), rates, limits) == 1

"""Sustained fast torque oscillation: a loop past its discrete stability bound.

A sampled damper too stiff for its period, or a torque that acts a period
late (docs/method.md, "A period of delay"), does not make the torque drift
or saturate at once: it makes one mode of the arm ring, at a frequency of
the order of a tenth to a half of the control rate (172 Hz at 1 kHz on the
shipped arm), and the ring grows until something limits it. The torque-rate
metrics show that as a large rate, but a single sharp event (a row swapping
in, a joint braked) and measurement noise do as well. This module tells the
ring apart after a run, so that the run can name it, its joint and its time.

The test, per joint: the torque is cut into windows of :data:`WINDOW`
samples, each less its straight line (the slow part of the torque), and
the power spectra of :data:`AVERAGED` windows in a row are averaged (Welch's
method). A block rings when, of its power at or above
:data:`LOWEST_FRACTION` of the sample rate, :data:`NARROW_SHARE` lies in
three neighbouring frequency bins (a broadband torque, as measurement noise
makes, spreads over all of them), those bins stand :data:`PROMINENCE` times
above the spectrum's median and not on a slope falling from its slow part
(a drift, a decaying transient), and the oscillation they stand for is
larger than :data:`FLOOR_SHARE` of the joint's effort limit. An episode
lasts while the envelope of the torque about the ring's frequency stays
above that floor, at least :data:`WINDOW` samples (docs/method.md, "Telling
a ring from a sharp event").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: Samples per window, the step between windows, and the windows averaged.
WINDOW, HOP, AVERAGED = 64, 32, 3
#: The share of the power above the lowest frequency that makes a block one ring.
NARROW_SHARE = 0.5
#: How far the band must stand above three times the median bin of the fast power.
PROMINENCE = 20.0
#: The lowest ring frequency, as a fraction of the sample rate.
LOWEST_FRACTION = 0.1
#: The smallest amplitude that counts, as a share of the joint's effort limit
#: (a joint without one: of its largest torque in the run).
FLOOR_SHARE = 0.005


class TorqueOscillation(NamedTuple):
    """One joint's torque ringing over [start, end] [s]."""

    joint: int  # the torques' column (actuation order)
    start: float
    end: float
    frequency: float  # [Hz]
    amplitude: float  # [N m], the largest window's


def amplitude_floors(torques: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """(n,) the smallest amplitude [N m] that counts, per joint (inf: the joint never moved)."""
    limits = np.asarray(limits, dtype=float)
    largest = np.abs(torques).max(axis=0, initial=0.0)
    scale = np.where(np.isfinite(limits), limits, largest)
    return np.where(scale > 0.0, FLOOR_SHARE * scale, np.inf)


def torque_oscillations(
    times: np.ndarray, torques: np.ndarray, limits: np.ndarray
) -> list[TorqueOscillation] | None:
    """The episodes of sustained fast torque oscillation in a run, by joint then time.

    None (not looked for) when the samples are too few for one block or not
    evenly spaced: a frequency needs a sample rate. An empty list: no ring.

    Args:
        times: (T,) sample times [s].
        torques: (T, n) the torques at those samples [N m].
        limits: (n,) the joints' effort limits (inf: none).
    """
    times, torques = np.asarray(times, dtype=float), np.asarray(torques, dtype=float)
    if times.size < WINDOW + 2 or torques.ndim != 2:
        return None
    dt = np.diff(times)
    if not (dt[0] > 0.0 and np.allclose(dt, dt[0], rtol=1e-6, atol=0.0)):
        return None
    period = float(dt[0])
    windows = np.lib.stride_tricks.sliding_window_view(torques, WINDOW, axis=0)[::HOP]
    if windows.shape[0] < AVERAGED:
        return None
    # Each window less its straight line: the slow part of the torque, whose
    # leak through the taper into the fast bins is then far below any floor.
    ramp = np.arange(WINDOW) - 0.5 * (WINDOW - 1)
    slope = windows @ ramp / (ramp @ ramp)
    windows = windows - windows.mean(axis=-1, keepdims=True) - slope[..., None] * ramp
    power = np.abs(np.fft.rfft(windows * np.hanning(WINDOW), axis=-1)) ** 2  # (w, n, bins)
    power[..., 1:-1] *= 2.0  # one-sided: each inner bin stands for two; the Nyquist bin for one
    # Welch: each block the mean of AVERAGED windows in a row.
    cumulative = np.cumsum(power, axis=0)
    blocks = cumulative[AVERAGED - 1 :].copy()
    blocks[1:] -= cumulative[:-AVERAGED]
    frequencies = np.fft.rfftfreq(WINDOW, period)
    high = frequencies >= LOWEST_FRACTION / period
    fast = np.where(high, blocks, 0.0)  # a slow torque's leak must not count in the band
    band = fast.copy()
    band[..., 1:] += fast[..., :-1]
    band[..., :-1] += fast[..., 1:]
    peak = band.argmax(axis=-1)  # (blocks, n)
    peak_power = np.take_along_axis(band, peak[..., None], axis=-1)[..., 0]
    high_power = fast.sum(axis=-1)
    share = peak_power / np.where(high_power > 0.0, high_power, np.inf)
    # A line stands out of its spectrum; a noise's or a decaying transient's
    # power is spread over bins whose median is not far below their largest.
    floor = 3.0 * np.median(blocks[..., high], axis=-1)
    prominence = peak_power / np.where(floor > 0.0, floor, np.inf)
    # A spectrum falling from the slow part of the torque (a drift, a decaying
    # transient) has more power four bins below its peak than at it (beyond
    # the taper's main lobe): those bins are read from the whole spectrum,
    # below the band's edge too, so that a ring in the band's first bins counts.
    whole = blocks.copy()
    whole[..., 1:] += blocks[..., :-1]
    whole[..., :-1] += blocks[..., 1:]
    below = np.take_along_axis(whole, np.maximum(peak - 4, 1)[..., None], axis=-1)[..., 0]
    # The line's frequency and power from the whole spectrum about the peak: a
    # ring at the band's edge has part of its power just below it.
    near = np.clip(peak[..., None] + np.arange(-2, 3), 0, frequencies.size - 1)
    weights = np.take_along_axis(blocks, near, axis=-1)
    frequency = (frequencies[near] * weights).sum(axis=-1) / np.maximum(
        weights.sum(axis=-1), 1e-300
    )
    line_power = np.take_along_axis(whole, near[..., 1:4], axis=-1).max(axis=-1)
    # The ring's part of the windows' mean square, and its amplitude: a sine
    # of amplitude a has a mean square of a^2 / 2, the alternation at the
    # Nyquist frequency one of a^2. The taper keeps the ratios between bins,
    # so the power's share is the mean square's.
    total = blocks[..., 1:].sum(axis=-1)
    mean_square = np.lib.stride_tricks.sliding_window_view(
        np.mean(windows**2, axis=-1), AVERAGED, axis=0
    ).mean(axis=-1)  # (blocks, n)
    ring_square = mean_square * line_power / np.where(total > 0.0, total, np.inf)
    # A line at the Nyquist frequency peaks in its last bin, the band just below.
    nyquist = (peak >= frequencies.size - 2) & (blocks[..., -1] >= blocks[..., -2])
    amplitude = np.sqrt(np.where(nyquist, 1.0, 2.0) * ring_square)
    floors = amplitude_floors(torques, limits)
    ringing = (
        (share >= NARROW_SHARE)
        & (prominence >= PROMINENCE)
        & (peak_power > below)
        & (frequency >= LOWEST_FRACTION / period)  # a slower line leaks into the band's edge
        & (amplitude > floors)
    )  # (blocks, n)
    episodes = []
    span = (AVERAGED - 1) * HOP + WINDOW - 1  # the samples a block covers, less one
    for joint in range(torques.shape[1]):
        edges = np.diff(np.concatenate([[0], ringing[:, joint].astype(np.int8), [0]]))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        for first, stop in zip(starts, stops, strict=True):
            loudest = first + int(np.argmax(amplitude[first:stop, joint]))
            end = min(int(stop - 1) * HOP + span, times.size - 1)
            line = float(frequency[loudest, joint])
            for begin, finish in _ringing_spans(
                torques[:, joint], int(first) * HOP, end, line, period, floors[joint]
            ):
                episodes.append(
                    TorqueOscillation(
                        joint,
                        float(times[begin]),
                        float(times[finish]),
                        line,
                        float(amplitude[loudest, joint]),
                    )
                )
    return episodes


def _ringing_spans(
    torque: np.ndarray, begin: int, end: int, frequency: float, period: float, floor: float
) -> list[tuple[int, int]]:
    """The sample spans in [begin, end] where the ring's envelope is above ``floor``.

    The blocks say that a ring is there and at what frequency, but not for how
    long within their 128 samples: a short burst that dominates a block makes
    the whole block ring. The envelope of the torque band-passed about the
    line (two bins either side, forwards and backwards, so in phase) does
    say; spans shorter than :data:`WINDOW` samples are left out.
    """
    from scipy.signal import butter, hilbert, sosfiltfilt

    rate = 1.0 / period
    width = 2.0 * rate / WINDOW  # two bins
    low, high = max(frequency - width, 0.5 * width), frequency + width
    pad = WINDOW
    start, stop = max(begin - pad, 0), min(end + pad + 1, torque.size)
    piece = torque[start:stop] - np.mean(torque[start:stop])
    if high >= 0.49 * rate:
        sos = butter(2, low, btype="highpass", fs=rate, output="sos")
    else:
        sos = butter(2, (low, high), btype="bandpass", fs=rate, output="sos")
    envelope = np.abs(hilbert(sosfiltfilt(sos, piece)))[begin - start : end - start + 1]
    above = np.concatenate([[0], (envelope > floor).astype(np.int8), [0]])
    edges = np.diff(above)
    rises, falls = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [
        (begin + int(rise), begin + int(fall) - 1)
        for rise, fall in zip(rises, falls, strict=True)
        if fall - rise >= WINDOW
    ]


def oscillating_seconds(episodes: list[TorqueOscillation]) -> float:
    """The time [s] during which at least one joint rang (overlaps counted once)."""
    spans = sorted((e.start, e.end) for e in episodes)
    total, reach = 0.0, -np.inf
    for start, end in spans:
        if end > reach:
            total += end - max(start, reach)
            reach = end
    return total


def oscillation_report(episodes: list[TorqueOscillation], names: list[str] | None = None) -> str:
    """One line for a run's log: the longest episode, and how many there were."""
    longest = max(episodes, key=lambda e: e.end - e.start)
    joint = names[longest.joint] if names else f"joint {longest.joint}"
    others = f"; {len(episodes) - 1} more episodes" if len(episodes) > 1 else ""
    return (
        f"the torque of {joint} rang at {longest.frequency:.0f} Hz (up to "
        f"{longest.amplitude:.3g} N m) from t = {longest.start:.3f} to {longest.end:.3f} s"
        f"{others}: a mode of the loop is unstable or barely damped at its sample rate "
        "(a damping too stiff for the period, a torque acting a period late, or noise on "
        'such a mode: docs/method.md, "A period of delay")'
    )

"""A run's time grid: its length, the plant's time step and the control period, checked."""

from __future__ import annotations

from oac_drake.errors import ScenarioError

#: The most simulation steps a run may take (duration over the finer of the
#: plant's time step and the control period): about 10-30 minutes of compute.
MAX_STEPS = 1_000_000


def check_run_length(duration: float, time_step: float, control_period: float) -> None:
    """Refuses a run of more than :data:`MAX_STEPS` steps, or one its control period does not fit.

    The control period must fit the run, and be no shorter than the time
    step: the plant's state changes once a time step: a faster controller would
    step again on a state it has seen, and what it differences over its
    period (the QP's barrier drift) would be wrong.

    Raises:
        ScenarioError: naming the fields, the step count and the limit.
    """
    if control_period > duration:
        raise ScenarioError(
            f"field 'control_period' ({control_period:g} s) is longer than the run "
            f"({duration:g} s); the controller would never step"
        )
    steps = duration / min(time_step, control_period)
    if steps > MAX_STEPS:
        raise ScenarioError(
            f"fields 'duration' ({duration:g} s), 'time_step' ({time_step:g} s) and "
            f"'control_period' ({control_period:g} s) make {steps:.3g} steps; "
            f"at most {MAX_STEPS} are allowed"
        )
    if control_period < time_step:
        raise ScenarioError(
            f"field 'control_period' ({control_period:g} s) is shorter than 'time_step' "
            f"({time_step:g} s); it must be >= time_step"
        )

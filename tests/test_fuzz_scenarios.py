"""Property-based fuzzing of the scenario loader and of a simulated run.

Random mutations of the built-in scenarios (wrong types, NaN and inf, huge and
tiny numbers, missing and extra keys, nesting, corrupted bytes) must end in a
clear ScenarioError/InvalidInputError (or another OacDrakeError), or in a run
whose metrics are finite: never another exception, never a hang.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oac_drake.errors import OacDrakeError
from oac_drake.scenarios.scenario import builtin_scenarios, load_scenario, scenario_from_dict

#: Simulated time of a fuzzed run [s]: enough for a few dozen control steps.
RUN_TIME = 0.05
#: Wall-clock bound of one case [s]: a case over it is a hang.
CASE_TIME = 60

SIMULATED: list[str] = []  # runs that passed validation (for a look with -s)
BUILTINS = {name: load_scenario(name).to_dict() for name in builtin_scenarios()}
TOP_KEYS = sorted(next(iter(BUILTINS.values())))
OBSTACLE_KEYS = ["center", "radius", "soi_radius", "velocity", "appear_time", "vanish_time"]

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1e-300, 1e-9, 1e300, -0.0, 2**63, 10**400]),
)
leaves = st.one_of(numbers, st.none(), st.booleans(), st.text(max_size=12), st.binary(max_size=8))
values = st.recursive(
    leaves,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=12,
)


HARSH = ["set", "scale", "delete", "extra", "nest"]
#: Mostly mild changes, so that many scenarios pass validation and run.
MILD = ["perturb"] * 6 + ["delete"] * 2 + HARSH


@st.composite
def mutated(draw, actions=HARSH, most=3):
    """A built-in scenario's data with one to ``most`` mutations from ``actions``."""
    data = yaml.safe_load(yaml.safe_dump(BUILTINS[draw(st.sampled_from(sorted(BUILTINS)))]))
    for _ in range(draw(st.integers(1, most))):
        target = data
        keys = TOP_KEYS
        if data.get("obstacles") and isinstance(data["obstacles"], list) and draw(st.booleans()):
            index = draw(st.integers(0, len(data["obstacles"]) - 1))
            if isinstance(data["obstacles"][index], dict):
                target, keys = data["obstacles"][index], OBSTACLE_KEYS
        key = draw(st.sampled_from(keys))
        action = draw(st.sampled_from(actions))
        if action == "perturb" and isinstance(target.get(key), (int, float, list)):
            target[key] = _scale(target[key], draw(st.floats(0.5, 2.0)))
        elif action == "set":
            target[key] = draw(values)
        elif action == "scale" and isinstance(target.get(key), (int, float, list)):
            factor = draw(st.sampled_from([1e-12, 1e-3, -1.0, 10.0, 1e6, 1e300, math.nan]))
            target[key] = _scale(target[key], factor)
        elif action == "delete":
            target.pop(key, None)
        elif action == "extra":
            target[draw(st.text(min_size=1, max_size=8))] = draw(values)
        else:
            target[key] = [[target.get(key)]]
    return data


def _scale(value, factor):
    if isinstance(value, list):
        return [_scale(v, factor) for v in value]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value
    try:
        return value * factor
    except OverflowError:  # an int beyond any float: already as bad as it gets
        return value


@contextlib.contextmanager
def time_bound(seconds: int):
    """Fails a case that runs longer than ``seconds`` (a hang)."""

    def expire(signum, frame):
        raise TimeoutError(f"case ran longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _dump(data) -> bytes | None:
    try:
        return yaml.safe_dump(data, allow_unicode=True).encode()
    except (yaml.YAMLError, ValueError, OverflowError):  # values YAML cannot write
        return None


@settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    data=mutated(),
    corruption=st.lists(st.tuples(st.integers(0, 10**6), st.binary(max_size=3)), max_size=2),
)
def test_loader_fails_clearly_or_loads(tmp_path, data, corruption):
    text = _dump(data)
    if text is None:
        return
    for position, chunk in corruption:
        position %= len(text) + 1
        text = text[:position] + chunk + text[position + len(chunk) :]
    path = tmp_path / "fuzzed.yaml"
    path.write_bytes(text)
    with time_bound(CASE_TIME):
        try:
            load_scenario(path)
        except OacDrakeError as error:
            assert len(str(error)) < 1000


@settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    data=mutated(MILD, most=2), controller=st.sampled_from(["adaptive", "none", "qp", "potential"])
)
def test_simulate_fails_clearly_or_measures_finitely(data, controller):
    from oac_drake.simulation import run_scenario

    with time_bound(CASE_TIME):
        try:
            scenario = scenario_from_dict(data)
            result = run_scenario(scenario, controller, duration=min(scenario.duration, RUN_TIME))
        except OacDrakeError as error:
            assert len(str(error)) < 1000
            return
    SIMULATED.append(controller)
    if os.environ.get("FUZZ_LOG"):
        with open(os.environ["FUZZ_LOG"], "a") as log:
            log.write(f"{controller} {result.metrics['status']}\n")
    for key, value in result.metrics.items():
        if isinstance(value, float):
            assert math.isfinite(value), (key, value)

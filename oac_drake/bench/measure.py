"""The bench's measurements: each one a step cost or a real-time factor.

Everything is measured in the same process and run, with warm-up, so the
ratios (to the plant's own step, and to Drake's DiffIK controller) compare
like with like on whatever machine runs it.
"""

from __future__ import annotations

import os
import time
import tracemalloc
from collections.abc import Callable
from functools import partial

import numpy as np

from oac_drake.core.obstacles import ObstacleSet

OBSTACLE_COUNTS = (1, 10, 100, 1_000, 10_000)


def _stats(samples_ns) -> tuple[float, float]:
    samples = np.asarray(samples_ns, dtype=float) / 1e3
    return float(np.median(samples)), float(np.percentile(samples, 99))


_START_POSE = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0])


def _held_arm(torque_source):
    """A simulator of the arm's 1 ms plant driven by ``torque_source(gravity)``.

    ``torque_source`` gets the gravity torque of the start pose (which holds
    the arm there) and returns the system whose output 0 actuates the arm; its
    input 0, if it has one, is connected to the arm's state.
    """
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from oac_drake.model.arm import add_arm

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance, _ = add_arm(plant)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, _START_POSE)
    source = builder.AddSystem(torque_source(-plant.CalcGravityGeneralizedForces(context)))
    if source.num_input_ports():
        builder.Connect(plant.get_state_output_port(instance), source.get_input_port(0))
    builder.Connect(source.get_output_port(0), plant.get_actuation_input_port(instance))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), _START_POSE)
    simulator.Initialize()
    return simulator


def held_plant():
    """A simulator of the arm's 1 ms plant alone, held at its start pose by a constant torque."""
    from pydrake.systems.primitives import ConstantVectorSource

    return _held_arm(ConstantVectorSource)


def plant_step(steps: int) -> dict:
    """One 1 ms step of the arm's discrete plant with constant actuation: median and p99 [µs].

    Each step is its own ``AdvanceTo`` call here; the plant's real-time
    factor, a single call over many steps as the loops are run, is taken in
    :func:`controller_runs`' rotation.
    """
    simulator = held_plant()
    dt = 0.001
    samples = []
    for i in range(steps + 50):
        start = time.perf_counter_ns()
        simulator.AdvanceTo((i + 1) * dt)
        if i >= 50:
            samples.append(time.perf_counter_ns() - start)
    median, p99 = _stats(samples)
    return {"median_us": median, "p99_us": p99}


def idle_loop():
    """A simulator of the plant closed by a Python LeafSystem that does nothing.

    The system reads the state and writes a constant torque every 1 ms, as a
    controller would, and computes nothing: the cost of a Python control loop
    in Drake before any control law, the floor under every controller here.
    """
    from pydrake.systems.framework import LeafSystem

    class IdleController(LeafSystem):
        def __init__(self, torque):
            super().__init__()
            self._torque = torque
            self._state = self.DeclareVectorInputPort("state", 2 * torque.size)
            index = self.DeclareDiscreteState(torque)
            self.DeclarePeriodicDiscreteUpdateEvent(0.001, 0.0, self._update)
            self.DeclareStateOutputPort("actuation", index)

        def _update(self, context, discrete_state):
            self._state.Eval(context)
            discrete_state.set_value(0, self._torque)

    simulator = _held_arm(IdleController)
    simulator.AdvanceTo(0.05)  # warm-up
    return simulator


class StructureFloor:
    """The plant closed by two idle Python LeafSystems wired as the `adaptive` loop is.

    A rows system computes an abstract value from the state (nothing in it);
    a controller with a 1 ms update reads the state, a constant reference
    and those rows, and writes a packed state, the torque group (a state
    output port, as the controllers' is) and a status group. Its update is
    timed as the controllers' steps are. Together they are what the loop's
    design costs before any arithmetic: the floor under the `adaptive`
    targets. Calling it is one turn of :func:`controller_runs`' rotation
    (a real-time factor); ``step_medians_us`` keeps each turn's median step.
    """

    def __init__(self, span: float):
        self._span = span
        self.step_medians_us: list[float] = []
        self._simulator, self._times = _structure_floor_loop()

    def __call__(self) -> float:
        self._times.clear()
        rtf = _best_rtf(self._simulator, self._span)
        self.step_medians_us.append(float(np.median(self._times)) / 1e3)
        return rtf


def _structure_floor_loop():
    from pydrake.common.value import Value
    from pydrake.systems.framework import DiagramBuilder, LeafSystem
    from pydrake.systems.primitives import ConstantVectorSource

    times: list[int] = []

    class IdleRows(LeafSystem):
        def __init__(self, n: int):
            super().__init__()
            self._state = self.DeclareVectorInputPort("state", 2 * n)
            ticket = {self.input_port_ticket(self._state.get_index())}
            self.DeclareAbstractOutputPort(
                "rows", lambda: Value[object](None), self._calc, prerequisites_of_calc=ticket
            )

        def _calc(self, context, output):
            output.set_value((self._state.Eval(context), 0))

    class IdleController(LeafSystem):
        def __init__(self, torque):
            super().__init__()
            n = torque.size
            self._torque = torque
            self._state = self.DeclareVectorInputPort("state", 2 * n)
            self._reference = self.DeclareVectorInputPort("ee_reference", 9)
            self._rows = self.DeclareAbstractInputPort("rows", Value[object](None))
            self._packed = int(self.DeclareDiscreteState(6 * n))
            actuation = self.DeclareDiscreteState(torque)
            self._actuation = int(actuation)
            self._status = int(self.DeclareDiscreteState(2))
            self.DeclarePeriodicDiscreteUpdateEvent(0.001, 0.0, self._update)
            self.DeclareStateOutputPort("actuation", actuation)

        def _update(self, context, discrete_state):
            start = time.perf_counter_ns()
            x = discrete_state.get_mutable_value(self._packed)
            self._state.Eval(context)
            self._reference.Eval(context)
            self._rows.Eval(context)
            n = self._torque.size
            x[:n] = self._torque
            discrete_state.set_value(self._actuation, x[:n])
            discrete_state.set_value(self._status, x[n : n + 2])
            times.append(time.perf_counter_ns() - start)

    def controller_with_rows(torque):
        builder = DiagramBuilder()
        n = torque.size
        controller = builder.AddSystem(IdleController(torque))
        rows = builder.AddSystem(IdleRows(n))
        reference = builder.AddSystem(ConstantVectorSource(np.zeros(9)))  # type: ignore[arg-type]  # pydrake stub
        state = builder.ExportInput(rows.get_input_port(0), "state")
        builder.ConnectInput(state, controller.get_input_port(0))
        builder.Connect(reference.get_output_port(0), controller.get_input_port(1))
        builder.Connect(rows.get_output_port(0), controller.get_input_port(2))
        builder.ExportOutput(controller.get_output_port(0), "actuation")
        return builder.Build()

    simulator = _held_arm(controller_with_rows)
    simulator.AdvanceTo(0.05)  # warm-up
    return simulator, times


def lean_loop_rtf(scenario, controller: str, duration: float) -> float:
    """Real-time factor of the loop alone (no clearance monitor, no loggers)."""
    from pydrake.systems.analysis import Simulator

    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram

    built = build_scenario_diagram(scenario, controller, monitors=False)
    simulator = Simulator(built.diagram)
    built.set_initial_state(simulator.get_mutable_context())
    simulator.Initialize()
    return _best_rtf(simulator, duration)


#: Loops the elbow_sphere rows do not take, each through a system of its own:
#: (key, what, scenario name, changes to it).
PATH_LOOPS: tuple[tuple[str, str, str, dict[str, float]], ...] = (
    (
        "noise",
        "elbow_sphere with measurement noise (`NoisyMeasurement`)",
        "elbow_sphere",
        {"position_noise": 0.002, "velocity_noise": 0.02},
    ),
    (
        "scene",
        "table_and_bin, obstacles read from SceneGraph (`SceneGraphObstacles`)",
        "table_and_bin",
        {},
    ),
    ("pose", "pose_elbow, the full pose (m = 6) and its orientation reference", "pose_elbow", {}),
)


def path_loop_turns(duration: float) -> dict[str, Callable[[], float]]:
    """A turn for each of :data:`PATH_LOOPS`: the `adaptive` loop alone's real-time factor.

    For :func:`controller_runs`' ``others``, keyed ``path:KEY``.
    """
    from oac_drake.scenarios.scenario import load_scenario

    turns: dict[str, Callable[[], float]] = {}
    for key, _what, name, changes in PATH_LOOPS:
        scenario = load_scenario(name).replace(**changes)
        turns[f"path:{key}"] = partial(lean_loop_rtf, scenario, "adaptive", duration)
    return turns


def best_rtf_turn(simulator, span: float) -> Callable[[], float]:
    """A turn that advances ``simulator`` by ``span`` [s] and gives the real-time factor."""
    return partial(_best_rtf, simulator, span)


def python_systems(controller: str) -> list[str]:
    """Names of the Python LeafSystems in the lean ``elbow_sphere`` loop of ``controller``."""
    from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
    from oac_drake.scenarios.scenario import load_scenario

    built = build_scenario_diagram(load_scenario("elbow_sphere"), controller, monitors=False)
    return [
        system.get_name()
        for system in built.diagram.GetSystems()
        if not type(system).__module__.startswith("pydrake")
    ]


def _best_rtf(simulator, span: float, repeats: int = 1) -> float:
    """The best real-time factor of ``repeats`` single AdvanceTo calls of ``span`` [s]."""
    best = 0.0
    for _ in range(repeats):
        begin = simulator.get_context().get_time()
        wall = time.perf_counter()
        simulator.AdvanceTo(begin + span)
        best = max(best, span / (time.perf_counter() - wall))
    return best


def controller_runs(
    controllers: list[str],
    duration: float,
    repeats: int = 1,
    others: dict[str, Callable[[], float]] | None = None,
) -> tuple[dict, dict[str, float]]:
    """Closed loop on elbow_sphere: each controller's own step cost and the RTF.

    The RTF is given twice: for the loop alone (what a deployed diagram runs)
    and for the measured run: the whole of ``run_scenario`` (what ``simulate``,
    ``compare`` and ``sweep`` pay per run: the build, the loop with its
    loggers, and the metrics, clearances included, measured after it). Each figure is the best of
    ``repeats`` runs (lowest median, highest RTF), the controllers taking turns:
    on a shared machine the other runs measure the neighbours' load as well.

    ``others`` (name: a callable giving one real-time factor; the plant
    alone, the idle loop, the other loops) take their turns in the same
    rotation, once a repeat: a ratio of two figures is then of runs made
    under the same spells of the machine, not minutes apart. Their best come
    back as the second value.
    """
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    scenario = load_scenario("elbow_sphere")
    for name in controllers:
        run_scenario(scenario, name, duration=0.05)  # warm-up: imports, first solves
    others = others or {}
    # Round-robin, so that a slow spell of the machine falls on every
    # controller's runs alike rather than on one controller's.
    runs: dict[str, list] = {name: [] for name in controllers}
    lean: dict[str, list] = {name: [] for name in controllers}
    measured: dict[str, list] = {name: [] for name in controllers}
    best_others = {name: 0.0 for name in others}
    for _ in range(repeats):
        for name, turn in others.items():
            best_others[name] = max(best_others[name], turn())
        for name in controllers:
            wall = time.perf_counter()
            runs[name].append(run_scenario(scenario, name, duration=duration).metrics)
            measured[name].append(duration / (time.perf_counter() - wall))
            lean[name].append(lean_loop_rtf(scenario, name, duration))
    results = {}
    for name in controllers:
        best = min(runs[name], key=lambda m: m["controller_step_us_median"])
        results[name] = {
            "median_us": best["controller_step_us_median"],
            "p99_us": best["controller_step_us_p99"],
            "real_time_factor": max(measured[name]),
            "lean_real_time_factor": max(lean[name]),
            "solver_us_median": best.get("solver_us_median"),
        }
    return results, best_others


def scattered_obstacles(k: int, seed: int = 0, moving: bool = False) -> ObstacleSet:
    """K spheres scattered in a 2.4 m x 2.4 m x 1.5 m box around the arm."""
    rng = np.random.default_rng(seed)
    centers = rng.uniform([-1.2, -1.2, 0.0], [1.2, 1.2, 1.5], size=(k, 3))
    velocities = rng.normal(scale=0.2, size=(k, 3)) if moving else None
    return ObstacleSet(centers, velocities, rng.uniform(0.05, 0.15, size=k))


def constraint_module(counts, samples: int, moving: bool) -> dict:
    """The ObstacleConstraintSystem's evaluation for k obstacles, through its Drake port.

    The evaluation is the kinematics, critical points, active set and rows.

    For moving obstacles each sample also moves the ObstacleSet, as the
    obstacle source does every step.
    """
    from pydrake.common.value import Value
    from pydrake.multibody.plant import MultibodyPlant

    from oac_drake.diagrams.constraint_wiring import PRUNE_MARGIN
    from oac_drake.model.arm import add_arm
    from oac_drake.systems.obstacle_constraint_system import ObstacleConstraintSystem

    plant = MultibodyPlant(0.001)
    _, arm = add_arm(plant)
    assert arm is not None  # a finalized plant: add_arm describes the chain
    system = ObstacleConstraintSystem(
        arm, max_rows=4, overload_policy="closest", prune_margin=PRUNE_MARGIN
    )
    context = system.CreateDefaultContext()
    port = system.get_active_constraints_output_port()
    state = np.concatenate([[0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0], np.zeros(7)])
    results = {}
    for k in counts:
        obstacles = scattered_obstacles(k, moving=moving)
        system.get_obstacles_input_port().FixValue(context, Value[object](obstacles))
        times = []
        for i in range(samples + 20):
            state[0] = 1e-4 * i  # a new state: the cache must recompute
            start = time.perf_counter_ns()
            if moving:
                t = 1e-3 * i
                current = obstacles.moved(obstacles.centers + t * obstacles.velocities)
                system.get_obstacles_input_port().FixValue(context, Value[object](current))
            system.get_state_input_port().FixValue(context, state)
            port.Eval(context)
            if i >= 20:
                times.append(time.perf_counter_ns() - start)
        median, p99 = _stats(times)
        results[k] = {"median_us": median, "p99_us": p99}
    return results


def peak_memory_10k() -> float:
    """Peak Python-allocated memory [MB] of evaluating 10,000 obstacles."""
    from oac_drake.core.evaluation import evaluate_constraints

    chain = np.array(
        [
            [0, 0, 0.1575],
            [0, 0, 0.36],
            [0.12, 0, 0.53],
            [0.24, 0, 0.71],
            [0.4, 0, 0.63],
            [0.6, 0, 0.54],
            [0.62, 0, 0.46],
            [0.63, 0, 0.42],
        ]
    )
    axes = np.tile([0.0, 0.0, 1.0], (7, 1))
    obstacles = scattered_obstacles(10_000)
    tracemalloc.start()
    for _ in range(5):
        evaluate_constraints(chain, axes, np.zeros(7), obstacles, 4, "closest", prune_margin=0.1)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 1e6


_FIRST_RUN = """
import time
start = time.perf_counter()
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario
run_scenario(load_scenario("elbow_sphere"), "adaptive", duration=0.01)
print(time.perf_counter() - start)
"""


def first_run_seconds() -> dict[str, float]:
    """Import and first 10 ms closed loop (elbow_sphere, adaptive) in a new process [s].

    Three processes: the numba kernels with an empty cache (they compile, and
    write the cache), the same with that cache warm (they load), and the numpy
    path (no kernels), so the compile cost is the difference to the last.
    """
    import subprocess
    import sys
    import tempfile

    results = {}
    with tempfile.TemporaryDirectory(prefix="oac-numba-cache-") as cache:
        runs = (("numba_empty_cache", "numba"), ("numba_warm_cache", "numba"), ("numpy", "numpy"))
        for name, kernels in runs:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache, OAC_DRAKE_KERNELS=kernels)
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_RUN],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            results[name] = float(out.stdout.strip().splitlines()[-1])
    return results

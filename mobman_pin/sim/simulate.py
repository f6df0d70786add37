"""Closed-loop simulation of a scenario (paper Sec. 4): a controller at ``1/dt`` with zero-order
hold, on any plant, recorded step by step."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any, NamedTuple

import numpy as np

from ..control.controller import Controller
from ..errors import ConfigError, EngineNotice, SimulationError
from ..model.robot import MobileManipulator
from ..progress import Progress
from ..validation import parse_enum, require_methods
from .assembly import build_controller, initial_state, plant_robot, scenario_robot, torque_limits
from .compiled_loops import IdealLoopPlant, limited_run, mujoco_loop_plant, rolled_run
from .configs import PlantKind
from .engine import (
    Engine,
    EngineFallbackWarning,
    FastController,
    FastPlant,
    UntraceableError,
    default_engine,
    load_program,
    parameter_vector,
)
from .engine.compiler import failed_compiles, find_compiler, wait_first_libraries
from .engine.first_run import POLL_EVERY, RestartRun, aside, wait_prepared
from .engine.limited_loop import not_compiled_because
from .engine.loading import fallback_warning, load_seconds, new_structure, structure_of
from .engine.rolled import floor_wrenches
from .perturbations import PerturbedPlant
from .plant import Plant, make_plant
from .result import SimulationResult
from .run_recording import REFUSED, attach_partial, signal_sizes, to_result, torque_failure
from .scenario import Scenario
from .step_record import StepRecord

__all__ = ["RunPath", "RunPlan", "plan_run", "simulate"]

_PLANT_METHODS = ("reset", "step", "state")


def _check_plant(plant: object) -> Plant:
    require_methods(
        plant, _PLANT_METHODS, "plant", "the Plant protocol (reset(q, dz), step(tau, dt), state())"
    )
    return plant  # type: ignore[return-value]


def _plant_state(plant: Plant, robot: MobileManipulator) -> tuple[np.ndarray, np.ndarray]:
    """``plant.state()`` checked: ``(q, ż)`` of the robot's shapes (ConfigError naming the plant)."""
    state = plant.state()
    try:
        q, dz = state
        ok = np.shape(q) == (robot.nq,) and np.shape(dz) == (robot.h,)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        got = (
            f"shapes {np.shape(state[0])} and {np.shape(state[1])}"
            if isinstance(state, (tuple, list)) and len(state) == 2
            else type(state).__name__
        )
        raise ConfigError(
            f"plant {type(plant).__name__}.state() must return (q, dz) of shapes ({robot.nq},) and "
            f"({robot.h},) for {robot.name!r}; it returned {got}"
        )
    return q, dz


def simulate(
    scenario: Scenario,
    *,
    robot: MobileManipulator | None = None,
    plant: Plant | None = None,
    controller: Controller | None = None,
    progress: bool = False,
    engine: Engine | str | None = None,
) -> SimulationResult:
    """Run a scenario: the controller at ``1/dt`` with zero-order hold on a plant, recorded.

    Args:
        scenario: What to simulate (:func:`mobman_pin.paper_scenario`).
        robot: The robot to use instead of the one the scenario names (e.g. a custom URDF); the
            controller's model and the default plant use it.
        plant: Any object with the :class:`~mobman_pin.sim.plant.Plant` protocol (default: the
            plant the scenario names, the ideal one).
        controller: A controller to use instead of :func:`mobman_pin.build_controller`'s (for
            example with a part of your own).
        progress: Show a progress bar (tqdm) on standard error.
        engine: :class:`~mobman_pin.sim.engine.Engine` (or its name); ``None``: the environment
            variable ``MOBMAN_PIN_ENGINE`` if set, else ``"fast"`` (the
            step traced from the controller's parts and compiled to C, or run on CasADi's VM
            without a compiler), ``"compiled"``, ``"vm"``, or ``"reference"`` (Pinocchio and
            NumPy, the oracle). A part the fast engine cannot trace makes ``"fast"`` fall back to
            the reference with an :class:`~mobman_pin.sim.engine.EngineFallbackWarning` naming it
            (``"compiled"`` and ``"vm"`` raise instead). A structure ``"fast"`` has never traced
            runs its first run on the reference while a child process traces and compiles it,
            and starts over on the VM or the compiled step where that would end sooner
            (:mod:`~mobman_pin.sim.engine.first_run`). On the ideal plant (or MuJoCo's:
            :mod:`~mobman_pin.sim.mujoco_loop`), compiled, the ``qp`` mechanism with its
            joint ranges, velocities, self-collision and traction, ``scale`` or no limiter,
            and the disturbance observer run inside one compiled loop
            (:mod:`~mobman_pin.sim.engine.limited_loop`); any other limiter (or plant) is a Python
            call between the compiled command and the plant.

    Returns:
        The recorded :class:`SimulationResult`.

    Raises:
        SimulationError: If the state or the torque becomes non-finite (the message names the time).
        ConfigError: If the scenario does not fit the robot, or ``plant`` lacks a protocol method.
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            f"simulate() takes a Scenario (see mobman_pin.paper_scenario), got {type(scenario).__name__}"
        )
    engine = default_engine() if engine is None else parse_enum(Engine, engine, "engine")
    try:
        return _simulate(scenario, robot, plant, controller, progress, engine)
    except RestartRun:  # a new structure's first run, on a faster engine (first_run)
        return _simulate(scenario, robot, plant, controller, progress, engine)


def _simulate(scenario, robot, plant, controller, progress: bool, engine: Engine) -> SimulationResult:
    """:func:`simulate`, its engine parsed."""
    given = (robot, controller)  # as the caller gave them (a new structure's child runs them so)
    if controller is not None:
        if not isinstance(controller, Controller):
            raise ConfigError(
                f"controller must be a Controller (build_controller), got {type(controller).__name__}"
            )
        robot = controller.robot if robot is None else robot
    if plant is not None and (scenario.plant.payload is not None or scenario.plant.mass_scale != 1.0):
        raise ConfigError(
            "plant_payload and plant_mass_scale make the scenario's own plant; a plant given to "
            "simulate() carries what it was built with (build it on robot.with_payload(...))"
        )
    plant_model = plant_robot(scenario, robot)
    robot = scenario_robot(scenario, robot)
    exact = plant_model is robot  # the plant is the controller's model
    lim = torque_limits(scenario, robot)
    q, dz = initial_state(scenario, robot)
    if controller is None:
        controller = build_controller(scenario, robot)
    controller.reset()
    plan = plan_run(scenario, plant, controller, engine, exact)
    loaded = p_plant = None
    watcher = None  # a new structure's child (first_run): this run on the reference meanwhile
    if engine is Engine.FAST and plant is None:
        wait_prepared(run_structure(scenario, controller, plan, exact))  # compiled ahead (sim.prepare)
        key = new_structure(controller, scenario.plant.substeps)
        if key is not None:
            watcher = aside(key, lambda: _trace_job(scenario, *given, key))
            if watcher is not None:
                _notice(
                    key,
                    f"{scenario.label}: a structure new to this machine runs on the reference "
                    "while a child process compiles it (seconds to a minute); the run starts over "
                    "compiled once that is cheaper, and the next runs are compiled",
                )
    if engine is not Engine.REFERENCE and watcher is None:
        in_loop = plan.path is RunPath.LOOP
        try:
            loaded = load_program(
                controller,
                scenario.plant.substeps,
                engine,
                plan.path is not RunPath.ROLLED,
                compile_limiter=in_loop,
                plant_own=in_loop and not exact and not plan.on_mujoco,
            )
        except UntraceableError as exc:
            if engine is not Engine.FAST:
                raise
            fallback_warning(exc)
            plan = plan.in_python(str(exc))
    if loaded is not None and loaded.backend is Engine.VM and engine is Engine.FAST and find_compiler():
        _notice(
            structure_of(controller, scenario.plant.substeps),
            f"{scenario.label}: runs on CasADi's VM "
            "while its library compiles in the background (no child could be forked here: a thread "
            "is running); the next runs are compiled",
        )
    if loaded is not None and plan.refused:  # a limit (or observer) that cannot be compiled
        warnings.warn(
            f"{plan.why}; the limiter runs in Python between the compiled command and the plant "
            "(slower per step)",
            EngineFallbackWarning,
            stacklevel=3,
        )
    if loaded is not None:
        p = parameter_vector(loaded.program, controller, scenario.dt)
        if plan.path is RunPath.ROLLED:
            return rolled_run(scenario, robot, controller, loaded, p, q, dz, lim, progress)
        p_plant = p if exact else parameter_vector(loaded.program, controller, scenario.dt, plant_model)
        if plan.path is RunPath.LOOP and loaded.roll is None:
            plan = plan.in_python(f"the {loaded.backend.value} backend has no compiled loop")
        if plan.path is RunPath.LOOP:
            if plan.on_mujoco:  # None: MuJoCo's C step did not compile (fast: warned, MuJoCo's Python loop)
                loop_plant = mujoco_loop_plant(scenario, plant_model, loaded, engine)
            else:
                observed = controller.observer is not None
                loop_plant = IdealLoopPlant(plant_model, loaded, p_plant, exact, observed)
            if loop_plant is not None:
                start = (loop_plant, q, dz, lim, progress)
                return limited_run(scenario, robot, controller, loaded, p, *start)
            plan = plan.in_python("MuJoCo's C step did not compile")
        if plant is None and scenario.plant.kind is PlantKind.IDEAL:
            plant = FastPlant(plant_model, loaded, p_plant)
        controller = FastController(controller, loaded, p)  # type: ignore[assignment]
    plant = make_plant(scenario, plant_model) if plant is None else plant
    if scenario.plant.perturbed:
        plant = PerturbedPlant(plant, scenario.plant, robot.joint_rate_map)
    run = _PythonRun(scenario, robot, controller, _check_plant(plant), loaded, p_plant, lim, progress)
    return _python_loop(run, q, dz, watcher, exact, plan.why)


def run_structure(scenario: Scenario, controller: Controller, plan: RunPlan, exact: bool) -> tuple | None:
    """What the library of a run depends on: its controller's structure
    (:func:`~mobman_pin.sim.engine.loading.structure_of`) and how the run is carried out (its
    path, MuJoCo's step, whether the plant is the model); ``None``: not compiled."""
    key = structure_of(controller, scenario.plant.substeps)
    return None if key is None else (key, plan.path, plan.on_mujoco, exact)


def planned_structure(scenario: Scenario) -> tuple[tuple | None, Controller]:
    """:func:`run_structure` of a run of ``scenario`` on ``engine="fast"`` as :func:`simulate` would
    plan it, and its controller."""
    plant_model = plant_robot(scenario, None)
    robot = scenario_robot(scenario, None)
    controller = build_controller(scenario, robot)
    exact = plant_model is robot
    plan = plan_run(scenario, None, controller, Engine.FAST, exact)
    return run_structure(scenario, controller, plan, exact), controller


_NOTICED: set = set()


def _notice(key: tuple | None, text: str) -> None:
    """Say once per structure and process that a run of ``fast`` is not compiled, and why."""
    if key not in _NOTICED:
        _NOTICED.add(key)
        warnings.warn(text, EngineNotice, stacklevel=4)


class RunPath(str, Enum):
    """How a run's steps are carried out (:func:`plan_run`)."""

    #: the whole loop in compiled calls (no limiter, no observer, the ideal plant that is the model)
    ROLLED = "rolled"
    #: the limiter, the observer and the plant inside the compiled loop (engine.limited)
    LOOP = "loop"
    PYTHON = "python"  #: Python between the controller and the plant, step by step


@dataclass(frozen=True)
class RunPlan:
    """How a run is carried out, decided once, and why (:func:`plan_run`).

    Attributes:
        path: The :class:`RunPath`.
        why: Why the run is not in the compiled loop (``""``: it is, or the reference was asked
            for); recorded as ``result.engine_note``.
        on_mujoco: MuJoCo's C step in the compiled loop, in place of the ideal plant.
        refused: The limiter (or observer) could not be compiled (a warning says so, once).
    """

    path: RunPath
    why: str = ""
    on_mujoco: bool = False
    refused: bool = False

    def in_python(self, why: str) -> RunPlan:
        """The plan on the Python path, for ``why`` (what the engine found when it loaded the run)."""
        return replace(self, path=RunPath.PYTHON, why=why)


def plan_run(scenario: Scenario, plant, controller: Controller, engine: Engine, exact: bool) -> RunPlan:
    """The path of a run of ``scenario`` with ``controller`` on ``plant`` (``None``: the scenario's)
    and ``engine``, and why; ``exact``: the plant is the controller's model. On the reference
    engine nothing is compiled, so no limit is traced and no reason recorded."""
    ideal = plant is None and scenario.plant.kind is PlantKind.IDEAL
    perturbed = scenario.plant.perturbed
    alone = ideal and not perturbed  # nothing but the controller and an ideal plant
    if alone and exact and controller.limiter is None and controller.observer is None:
        return RunPlan(RunPath.ROLLED)
    if engine is Engine.REFERENCE:
        return RunPlan(RunPath.PYTHON)
    on_mujoco = plant is None and scenario.plant.kind is PlantKind.MUJOCO and not perturbed
    why = _why_python(plant, perturbed, alone or on_mujoco)
    if why is not None:
        return RunPlan(RunPath.PYTHON, why)
    refused = not_compiled_because(controller)
    if refused is not None:
        return RunPlan(RunPath.PYTHON, refused, refused=True)
    return RunPlan(RunPath.LOOP, on_mujoco=on_mujoco)


def _why_python(plant, perturbed: bool, loop_plant: bool) -> str | None:
    """Why the run's plant cannot run inside the compiled loop (``None``: it can)."""
    if plant is not None:
        return f"the plant is a {type(plant).__name__} given to simulate()"
    if perturbed:
        return "the plant is perturbed (a measurement the controller does not see exactly)"
    if not loop_plant:
        return "the plant has no C step"
    return None


class _PythonRun(NamedTuple):
    """What the Python loop runs: the scenario, the controller's robot, the controller (a
    FastController on the compiled command), the plant, the loaded program (``None``: the
    reference) and the plant's parameters, the torque limits and whether to show progress."""

    scenario: Scenario
    robot: MobileManipulator
    controller: Any
    plant: Plant
    loaded: Any
    p_plant: np.ndarray | None
    lim: np.ndarray
    progress: bool


def _python_loop(run: _PythonRun, q, dz, watcher, exact: bool, why: str) -> SimulationResult:
    """The run with Python between the controller and the plant, step by step: the reference
    engine, any plant given to :func:`simulate` or perturbed, a limiter the loop does not compile
    (on the compiled command and plant), and a new structure's first run (``watcher``: its child,
    :mod:`~mobman_pin.sim.engine.first_run`); ``exact``: the plant is the controller's model;
    ``why``: why the run is not in the compiled loop (recorded as ``result.engine_note``)."""
    scenario, robot, controller, plant, loaded, p_plant, lim, progress = run
    plant.reset(q, dz)
    _plant_state(plant, robot)
    diagnose = getattr(plant, "diagnostics", None)
    diagnose = diagnose if callable(diagnose) else None
    # optional: the plant reuses the prediction (only where the prediction is the plant's own)
    predicted = getattr(plant, "step_predicted", None) if exact and controller.observer is None else None
    predicted = predicted if callable(predicted) else None
    true_state = getattr(plant, "true_state", None)  # a perturbed plant: record what happened

    n = scenario.n_steps + 1
    dt = scenario.dt
    t_arr = dt * np.arange(n)
    rec: StepRecord | None = None
    bad_torque = torque_failure(getattr(controller, "numeric", None))
    bar = Progress(n, scenario.label, "step", enabled=progress)
    start = time.perf_counter()
    # Divergence is detected below and reported with its time; numpy's overflow warnings on
    # the way there would only add noise.
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            if diagnose is not None:
                first_diag = diagnose()
            for i in range(n):
                t = float(t_arr[i])
                try:
                    out = controller.step(t, q, dz)
                except REFUSED as exc:
                    raise SimulationError.controller_failed(t, exc) from exc
                tau = out.tau
                if not math.isfinite(float(tau.sum())):
                    raise bad_torque(t, q, dz)
                if rec is None:
                    rec = StepRecord(n, signal_sizes(robot, len(out.ee)))
                    rec.engine = (
                        Engine.REFERENCE.value if loaded is None else f"{loaded.backend.value}+python"
                    )
                    rec.engine_note = why
                    if diagnose is not None:
                        rec.record_diagnostics(first_diag)
                rec.record_step(i, *(true_state() if true_state is not None else (q, dz)), out, controller)
                if i == n - 1:
                    break
                try:
                    if predicted is not None:
                        predicted(tau, dt, out.ddz)
                    else:
                        plant.step(tau, dt)
                except np.linalg.LinAlgError as exc:
                    raise SimulationError.plant_failed(t, exc) from exc
                q, dz = _plant_state(plant, robot)
                if diagnose is not None:
                    rec.record_diagnostics(diagnose())
                if not math.isfinite(float(q.sum() + dz.sum())):
                    raise SimulationError.non_finite_state(t + dt, i + 1, n - 1)
                if i % 500 == 499:
                    bar.update(500)
                if watcher is not None and i % POLL_EVERY == POLL_EVERY - 1:
                    watcher.check(i + 1, n, time.perf_counter() - start)
            bar.update(n - bar.n)
    except SimulationError as err:
        attach_partial(err, scenario, robot, controller.reference, rec, lim, start)
        raise
    finally:
        bar.close()
    wall = time.perf_counter() - start
    assert rec is not None
    if watcher is not None:
        watcher.poll()
        watcher.warn_untraceable()
    if true_state is not None:
        _true_task(rec, robot, controller, t_arr)
    if loaded is not None and loaded.ground is not None and "ground_forces" not in rec.diagnostics:
        rec.floor_wrench = floor_wrenches(loaded, rec.q, rec.dz, rec.tau, p_plant)  # the plant's floor
    return to_result(scenario, robot, controller.reference, rec, t_arr, lim, wall)


#: Steps of the short runs a new structure's child measures each backend on.
TRIAL_STEPS = 200


def _trace_job(scenario: Scenario, robot, controller, key: tuple):
    """The work of a new structure's child (:class:`~mobman_pin.sim.engine.first_run.BackgroundTrace`):
    trace the structure on a short run of ``scenario`` (which keeps its program on disk and
    compiles its library), and report each backend's estimate of the whole run."""
    n = scenario.n_steps + 1
    k = min(scenario.n_steps, TRIAL_STEPS)
    short = scenario.replace(duration=k * scenario.dt)

    def trial() -> tuple[str, float]:  # the whole run's estimate [s]: setup + the steps scaled
        start = time.perf_counter()
        try:
            r = _simulate(short, robot, None, controller, False, Engine.FAST)
        except SimulationError:
            return "reference", math.inf
        setup = time.perf_counter() - start - r.wall_time
        return r.engine, setup + r.wall_time * n / (k + 1)

    def job(send) -> None:
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            backend, vm_cost = trial()  # traced here, kept on disk, its compile started (quick, then full)
        if backend == Engine.REFERENCE.value:  # a part it cannot trace, or a run that failed
            fell = [w for w in said if issubclass(w.category, EngineFallbackWarning)]
            if fell:
                send(kind="untraceable", text=str(fell[0].message))
            return
        load = load_seconds(key)
        compiles = wait_first_libraries()  # the quick library (the VM is no choice while it compiles)
        for failed in failed_compiles():
            send(kind="failed", text=str(failed.error))
            send(kind="ready", backend=backend, cost=load + vm_cost)
            return
        if compiles or find_compiler() is not None:
            backend, cost = trial()
        else:  # no compiler: the VM is the fast engine
            cost = vm_cost
        send(kind="ready", backend=backend, cost=load + cost)
        send(kind="optional")  # what is left (the optimized library) is no one's wait

    return job


def _true_task(rec: StepRecord, robot: MobileManipulator, controller, t_arr: np.ndarray) -> None:
    """The hand's task coordinates and error of the true motion (the recorded state), where the
    controller saw a perturbed measurement of it."""
    c = getattr(controller, "numeric", controller)  # the fast engine's wraps the numeric one
    for i in range(rec.n):
        ct = robot.control_terms(rec.q[i], rec.dz[i], c.task_dim)
        rec.ee[i], rec.ee_error[i] = c.task_error(c.reference.task_at(float(t_arr[i]))[0], ct.x_ee, ct.R_ee)

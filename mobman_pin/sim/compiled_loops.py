"""The runs whose loop is compiled (:mod:`mobman_pin.sim.engine`): the rolled step (no limiter, on
the ideal plant that is the model) and the compiled limited loop (the limiter, the observer and
the plant in C: the ideal plant, or MuJoCo's C step); a step the loop defers runs in Python."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from ..errors import SimulationError
from .engine import CompileError, Engine, EngineFallbackWarning, FastController, FastPlant, roll
from .engine.limited_loop import carried_vector, restore_carried, roll_limited
from .engine.rolled import floor_wrenches
from .plant import make_plant
from .result import SimulationResult
from .run_recording import recording, signal_sizes, to_result, torque_failure
from .step_record import StepRecord

__all__ = ["IdealLoopPlant", "LoopPlant", "limited_run", "mujoco_loop_plant", "rolled_run"]


def rolled_run(scenario, robot, controller, loaded, p, q, dz, lim, progress) -> SimulationResult:
    """The run without a limiter on the ideal plant: the whole loop in compiled calls."""
    n = scenario.n_steps + 1
    t_arr = scenario.dt * np.arange(n)
    rec = StepRecord(n, signal_sizes(robot, loaded.program.m))
    rec.engine = loaded.backend.value
    if "floor_wrench" in loaded.program.row.slots:
        rec.floor_wrench = np.empty((n, 6))
    with recording(scenario, robot, controller.reference, rec, lim, progress) as run:
        x0 = np.concatenate([q, dz, [0.0], p])
        roll(loaded, x0, n, scenario.dt, rec, run.bar.update, torque_failure(controller))
    return to_result(scenario, robot, controller.reference, rec, t_arr, lim, run.wall)


class LoopPlant(Protocol):
    """The plant of the compiled limited loop, as :func:`limited_run` uses it
    (:class:`IdealLoopPlant`, :class:`~mobman_pin.sim.mujoco_loop.MujocoLoopPlant`)."""

    #: What it records besides the state, by name (a property on MuJoCo's).
    diagnostics: dict
    #: The error of a failed C step (the loop stopped with ``PLANT_FAILED``), or ``None`` for a
    #: plant whose C step cannot fail.
    error: Callable[[], SimulationError] | None

    def start(self, q: np.ndarray, dz: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Reset to ``(q, ż)``; the loop's first state ``[q, ż, 0, p]``."""
        ...

    def advance(self, q: np.ndarray, dz: np.ndarray, out: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The state after a step the loop deferred to Python, under ``out.tau``."""
        ...

    def floor_wrench(self, rec: Any) -> np.ndarray | None:
        """The floor's wrench at each recorded step, or ``None`` (the plant recorded its own)."""
        ...


class IdealLoopPlant:
    """The ideal plant of the compiled limited loop (its RK4 compiled in; a plant that is not the
    controller's model: its own parameters), and a deferred step's in Python."""

    #: Its C step (the RK4) has no failure of its own: a non-finite state is the loop's BAD_STATE.
    error = None

    def __init__(self, plant_model, loaded, p_plant, exact: bool, observed: bool) -> None:
        self._plant, self._predicted = FastPlant(plant_model, loaded, p_plant), exact and not observed
        self._loaded, self._p = loaded, p_plant
        if not exact:
            loaded.roll.set_plant(p_plant)
        #: What the plant records besides the state (none).
        self.diagnostics: dict = {}

    def start(self, q, dz, p) -> np.ndarray:
        return np.concatenate([q, dz, [0.0], p])

    def advance(self, q, dz, out, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The state after a deferred step."""
        self._plant.reset(q, dz)
        if self._predicted:
            self._plant.step_predicted(out.tau, dt, out.ddz)
        else:  # the plant's own z̈ (the prediction holds the estimate, or another model)
            self._plant.step(out.tau, dt)
        return self._plant.state()

    def floor_wrench(self, rec) -> np.ndarray:
        return floor_wrenches(self._loaded, rec.q, rec.dz, rec.tau, self._p)


def mujoco_loop_plant(scenario, plant_model, loaded, engine: Engine):
    """MuJoCo's C step for the loop, or None if it cannot be compiled on ``engine="fast"``
    (warned; the run keeps MuJoCo's Python loop)."""
    from .mujoco_loop import MujocoLoopPlant, mujoco_library

    try:
        library = mujoco_library()
    except CompileError as exc:
        if engine is not Engine.FAST:
            raise
        warnings.warn(f"{exc}; MuJoCo runs in its Python loop", EngineFallbackWarning, stacklevel=3)
        return None
    plant = make_plant(scenario, plant_model)
    return MujocoLoopPlant(plant, loaded, scenario.dt, scenario.n_steps + 1, library)


def limited_run(
    scenario, robot, controller, loaded, p, loop_plant: LoopPlant, q, dz, lim, progress
) -> SimulationResult:
    """The run with a compiled limiter (:mod:`~mobman_pin.sim.engine.limited_loop`) on the loop's
    plant (the ideal one, or MuJoCo's in C): the loop in compiled calls, a step it defers in
    Python (the numeric limiter)."""
    n = scenario.n_steps + 1
    dt = scenario.dt
    t_arr = dt * np.arange(n)
    rec = StepRecord(n, signal_sizes(robot, controller.task_dim))
    rec.engine = loaded.backend.value
    fast = FastController(controller, loaded, p)
    nq, h = robot.nq, robot.h
    obs0 = carried_vector(controller, q, dz, dt)
    bad_torque = torque_failure(controller)

    def python_step(i: int, x: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qi, dzi = x[:nq], x[nq : nq + h]
        restore_carried(controller, obs)
        out = fast.step(float(t_arr[i]), qi, dzi)
        if not math.isfinite(float(out.tau.sum())):
            raise bad_torque(float(t_arr[i]), qi, dzi)
        rec.record_step(i, qi, dzi, out, controller)
        obs = carried_vector(controller, qi, dzi, dt)
        if i == n - 1:
            return x, obs
        qn, dzn = loop_plant.advance(qi, dzi, out, dt)
        if not math.isfinite(float(qn.sum() + dzn.sum())):
            raise SimulationError.non_finite_state(t_arr[i] + dt, i + 1, n - 1)
        return np.concatenate([qn, dzn, [i + 1.0], x[nq + h + 1 :]]), obs

    def loop_bad_torque(t: float, qi: np.ndarray, dzi: np.ndarray, obs: np.ndarray) -> SimulationError:
        restore_carried(controller, obs)  # the loop's observer state at that step
        return bad_torque(t, qi, dzi)

    with recording(scenario, robot, controller.reference, rec, lim, progress) as run:
        try:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                x0 = loop_plant.start(q, dz, p)
                obs = roll_limited(
                    loaded, x0, obs0, n, dt, rec, run.bar.update, python_step, loop_plant.error,
                    loop_bad_torque,
                )  # fmt: skip
        finally:  # (a failed run's partial result has them too)
            rec.diagnostics.update(loop_plant.diagnostics)
    restore_carried(controller, obs)
    if loaded.ground is not None and "ground_forces" not in rec.diagnostics:
        rec.floor_wrench = loop_plant.floor_wrench(rec)
    return to_result(scenario, robot, controller.reference, rec, t_arr, lim, run.wall)

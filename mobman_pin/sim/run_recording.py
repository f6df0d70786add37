"""A run's recording around its loop, whichever loop it is: the progress bar and the wall time,
the partial result a failed run's error carries, the result, and the error of a step whose
torque is not finite."""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

from ..control.controller import Controller
from ..errors import InputError, SimulationError
from ..model.robot import MobileManipulator
from ..progress import Progress
from .result import SimulationResult

__all__ = ["REFUSED", "Run", "attach_partial", "recording", "signal_sizes", "to_result", "torque_failure"]

#: What a controller's step raises where its own check refuses the state (a task Jacobian without
#: rank, a non-finite fuzzy input, a singular matrix): the run stops with a SimulationError.
REFUSED = (InputError, np.linalg.LinAlgError)


def torque_failure(numeric: Controller | None):
    """``(t, q, ż) → SimulationError`` for a step whose torque is not finite. The traced step
    cannot raise: where the numeric controller's own check refuses a state, it gives a
    non-finite torque. So that step is run again on ``numeric`` (the traced step's numeric
    controller; ``None``: the step that failed was the numeric one's), and its check's error is
    the run's — the reference engine's error (its numbers to rounding); else the non-finite
    torque's."""

    def error(t: float, q: np.ndarray, dz: np.ndarray) -> SimulationError:
        if numeric is not None:
            try:
                with np.errstate(all="ignore"):
                    numeric.step(t, np.array(q, dtype=float), np.array(dz, dtype=float))
            except REFUSED as exc:
                return SimulationError.controller_failed(t, exc)
        return SimulationError.non_finite_torque(t)

    return error


class Run:
    """A recorded run in progress: its progress bar, and its wall time once it has ended."""

    def __init__(self, bar: Progress) -> None:
        self.bar, self.wall = bar, math.nan


@contextlib.contextmanager
def recording(scenario, robot, reference, rec, lim, progress):
    """A run's progress bar and wall time; a SimulationError gets the run up to its last step."""
    run = Run(Progress(rec.q.shape[0], scenario.label, "step", enabled=progress))
    start = time.perf_counter()
    try:
        yield run
    except SimulationError as err:
        attach_partial(err, scenario, robot, reference, rec, lim, start)
        raise
    finally:
        run.bar.close()
        run.wall = time.perf_counter() - start


def attach_partial(err: SimulationError, scenario, robot, reference, rec, lim, start: float) -> None:
    """Give a diverged run's error the result up to its last finite step (``err.result``), its
    scenario's duration cut to that step; none if it stopped before its second step."""
    if rec is None or rec.n < 2 or err.result is not None:
        return
    k = rec.n
    cut = rec.cut(k)
    cut.floor_wrench = None if rec.floor_wrench is None else rec.floor_wrench[:k]
    short = scenario.replace(duration=(k - 1) * scenario.dt)
    t = scenario.dt * np.arange(k)
    err.result = to_result(short, robot, reference, cut, t, lim, time.perf_counter() - start)


def signal_sizes(robot: MobileManipulator, m: int) -> dict[str, int]:
    """The sizes of a run's signals (:data:`~mobman_pin.sim.step_record.STEP_SIGNALS`)."""
    return {"nq": robot.nq, "h": robot.h, "n_act": robot.n_act, "m": m}


def to_result(scenario, robot, reference, rec, t_arr, lim, wall) -> SimulationResult:
    """The :class:`SimulationResult` of a recorded run (``rec``, a StepRecord) over ``t_arr``."""
    return SimulationResult(
        t=t_arr,
        **rec.arrays(),
        ee_desired=np.asarray(reference.task(t_arr).x, dtype=float),
        platform_error=np.asarray(reference.platform_path(t_arr), dtype=float) - rec.q[:, :2],
        tau_limits=lim,
        scenario=scenario,
        wall_time=wall,
        robot_source=robot.source,
        diagnostics={k: v if isinstance(v, np.ndarray) else np.stack(v) for k, v in rec.diagnostics.items()},
        floor_wrench=rec.floor_wrench,
        robot=robot,
        engine=rec.engine,
        engine_note=rec.engine_note,
    )

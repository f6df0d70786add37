"""The metrics of a finished run, as sweep tables and the reproduction report them."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..model.robot import MobileManipulator
from ..sim.result import RUN_METRICS, SimulationResult

__all__ = ["METRIC_COLUMNS", "STUDY_METRICS", "constraint_drift", "result_metrics"]


def constraint_drift(result: SimulationResult, robot: MobileManipulator | None = None) -> dict[str, float]:
    """How far the recorded motion is from the nonholonomic constraints ``A(q) q̇ = 0`` (eq. 2).

    Two measures:

    * ``constraint_drift`` [m/s]: ``max_i ‖A(q_i) q̇_i‖`` with ``q̇_i`` the second-order central
      differences of the recorded ``q`` (second-order one-sided at both ends). The ideal plant
      integrates ``q̇ = S(q) ż`` with ``A S = 0``, so the continuous motion has no drift; this
      measures the slip of the *discrete* trajectory, and includes the finite-difference error
      ``O(dt² ‖q⃛‖)`` — it is an upper bound on the integrator's slip, small when both are.
    * ``heading_drift`` [rad]: ``max_i |(φ_i − B₃·θ_w,i) − (φ_0 − B₃·θ_w,0)|``. The heading
      row of the constraints, ``φ̇ = B₃ · (θ̇_R, θ̇_L)``, is integrable, so this is an exact
      position-level invariant: RK4 keeps it to round-off, and anything more is a bug (or slip).

    Args:
        result: A simulation result.
        robot: Its robot (for the wheel geometry); by default the result's own.

    Returns:
        ``{"constraint_drift": ..., "heading_drift": ...}`` (NaN for a run of one sample).
    """
    robot = result.resolve_robot() if robot is None else robot
    g = robot.geometry
    q = np.asarray(result.q, dtype=float)
    n = q.shape[0]
    if n < 2:
        return {"constraint_drift": math.nan, "heading_drift": math.nan}
    dt = float(result.t[1] - result.t[0])
    dq = np.gradient(q, dt, axis=0, edge_order=2 if n >= 3 else 1)
    residual = np.einsum("nij,nj->ni", g.constraint_matrix(q[:, 2], robot.n_arm), dq)
    # φ̇ from the wheel rates θ̇ = W ż_base: the third row of B W⁺ (B on a differential drive, whose
    # W is the identity; W⁺'s on mecanum wheels, whose B is)
    row = (g.body_twist_map() @ np.linalg.pinv(g.wheel_rate_map()))[2]
    invariant = q[:, 2] - q[:, 3 : 3 + robot.n_wheels] @ row
    return {
        "constraint_drift": float(np.linalg.norm(residual, axis=1).max()),
        "heading_drift": float(np.abs(invariant - invariant[0]).max()),
    }


def _tau_limit(bound) -> Callable[[SimulationResult, MobileManipulator | None], float]:
    return lambda result, robot: float(bound(np.asarray(result.tau_limits, dtype=float)))


#: What a sweep's table adds to a run's own metrics (:data:`~mobman_pin.sim.result.RUN_METRICS`):
#: name → its value of ``(result, robot)``.
STUDY_METRICS: dict[str, Callable[[SimulationResult, MobileManipulator | None], float]] = {
    "constraint_drift": lambda result, robot: constraint_drift(result, robot)["constraint_drift"],
    "heading_drift": lambda result, robot: constraint_drift(result, robot)["heading_drift"],
    "tau_limit_min": _tau_limit(np.min),
    "tau_limit_max": _tau_limit(np.max),
}

#: Metric columns of a sweep table, in order (NaN where a failed run has no value): the run's own
#: metrics, then the study's.
METRIC_COLUMNS: tuple[str, ...] = (*RUN_METRICS, *STUDY_METRICS)


def result_metrics(result: SimulationResult, robot: MobileManipulator | None = None) -> dict[str, float]:
    """The metric columns of one finished run (:data:`METRIC_COLUMNS`).

    ``wall_time`` is the simulation loop's time [s] as recorded in the result.
    """
    metrics = result.metrics()
    return metrics | {name: float(value(result, robot)) for name, value in STUDY_METRICS.items()}

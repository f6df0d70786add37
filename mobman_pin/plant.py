"""The plant: the reduced dynamics of eq. 6 integrated with classical RK4.

State ``(q, ż)`` with ``q̇ = S(q) ż`` (eq. 3) and ``z̈ = M⁻¹ (τ − C − G)`` (eq. 6); the torque
is held constant over the step (zero-order hold of the controller's output).

The plant's accelerations come from Pinocchio's KKT constrained dynamics on the unreduced
model (``pin.forwardDynamics`` with the constraint Jacobian), not from the reduction the
controller uses: the two agree to rounding (tests/test_robot.py), the KKT call is one C++
call per stage, and the simulated "truth" does not share the controller's code path.
"""

from __future__ import annotations

import numpy as np

from .robot import MobileManipulator

__all__ = ["rk4_step"]


def _derivative(robot: MobileManipulator, q: np.ndarray, dz: np.ndarray, tau: np.ndarray):
    return robot._qdot(q, dz), robot._constrained_acceleration(q, dz, tau)


def rk4_step(
    robot: MobileManipulator,
    q: np.ndarray,
    dz: np.ndarray,
    tau: np.ndarray,
    h: float,
    ddz0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of length ``h`` [s] from ``(q, ż)`` under the constant torque ``tau`` [N·m].

    Args:
        robot: The robot.
        q: Configuration (5 + n,).
        dz: Feasible velocity (h,) [rad/s].
        tau: Torques (h,) [N·m], held over the step.
        h: Step length [s].
        ddz0: ``z̈`` at ``(q, ż)`` if already known (the controller has M and C + G there):
            saves the first stage's CRBA and RNEA.

    Returns:
        ``(q, ż)`` at the end of the step.
    """
    if ddz0 is None:
        k1q, k1z = _derivative(robot, q, dz, tau)
    else:
        k1q, k1z = robot._qdot(q, dz), ddz0
    k2q, k2z = _derivative(robot, q + 0.5 * h * k1q, dz + 0.5 * h * k1z, tau)
    k3q, k3z = _derivative(robot, q + 0.5 * h * k2q, dz + 0.5 * h * k2z, tau)
    k4q, k4z = _derivative(robot, q + h * k3q, dz + h * k3z, tau)
    s = h / 6.0
    return q + s * (k1q + 2.0 * (k2q + k3q) + k4q), dz + s * (k1z + 2.0 * (k2z + k3z) + k4z)

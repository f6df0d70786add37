"""Plants: what the controller's torques act on. The :class:`Plant` protocol, and the ideal plant.

A plant holds the state ``(q, ż)`` in the package's coordinates and advances it under a torque
held over one control period (zero-order hold). :func:`mobman_pin.simulate` accepts any object
with the protocol's methods: recording, metrics, figures and animations do not depend on which.

:class:`IdealPlant` integrates the reduced dynamics of eq. 6 with classical RK4: ``q̇ = S(q) ż``
(eq. 3) and ``z̈ = M⁻¹ (τ − C − G)``, wheels that roll without slipping whatever force that takes.
Its accelerations come from Pinocchio's KKT constrained dynamics on the unreduced model
(``pin.forwardDynamics`` with the constraint Jacobian); the first stage of each step uses the
reduction ``M⁻¹ (τ − C − G)`` from CRBA and RNEA — the two agree to rounding
(tests/test_robot.py), and the first stage is then bit for bit the acceleration the controller
predicts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ..model.robot import MobileManipulator
from ..validation import integer
from .configs import PlantKind

if TYPE_CHECKING:
    from .scenario import Scenario

__all__ = ["IdealPlant", "Plant", "make_plant", "rk4_step"]


@runtime_checkable
class Plant(Protocol):
    """The plant protocol. Two methods are optional:

    - ``diagnostics() -> dict``: if a plant has it, it is called after :meth:`reset` and after
      every step, and each key is recorded as an array over time (``SimulationResult.diagnostics``);
    - ``step_predicted(tau, dt, ddz)``: if a plant has it, :func:`mobman_pin.simulate` calls it
      instead of :meth:`step`, with the controller's model-based accelerations ``ddz`` (h,) at the
      current state under ``tau`` — a plant integrating the same model may use them as its first
      stage (the ideal plant does: they are bit for bit what it would compute).
    """

    def reset(self, q: np.ndarray, dz: np.ndarray) -> None:
        """Start from ``q`` (5 + n,) and ``ż`` (h,) [rad/s]."""
        ...

    def step(self, tau: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` [s] under the torques ``tau`` (n_act,) [N·m], held constant."""
        ...

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The current ``(q, ż)`` in the package's coordinates."""
        ...


def _derivative(robot: MobileManipulator, q: np.ndarray, dz: np.ndarray, tau: np.ndarray):
    return robot.qdot(q, dz), robot.constrained_acceleration(q, dz, tau)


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
        ddz0: ``z̈`` at ``(q, ż)`` if already known (saves the first stage's KKT solve).

    Returns:
        ``(q, ż)`` at the end of the step.
    """
    if ddz0 is None:
        k1q, k1z = _derivative(robot, q, dz, tau)
    else:
        k1q, k1z = robot.qdot(q, dz), ddz0
    k2q, k2z = _derivative(robot, q + 0.5 * h * k1q, dz + 0.5 * h * k1z, tau)
    k3q, k3z = _derivative(robot, q + 0.5 * h * k2q, dz + 0.5 * h * k2z, tau)
    k4q, k4z = _derivative(robot, q + h * k3q, dz + h * k3z, tau)
    s = h / 6.0
    return q + s * (k1q + 2.0 * (k2q + k3q) + k4q), dz + s * (k1z + 2.0 * (k2z + k3z) + k4z)


class IdealPlant:
    """The reduced dynamics of eq. 6 integrated with RK4, ``substeps`` steps per control period.

    Args:
        robot: The robot.
        substeps: RK4 steps per call of :meth:`step`.
    """

    def __init__(self, robot: MobileManipulator, substeps: int = 1) -> None:
        self.robot = robot
        self.substeps = integer(substeps, "plant_substeps", 1)
        self._q = np.zeros(robot.nq)
        self._dz = np.zeros(robot.h)

    def reset(self, q: np.ndarray, dz: np.ndarray) -> None:
        """Start from ``(q, ż)``."""
        self._q = np.array(q, dtype=float)
        self._dz = np.array(dz, dtype=float)

    def step(self, tau: np.ndarray, dt: float) -> None:
        """``substeps`` RK4 steps of ``dt / substeps`` [s] under ``tau`` [N·m]."""
        M, CG = self.robot.mass_and_bias(self._q, self._dz)
        self.step_predicted(tau, dt, np.linalg.inv(M) @ (self.robot.generalized_force(tau) - CG))

    def step_predicted(self, tau: np.ndarray, dt: float, ddz: np.ndarray) -> None:
        """:meth:`step` with the first stage's ``z̈ = M⁻¹ (τ − C − G)`` at the current state given
        (the controller's prediction, which is the same number: it saves a CRBA, an RNEA and an
        inverse per control period)."""
        robot, q, dz = self.robot, self._q, self._dz
        h = dt / self.substeps
        for k in range(self.substeps):
            q, dz = rk4_step(robot, q, dz, tau, h, ddz if k == 0 else None)
        self._q, self._dz = q, dz

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The current ``(q, ż)``."""
        return self._q, self._dz


def make_plant(scenario: Scenario, robot: MobileManipulator) -> Plant:
    """The plant a scenario names (``scenario.plant.kind``) for ``robot``."""
    pc = scenario.plant
    if pc.kind is PlantKind.IDEAL:
        return IdealPlant(robot, pc.substeps)
    from .mujoco_plant import MujocoPlant

    return MujocoPlant(robot, pc, scenario.world.obstacles)

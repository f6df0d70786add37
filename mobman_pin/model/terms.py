"""What the robot's dynamics give at one state, as typed results (eqs. 1-6), shared by the
numeric robot (:class:`~mobman_pin.model.robot.MobileManipulator`, Pinocchio) and the symbolic one
(:class:`~mobman_pin.model.symbolic.SymbolicRobot`, CasADi expressions)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["TASK_DIMS", "ControlTerms", "Dynamics", "DynamicsRates", "UnconstrainedDynamics"]

#: Task dimensions of the end effector: 2 = planar (x, y) (the paper), 3 = position (x, y, z),
#: 6 = position and orientation (the rows of J: linear velocity, then angular velocity, both in
#: world-aligned axes at the end effector).
TASK_DIMS: tuple[int, ...] = (2, 3, 6)


class Dynamics(NamedTuple):
    """The reduced dynamics of eq. 6 and the task kinematics of eqs. 4-5 at one state.

    Attributes:
        M: Inertia matrix in the feasible motion space, ``Sᵀ H S``, (h, h) [kg·m²] (per rad of the
            wheel and joint angles).
        C: Centripetal and Coriolis vector ``Sᵀ (H Ṡ ż + V)``, (h,) [N·m].
        G: Gravity vector ``Sᵀ g``, (h,) [N·m] (zero for an arm moving in the horizontal plane).
        J: Task Jacobian of the end effector with respect to ż (eq. 4), (m, h) [m/rad, rad/rad]:
            m = 2 ``(x, y)`` (the paper), 3 ``(x, y, z)`` or 6 (position, then the angular
            velocity, world-aligned axes); see :data:`TASK_DIMS`.
        Jdot_dz: ``J̇ ż``, the task acceleration when ``z̈ = 0`` (eq. 5), (m,) [m/s², rad/s²].
        S: Feasible-velocity matrix ``q̇ = S ż`` (eq. 3), (5 + n, h).
        x_ee: End-effector position, (2,) in the world plane or (3,) for m ≥ 3 [m].
        R_ee: End-effector orientation (3, 3) (world ← end effector).
    """

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    J: np.ndarray
    Jdot_dz: np.ndarray
    S: np.ndarray
    x_ee: np.ndarray
    R_ee: np.ndarray | None = None


class DynamicsRates(NamedTuple):
    """Time derivatives of ``M`` and ``J`` along the motion, for ``d/dt`` of a pseudo-inverse.

    Attributes:
        Mdot: ``Ṁ = S_pinᵀ (C_pin + C_pinᵀ) S_pin``, (h, h), with Pinocchio's Coriolis matrix.
        Jdot: ``J̇``, (2, h); ``Jdot @ dz`` equals :attr:`Dynamics.Jdot_dz`.
    """

    Mdot: np.ndarray
    Jdot: np.ndarray


class ControlTerms(NamedTuple):
    """What a controller needs at one state, from one CRBA, one RNEA and one kinematics pass.

    Attributes:
        M: Reduced inertia ``Sᵀ H S`` (h, h) [kg·m²].
        CG: ``C + G`` (h,) [N·m] (the control laws only use the sum).
        J: Task Jacobian (m, h) (see :class:`Dynamics`).
        Jdot_dz: ``J̇ ż`` (m,).
        x_ee: End-effector position, (2,) for m = 2, else (3,) [m].
        R_ee: End-effector orientation (3, 3).
    """

    M: np.ndarray
    CG: np.ndarray
    J: np.ndarray
    Jdot_dz: np.ndarray
    x_ee: np.ndarray
    R_ee: np.ndarray


class UnconstrainedDynamics(NamedTuple):
    """The dynamics of eq. 1 in the paper's coordinates, before the constraints are applied.

    ``H q̈ + V + g + Aᵀ λ = E T``.

    Attributes:
        H: Inertia matrix, (5 + n, 5 + n).
        V: Centripetal and Coriolis vector ``V(q, q̇)``, (5 + n,) [N, N·m].
        g: Gravity vector, (5 + n,) [N, N·m].
        A: Constraint matrix of eq. 2, (3, 5 + n).
        E: Input transformation, (5 + n, h): the torques act on the wheel and arm coordinates.
    """

    H: np.ndarray
    V: np.ndarray
    g: np.ndarray
    A: np.ndarray
    E: np.ndarray

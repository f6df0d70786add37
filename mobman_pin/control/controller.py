"""The paper's complete controller (Fig. 6): fuzzy task control, backstepping platform control,
weighted redundancy resolution and the prioritized control law, at one control step."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..redundancy import Resolution, Weighting, resolve, weight_matrix
from ..robot import MobileManipulator
from .backstepping import BacksteppingController
from .fuzzy import FuzzyController
from .task_space import ControlLaw, jbar_dot, law_terms

if TYPE_CHECKING:
    from ..scenario import Scenario

__all__ = ["ControlOutput", "PaperController"]


class ControlOutput(NamedTuple):
    """One control step.

    Attributes:
        tau: Torques to apply (h,) [N·m] (after the limit mechanism, if any).
        tau_unlimited: Torques of the control law before any limit mechanism (h,) [N·m].
        u_T: Task acceleration command (2,) [m/s²].
        u_N: Null-space acceleration command (h,) [rad/s²].
        ee: End-effector position (2,) [m].
        ee_error: ``x_d − x_ee`` (2,) [m].
        ee_rate_error: ``ẋ_d − J ż`` (2,) [m/s].
        platform_e: Errors ``(e_1, e_2, e_3)`` of eq. 21 [m, m, rad].
        damping: ``λ²`` of the damped pseudo-inverse (0 away from singularities).
        limit_active: Whether the limit mechanism changed the torques.
        task_error: ``‖J z̈ + J̇ż − u_T‖`` implied by the applied torques [m/s²].
        ddz: The feasible accelerations the applied torques produce, ``M⁻¹ (τ − C − G)`` (h,)
            [rad/s²] (the plant's first RK4 stage reuses them).
    """

    tau: np.ndarray
    tau_unlimited: np.ndarray
    u_T: np.ndarray
    u_N: np.ndarray
    ee: np.ndarray
    ee_error: np.ndarray
    ee_rate_error: np.ndarray
    platform_e: tuple[float, float, float]
    damping: float
    limit_active: bool
    task_error: float
    ddz: np.ndarray


class PaperController:
    """The controller of the paper's Fig. 6 for a :class:`MobileManipulator`.

    Task space (Sec. 3.1): ``u_T = ẍ_d + fuzzy(e, ė)`` per axis. Null space (Sec. 3.2):
    wheel accelerations of eqs. 20-22 and ``−arm_damping · θ̇_arm`` for the arm. Both are
    combined by eq. 17 or the acceleration-resolved law with the weighted pseudo-inverse of
    eq. 13 (``scenario.weighting``).

    Args:
        robot: The robot.
        scenario: A :class:`mobman_pin.scenario.Scenario` (gains, scalings, weighting, law).
        tau_limits: Torque limits (h,) [N·m] (the diagonal of L).
    """

    def __init__(self, robot: MobileManipulator, scenario: Scenario, tau_limits: np.ndarray) -> None:
        self.robot = robot
        self.scenario = scenario
        self.weighting = Weighting(scenario.weighting)
        self.law = ControlLaw(scenario.control_law)
        self.tau_limits = np.asarray(tau_limits, dtype=float)
        self.trajectory = scenario.trajectory()
        s = scenario.fuzzy_scaling()
        self.fuzzy = tuple(
            FuzzyController(s.e_max, s.de_max, s.u_max, resolution=scenario.fuzzy_resolution)
            for _ in range(2)
        )
        self.platform = BacksteppingController(robot.geometry, scenario.gains())
        self._arm_damping = float(scenario.arm_damping)
        self._jbar_dot = bool(scenario.jbar_dot) and self.law is ControlLaw.EQ17
        self.limiter = None
        if scenario.limits is not None:
            from ..limits import TorqueLimiter

            self.limiter = TorqueLimiter(
                scenario.limits,
                self.tau_limits,
                scenario.limits_fallback,
                joint_names=robot.coordinate_names[3:],
            )
        self._qp = scenario.limits == "qp"

    def __call__(self, t: float, q: np.ndarray, dz: np.ndarray) -> ControlOutput:
        """Torques at time ``t`` [s] for the state ``(q, ż)``."""
        sc, robot = self.scenario, self.robot
        M, CG, J, Jdot_dz, x_ee = robot._control_terms(q, dz)
        Minv = np.linalg.inv(M)
        res: Resolution = resolve(self.weighting, J, Minv, self.tau_limits, sc.damping_threshold)

        x_d, dx_d, ddx_d = self.trajectory.task_at(t)
        xdot = J @ dz
        e = x_d - x_ee
        de = dx_d - xdot
        (ex, ey), (dex, dey) = e.tolist(), de.tolist()
        fx, fy = self.fuzzy
        fb = np.array([fx(ex, dex), fy(ey, dey)])
        u_T = ddx_d + fb

        cmd = self.platform(q, dz, self.trajectory.platform(t))
        u_N = np.zeros(robot.h)
        u_N[:2] = cmd.u_wheels
        if self._arm_damping:
            u_N[2:] = -self._arm_damping * dz[2:]

        Jbd_X = None
        if self._jbar_dot:
            rates = robot._rates(q, dz)
            Jbd_X = jbar_dot(self.weighting, res, J, rates.Jdot, Minv, rates.Mdot, self.tau_limits) @ xdot
        W = res.Lambda if self.weighting is Weighting.INERTIA else None
        terms = law_terms(self.law, M, CG, J, Jdot_dz, Minv, res, Jbd_X, W)
        tau = terms.torque(u_T, u_N)

        tau_applied, active = tau, False
        if self.limiter is not None:
            Q = weight_matrix(self.weighting, M, self.tau_limits) if self._qp else None
            tau_applied, active = self.limiter(tau, terms, ddx_d, fb, u_N, M, CG, J, Jdot_dz, Minv, Q, t)
        # The task acceleration the applied torques produce, against the command.
        ddz = Minv @ (tau_applied - CG)
        r = J @ ddz + Jdot_dz - u_T
        return ControlOutput(
            tau=tau_applied,
            tau_unlimited=tau,
            u_T=u_T,
            u_N=u_N,
            ee=x_ee,
            ee_error=e,
            ee_rate_error=de,
            platform_e=cmd.e,
            damping=res.damping,
            limit_active=active,
            task_error=math.hypot(float(r[0]), float(r[1])),
            ddz=ddz,
        )

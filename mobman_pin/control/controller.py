"""The assembled controller (the paper's Fig. 6): reference, task controller, platform controller,
law and optional limiter, combined at one control step.

:func:`mobman_pin.build_controller` assembles it from a scenario; a user can also assemble it
directly from parts (:mod:`mobman_pin.control.parts` documents their protocols).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import ConfigError
from ..model.robot import MobileManipulator
from ..model.terms import TASK_DIMS
from ..ops import ops_of
from ..validation import non_negative
from .limits import Limiter, LimiterInput
from .observer import DisturbanceObserver, ObserverState
from .parts import Law, PlatformController, Reference, TaskController

__all__ = ["Command", "ControlOutput", "Controller", "apply_limiter"]


class ControlOutput(NamedTuple):
    """One control step.

    Attributes:
        tau: Torques to apply (n_act,) [N·m] (after the limit mechanism, if any): the wheels' and
            the arm's (on a differential drive n_act = h and ``τ = T``).
        tau_unlimited: Torques of the control law before any limit mechanism (n_act,) [N·m]
            (on a holonomic base the least-norm allocation of the law's generalized force).
        u_T: Task acceleration command (m,) [m/s²].
        u_N: Null-space acceleration command (h,) [rad/s²].
        ee: End-effector task coordinates (m,) [m].
        ee_error: ``x_d − x_ee`` (m,) [m].
        ee_rate_error: ``ẋ_d − J ż`` (m,) [m/s].
        platform_e: Errors ``(e_1, e_2, e_3)`` of eq. 21 [m, m, rad].
        damping: ``λ²`` of the damped pseudo-inverse (0 away from singularities).
        limit_active: Whether the limit mechanism changed the torques.
        task_error: ``‖J z̈ + J̇ż − u_T‖`` implied by the applied torques [m/s²].
        ddz: The feasible accelerations the applied torques produce, ``M⁻¹ (Sᵀ E T − C − G)``
            (h,) [rad/s²], as the controller's model predicts them.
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


class Command(NamedTuple):
    """A control step before the limiter (:meth:`Controller.command`).

    Attributes:
        limiter_input: What a limiter sees, the law's torque ``tau`` among it.
        u_T: Task acceleration command (m,) [m/s²].
        ee: End-effector task coordinates (m,).
        ee_error: ``x_d − x_ee`` (m,).
        ee_rate_error: ``ẋ_d − J ż`` (m,).
        platform_e: ``(e_1, e_2, e_3)`` of eq. 21.
        damping: ``λ²`` of the damped pseudo-inverse.
    """

    limiter_input: LimiterInput
    u_T: np.ndarray
    ee: np.ndarray
    ee_error: np.ndarray
    ee_rate_error: np.ndarray
    platform_e: tuple[float, float, float]
    damping: float


class Controller:
    """A task-space / null-space controller of a mobile manipulator, assembled from parts.

    At time ``t`` and state ``(q, ż)``: ``u_T = ẍ_d + task.feedback(e, ė)``; ``u_N`` holds the
    platform controller's wheel accelerations and ``−arm_damping · θ̇_arm`` for the arm; the law
    turns ``u_T`` and ``u_N`` into torques; the limiter, if any, makes them admissible.

    Args:
        robot: The robot whose model the controller uses.
        reference: Desired motion (:class:`~mobman_pin.control.parts.Reference`).
        task_controller: :class:`~mobman_pin.control.parts.TaskController`.
        platform_controller: :class:`~mobman_pin.control.parts.PlatformController`.
        law: :class:`~mobman_pin.control.parts.Law`.
        limiter: :class:`~mobman_pin.control.limits.Limiter`, or ``None`` (torques unbounded).
        observer: :class:`~mobman_pin.control.observer.DisturbanceObserver`, or ``None`` (the
            paper: the model is taken as exact). Its state is the controller's
            (:attr:`observer_state`), advanced by :meth:`step`.
        arm_damping: Null-space command of the arm, ``u_N,arm = −arm_damping · θ̇_arm`` [1/s]
            (the paper: 0).
        task_dim: The task's dimension m: 2 (the end effector's (x, y), the paper), 3 (its
            position) or 6 (position and orientation). With m = 6 the task coordinates are the
            position and the rotation vector ``log₃(R)``; the orientation error is
            ``log₃(R_d R_eeᵀ)`` (world axes, the rotation that takes the hand to its target) and
            its rate error ``ω_d − ω``.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        *,
        reference: Reference,
        task_controller: TaskController,
        platform_controller: PlatformController,
        law: Law,
        limiter: Limiter | None = None,
        observer: DisturbanceObserver | None = None,
        arm_damping: float = 0.0,
        task_dim: int = 2,
    ) -> None:
        self.robot = robot
        self.observer = observer
        #: The observer's state (:class:`~mobman_pin.control.observer.ObserverState`), or ``None``.
        self.observer_state: ObserverState | None = (
            None if observer is None else observer.initial_state(robot.h)
        )
        self.reference = reference
        self.task_controller = task_controller
        self.platform_controller = platform_controller
        self.law = law
        self.limiter = limiter
        #: The actuators' torques applied over the last period (``None`` before the first step).
        self.applied: np.ndarray | None = None
        self.arm_damping = non_negative(arm_damping, "arm_damping", "1/s")
        if task_dim not in TASK_DIMS:
            raise ConfigError(f"task_dim must be one of {TASK_DIMS}, got {task_dim!r}")
        self.task_dim = task_dim

    @property
    def parts(self) -> dict[str, object]:
        """The parts by name (``limiter`` may be ``None``)."""
        return {
            "reference": self.reference,
            "task_controller": self.task_controller,
            "platform_controller": self.platform_controller,
            "law": self.law,
            "limiter": self.limiter,
            "observer": self.observer,
        }

    def reset(self) -> None:
        """Reset every part that has a ``reset()``, and the observer's state (before a new run)."""
        for part in self.parts.values():
            reset = getattr(part, "reset", None)
            if callable(reset):
                reset()
        if self.observer is not None:
            self.observer_state = self.observer.initial_state(self.robot.h)
        self.applied = None

    def previous_torque(self, q: np.ndarray, dz: np.ndarray) -> np.ndarray:
        """The actuators' torques applied over the last period; before the first step, those
        that hold the robot against its bias forces at ``(q, ż)`` (a drive switched on holds its
        pose: the chosen start of a torque-rate limit)."""
        if self.applied is not None:
            return self.applied
        return self.robot.allocate(self.robot.mass_and_bias(q, dz)[1])

    def with_previous_torque(self, step: LimiterInput) -> LimiterInput:
        """``step`` with :meth:`previous_torque` as its ``tau_prev``."""
        return step._replace(tau_prev=self.previous_torque(step.q, step.dz))

    def observe(self, step: LimiterInput) -> LimiterInput:
        """The step with the observer's estimate, updated by this step's measurement, among the
        bias forces (``step`` itself without an observer)."""
        if self.observer is None:
            return step
        self.observer_state = self.observer.update(self.observer_state, step)
        return self.observer.compensate(step, self.observer_state.d)

    def remember(self, out: ControlOutput) -> None:
        """Keep the torque applied from this step on (:attr:`applied`), and give it to the observer."""
        self.applied = np.array(out.tau, dtype=float)
        if self.observer is not None:
            tau = self.robot.generalized_force(out.tau)
            self.observer_state = self.observer.remember(self.observer_state, tau)

    def command(self, t: float, q: np.ndarray, dz: np.ndarray) -> Command:
        """Everything before the limiter at time ``t`` [s] and state ``(q, ż)``: the law's torque
        and the terms a limiter needs (numeric or symbolic: the fast engine compiles this)."""
        robot = self.robot
        o = ops_of(q, dz)
        ct = robot.control_terms(q, dz, self.task_dim)
        M, CG, J, Jdot_dz, x_ee, R_ee = ct
        Minv = o.spd_inv(M)
        law = self.law.terms(robot, q, dz, ct, Minv)

        x_d, dx_d, ddx_d = self.reference.task_at(t)
        x_ee, e = self.task_error(x_d, x_ee, R_ee)
        de = dx_d - J @ dz
        fb = self.task_controller.feedback(e, de)
        u_T = ddx_d + fb

        cmd = self.platform_controller.command(q, dz, self.reference.platform(t))
        nb = robot.h - robot.n_arm  # the base's entries of ż
        arm = -self.arm_damping * dz[nb:] if self.arm_damping else o.zeros(robot.n_arm)
        u_N = o.concat([cmd.u_wheels, arm])
        tau = law.terms.torque(u_T, u_N)
        limiter_input = LimiterInput(
            t, q, dz, tau, law.terms, ddx_d, fb, u_N, M, Minv, CG, J, Jdot_dz, robot.step_model(q, dz)
        )
        return Command(self.observe(limiter_input), u_T, x_ee, e, de, cmd.e, law.resolution.damping)

    def task_error(self, x_d, x_ee, R_ee) -> tuple:
        """The task coordinates of the hand and their error ``x_d − x_ee``, from its position
        ``x_ee`` and orientation ``R_ee``; with m = 6 the orientation part is the rotation vector
        ``log₃(R_ee)`` and its error ``log₃(R_d R_eeᵀ)`` (world axes)."""
        if self.task_dim != 6:
            return x_ee, x_d - x_ee
        o = ops_of(x_d, x_ee)
        R_d = o.exp3(x_d[3:])
        return o.concat([x_ee, o.log3(R_ee)]), o.concat([x_d[:3] - x_ee, o.log3(R_d @ R_ee.T)])

    def output(self, c: Command, tau: np.ndarray, active: bool) -> ControlOutput:
        """The step's :class:`ControlOutput` for the applied torques ``tau``: the accelerations
        they produce and the task error they leave."""
        step = c.limiter_input
        o = ops_of(tau, step.Minv)
        robot = self.robot
        ddz = step.Minv @ (robot.generalized_force(tau) - step.CG)
        r = step.J @ ddz + step.Jdot_dz - c.u_T
        return ControlOutput(
            tau=tau,
            tau_unlimited=robot.allocate(step.tau),
            u_T=c.u_T,
            u_N=step.u_N,
            ee=c.ee,
            ee_error=c.ee_error,
            ee_rate_error=c.ee_rate_error,
            platform_e=c.platform_e,
            damping=c.damping,
            limit_active=active,
            task_error=o.norm(r),
            ddz=ddz,
        )

    def step(self, t: float, q: np.ndarray, dz: np.ndarray) -> ControlOutput:
        """Torques at time ``t`` [s] for the state ``q`` (5 + n,), ``ż`` (h,) [rad/s]."""
        c = self.command(t, q, dz)
        c = c._replace(limiter_input=self.with_previous_torque(c.limiter_input))
        tau, active = apply_limiter(self.limiter, c.limiter_input, self.robot)
        out = self.output(c, tau, active)
        self.remember(out)
        return out

    __call__ = step

    def __repr__(self) -> str:
        parts = ", ".join(f"{k}={type(v).__name__}" for k, v in self.parts.items())
        return f"Controller({self.robot.name!r}, {parts})"


def apply_limiter(
    limiter: Limiter | None, step: LimiterInput, robot: MobileManipulator | None = None
) -> tuple[np.ndarray, bool]:
    """``limiter.limit(step)`` checked: ``(T, active)`` with ``T`` the actuators' torques (the
    law's shape on a differential drive, ``robot.n_act`` entries on a holonomic base); without a
    limiter the law's own torque (its least-norm allocation, :meth:`MobileManipulator.allocate`).

    Raises:
        ConfigError: If the limiter returns anything else (the message names the part).
    """
    if limiter is None:
        return (step.tau if robot is None else robot.allocate(step.tau)), False
    out = limiter.limit(step)
    shape = step.tau.shape if robot is None else (robot.n_act,)
    try:
        tau, active = out
        ok = isinstance(tau, np.ndarray) and tau.shape == shape and tau.dtype.kind == "f"
    except (TypeError, ValueError):
        ok = False
    if not ok:
        got = f"an array of shape {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
        if isinstance(out, tuple) and len(out) == 2 and isinstance(out[0], np.ndarray):
            got = f"(array of shape {out[0].shape} and dtype {out[0].dtype}, {type(out[1]).__name__})"
        raise ConfigError(
            f"limiter {type(limiter).__name__}.limit(step) must return (tau, active): tau a float array "
            f"of shape {shape} [N·m] and active a bool; it returned {got}"
        )
    return tau, bool(active)

"""The parts a controller is assembled from, and the protocol each one implements.

:class:`~mobman_pin.control.controller.Controller` combines, at every control step (Fig. 6):

===================  ===================================================  ==========================
part                 protocol                                             the paper's (default)
===================  ===================================================  ==========================
reference            :class:`Reference`: desired task and platform path   ``PaperTrajectory``
task controller      :class:`TaskController`: feedback of ``u_T``         ``FuzzyTaskController``
platform controller  :class:`PlatformController`: wheel accelerations     ``BacksteppingController``
law                  :class:`Law`: ``τ`` affine in ``u_T``, ``u_N``       ``PrioritizedLaw``
limiter (optional)   :class:`Limiter`: admissible torques                 ``ScaleLimiter``, ``QPLimiter``
===================  ===================================================  ==========================

Any object with the protocol's methods can replace a part (structural typing: no base class to
inherit). ``reset()`` is optional on every part; the controller calls it where it exists.

For example, a PD task controller (``u_T = ẍ_d + K_p e + K_d ė``)::

    class PD:
        def __init__(self, kp, kd):
            self.kp, self.kd = kp, kd

        def feedback(self, e, de):
            return self.kp * e + self.kd * de

    controller = mp.build_controller(scenario, task_controller=PD(30.0, 12.0))
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..model.robot import MobileManipulator
from ..model.terms import ControlTerms
from .backstepping import BacksteppingController, PlatformCommand
from .fuzzy import FuzzyTaskController
from .limits import Limiter, LimiterInput, LimitResult, QPLimiter, ScaleLimiter
from .task_space import LawStep, PrioritizedLaw
from .trajectory import PaperTrajectory, PlatformReference, TaskReference

__all__ = [
    "BacksteppingController",
    "FuzzyTaskController",
    "Law",
    "LimitResult",
    "Limiter",
    "LimiterInput",
    "PaperTrajectory",
    "PlatformController",
    "PrioritizedLaw",
    "QPLimiter",
    "Reference",
    "ScaleLimiter",
    "TaskController",
]


@runtime_checkable
class Reference(Protocol):
    """Desired motion: the end effector's task coordinates and the platform's path."""

    def task_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_d, ẋ_d, ẍ_d)`` at time ``t`` [s], each (m,) [m, m/s, m/s²]."""
        ...

    def task(self, t: np.ndarray) -> TaskReference:
        """The same at many times ``t`` (N,): arrays (N, m) (for the recorded result)."""
        ...

    def platform(self, t: float) -> PlatformReference:
        """Desired platform pose and velocities at ``t`` [s]."""
        ...

    def platform_path(self, t: np.ndarray) -> np.ndarray:
        """Desired platform positions (N, 2) [m] at times ``t`` (N,)."""
        ...


@runtime_checkable
class TaskController(Protocol):
    """Feedback part of the task command, ``u_T = ẍ_d + feedback(e, ė)``."""

    def feedback(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        """Feedback (m,) [m/s²] for ``e = x_d − x`` (m,) [m] and ``ė = ẋ_d − ẋ`` (m,) [m/s]."""
        ...


@runtime_checkable
class PlatformController(Protocol):
    """The platform's tracking: wheel accelerations, the null-space command of the wheels."""

    def command(self, pose: np.ndarray, wheel_rates: np.ndarray, ref: PlatformReference) -> PlatformCommand:
        """Wheel accelerations (2,) [rad/s²] and errors, for the pose ``(x, y, φ, …)`` and the
        wheel rates ``(θ̇_R, θ̇_L, …)``."""
        ...


@runtime_checkable
class Law(Protocol):
    """A control law affine in its commands: ``τ = b + A_T u_T + A_N u_N``."""

    def terms(
        self, robot: MobileManipulator, q: np.ndarray, dz: np.ndarray, ct: ControlTerms, Minv: np.ndarray
    ) -> LawStep:
        """The law's terms and the resolution it used, at ``(q, ż)`` with ``ct`` and ``M⁻¹``."""
        ...

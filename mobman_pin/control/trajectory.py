"""Reference trajectories of the paper's simulation (Sec. 4, eq. 23).

.. code-block:: text

    x_d(t)   = v_ee t + x_0                 = 0.2 t + 0.3          [m]
    y_d(t)   = y_0 + a sin(ω t)             = 0.5 + 0.25 sin(0.2π t)
    x_P^d(t) = v_p t                        = 0.2 t
    y_P^d(t) = y_p                          = 0

The paper gives only the platform's position; its reference heading is taken as the
direction of that straight line (φ_d = atan2 of the velocity, 0 here), with reference
velocities ``v_d = v_p = 0.2 m/s`` and ``w_d = 0`` (the inputs of eq. 20).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..validation import finite, positive

__all__ = ["PaperTrajectory", "PlatformReference", "TaskReference"]


class TaskReference(NamedTuple):
    """Desired end-effector motion at one time (or arrays over times, last axis = x, y).

    Attributes:
        x: Position (2,) [m].
        dx: Velocity (2,) [m/s].
        ddx: Acceleration (2,) [m/s²].
    """

    x: np.ndarray
    dx: np.ndarray
    ddx: np.ndarray


class PlatformReference(NamedTuple):
    """Desired platform motion at one time: pose and the velocities fed forward in eq. 20.

    Attributes:
        x: x_P^d [m].
        y: y_P^d [m].
        phi: φ^d [rad].
        v: v_d [m/s].
        w: w_d [rad/s].
    """

    x: float
    y: float
    phi: float
    v: float
    w: float


@dataclass(frozen=True)
class PaperTrajectory:
    """The trajectory of eq. 23, with its numbers as parameters.

    Attributes:
        ee_x0: x_d at t = 0 [m] (0.3).
        ee_speed: Forward speed of the end-effector reference [m/s] (0.2).
        ee_y0: Mean of y_d [m] (0.5).
        ee_amplitude: Amplitude of the sinusoid [m] (0.25).
        ee_omega: Angular frequency of the sinusoid [rad/s] (0.2π).
        platform_speed: Speed of the platform along x [m/s] (0.2).
        platform_y: Lateral position of the platform's line [m] (0).
    """

    ee_x0: float = 0.3
    ee_speed: float = 0.2
    ee_y0: float = 0.5
    ee_amplitude: float = 0.25
    ee_omega: float = 0.2 * math.pi
    platform_speed: float = 0.2
    platform_y: float = 0.0

    def __post_init__(self) -> None:
        for name in ("ee_x0", "ee_speed", "ee_y0", "ee_amplitude", "ee_omega", "platform_y"):
            object.__setattr__(self, name, finite(getattr(self, name), f"trajectory parameter {name}"))
        object.__setattr__(self, "platform_speed", positive(self.platform_speed, "platform_speed", "m/s"))

    def task(self, t: float | np.ndarray) -> TaskReference:
        """Desired end-effector position, velocity and acceleration at ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        w, a = self.ee_omega, self.ee_amplitude
        s, c = np.sin(w * t), np.cos(w * t)
        one = np.ones_like(t)
        x = np.stack([self.ee_speed * t + self.ee_x0, self.ee_y0 + a * s], axis=-1)
        dx = np.stack([self.ee_speed * one, a * w * c], axis=-1)
        ddx = np.stack([0.0 * one, -a * w * w * s], axis=-1)
        return TaskReference(x, dx, ddx)

    def task_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`task` at one time ``t`` [s], with scalar arithmetic (the control loop's path)."""
        w, a = self.ee_omega, self.ee_amplitude
        s, c = math.sin(w * t), math.cos(w * t)
        return (
            np.array([self.ee_speed * t + self.ee_x0, self.ee_y0 + a * s]),
            np.array([self.ee_speed, a * w * c]),
            np.array([0.0, -a * w * w * s]),
        )

    def platform(self, t: float) -> PlatformReference:
        """Desired platform pose and velocities at ``t`` [s] (heading along the line)."""
        return PlatformReference(self.platform_speed * t, self.platform_y, 0.0, self.platform_speed, 0.0)

    def platform_path(self, t: np.ndarray) -> np.ndarray:
        """Desired platform positions at times ``t`` (N,) → (N, 2) [m]."""
        t = np.asarray(t, dtype=float)
        return np.stack([self.platform_speed * t, np.full_like(t, self.platform_y)], axis=-1)

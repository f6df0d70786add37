"""Reference trajectories of the paper's simulation (Sec. 4, eq. 23).

.. code-block:: text

    x_d(t)   = v_ee t + x_0                 = 0.2 t + 0.3          [m]
    y_d(t)   = y_0 + a sin(ω t)             = 0.5 + 0.25 sin(0.2π t)
    x_P^d(t) = v_p t                        = 0.2 t
    y_P^d(t) = y_p                          = 0

The paper gives only the platform's position; its reference heading is taken as the
direction of that straight line (φ_d = atan2 of the velocity, 0 here), with reference
velocities ``v_d = v_p = 0.2 m/s`` and ``w_d = 0`` (the inputs of eq. 20).

**Any direction** (this package): ``path_direction`` δ turns the motion of both — the platform's
line and the hand's travel and sweep — about the world's z axis (the start points stay):
``x_d = x_0 + cos δ · v_ee t − sin δ · a sin(ω t)``, ``y_d = y_0 + sin δ · v_ee t + cos δ · a sin(ω t)``;
``platform_heading`` holds the platform's reference heading (default: along the line, the only
choice of a differential drive; a holonomic base may drive sideways).

**Beyond the plane** (this package): with ``ee_z0`` the task is the hand's 3D position (m = 3),
``z_d(t) = z_0 + a_z sin(ω_z t)``; with ``ee_orientation`` too (a rotation vector, world axes,
held constant) it is the full pose (m = 6). The task coordinates of m = 6 are the position and
the rotation vector; the desired angular velocity and acceleration are zero.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError
from ..ops import ops_of
from ..settings import Angles, Finite, Optional, Positive, Settings, setting
from ..validation import qualified_name

__all__ = ["PaperTrajectory", "PlatformReference", "TaskReference"]


class TaskReference(NamedTuple):
    """Desired end-effector motion at one time (or arrays over times, last axis = x, y).

    Attributes:
        x: Task coordinates (m,) [m; rad for the orientation of m = 6].
        dx: Their rates (m,) [m/s; rad/s].
        ddx: Their accelerations (m,) [m/s²; rad/s²].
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
        v: v_d [m/s], along the heading φ^d.
        w: w_d [rad/s].
        v_lateral: The reference's velocity across its heading [m/s] (0 for a differential drive;
            a holonomic base may drive sideways).
    """

    x: float
    y: float
    phi: float
    v: float
    w: float
    v_lateral: float = 0.0


@dataclass(frozen=True)
class PaperTrajectory(Settings):
    """The trajectory of eq. 23, with its numbers as parameters.

    Attributes:
        ee_x0: x_d at t = 0 [m] (0.3).
        ee_speed: Forward speed of the end-effector reference [m/s] (0.2).
        ee_y0: Mean of y_d [m] (0.5).
        ee_amplitude: Amplitude of the sinusoid [m] (0.25).
        ee_omega: Angular frequency of the sinusoid [rad/s] (0.2π).
        platform_speed: Speed of the platform along its line [m/s] (0.2).
        platform_y: Lateral position of the platform's line [m] (0).
        path_direction: Direction of travel δ of the platform and the hand [rad] (0: along x).
        platform_heading: The platform's reference heading [rad]; ``None``: along its line (δ).
        ee_z0: Mean height of the hand [m]; ``None`` (the paper): a planar task (m = 2).
        ee_z_amplitude: Amplitude of the vertical sinusoid [m].
        ee_z_omega: Its angular frequency [rad/s].
        ee_orientation: The hand's orientation, a rotation vector (3,) [rad] in world axes;
            ``None``: position only. Needs ``ee_z0``.
    """

    ee_x0: float = setting(0.3, "ee_x0", Finite("m"), "x_d at t = 0")
    ee_speed: float = setting(0.2, "ee_speed", Finite("m/s"), "forward speed of the hand's reference")
    ee_y0: float = setting(0.5, "ee_y0", Finite("m"), "mean of y_d")
    ee_amplitude: float = setting(0.25, "ee_amplitude", Finite("m"), "amplitude of y_d's sinusoid")
    ee_omega: float = setting(0.2 * math.pi, "ee_omega", Finite("rad/s"), "angular frequency of y_d")
    platform_speed: float = setting(0.2, "platform_speed", Positive("m/s"), "speed of the platform along x")
    platform_y: float = setting(0.0, "platform_y", Finite("m"), "lateral position of the platform's line")
    path_direction: float = setting(
        0.0, "path_direction", Finite("rad"), "direction of travel of the platform and the hand (0: along x)"
    )
    platform_heading: float | None = setting(
        None,
        "platform_heading",
        Optional(Finite("rad")),
        "the platform's reference heading (none: along its line; a holonomic base may differ)",
    )
    ee_z0: float | None = setting(
        None, "ee_z0", Optional(Finite("m")), "mean height of the hand (none: a planar task, m = 2)"
    )
    ee_z_amplitude: float = setting(0.0, "ee_z_amplitude", Finite("m"), "amplitude of z_d's sinusoid")
    ee_z_omega: float = setting(0.0, "ee_z_omega", Finite("rad/s"), "angular frequency of z_d")
    ee_orientation: tuple[float, float, float] | None = setting(
        None,
        "ee_orientation",
        Optional(Angles(3, "a rotation vector of 3 numbers [rad]")),
        "the hand's orientation, a rotation vector in world axes (needs ee_z0; m = 6)",
    )

    def check(self) -> None:
        if self.ee_z0 is None and (self.ee_z_amplitude or self.ee_z_omega):
            raise ConfigError(
                "ee_z_amplitude and ee_z_omega need ee_z0 (a 3D task); without it the task is planar"
            )
        if self.ee_orientation is not None and self.ee_z0 is None:
            raise ConfigError("ee_orientation needs ee_z0: an orientation task is a 3D pose task (m = 6)")

    @property
    def task_dim(self) -> int:
        """The task's dimension m: 2 (planar, eq. 23), 3 (with ``ee_z0``) or 6 (with ``ee_orientation``)."""
        if self.ee_z0 is None:
            return 2
        return 3 if self.ee_orientation is None else 6

    def task(self, t: float | np.ndarray) -> TaskReference:
        """Desired task coordinates, rates and accelerations at ``t`` [s] (last axis: m)."""
        t = np.asarray(t, dtype=float)
        w, a = self.ee_omega, self.ee_amplitude
        s, c = np.sin(w * t), np.cos(w * t)
        one = np.ones_like(t)
        cd, sd = math.cos(self.path_direction), math.sin(self.path_direction)
        along, across = self.ee_speed * t, a * s
        d_along, d_across = self.ee_speed * one, a * w * c
        dd_along, dd_across = 0.0 * one, -a * w * w * s
        x = [cd * along - sd * across + self.ee_x0, sd * along + cd * across + self.ee_y0]
        dx = [cd * d_along - sd * d_across, sd * d_along + cd * d_across]
        ddx = [cd * dd_along - sd * dd_across, sd * dd_along + cd * dd_across]
        if self.ee_z0 is not None:
            wz, az = self.ee_z_omega, self.ee_z_amplitude
            x.append(self.ee_z0 + az * np.sin(wz * t))
            dx.append(az * wz * np.cos(wz * t))
            ddx.append(-az * wz * wz * np.sin(wz * t))
        if self.ee_orientation is not None:
            for v in self.ee_orientation:
                x.append(v * one)
                dx.append(0.0 * one)
                ddx.append(0.0 * one)
        return TaskReference(np.stack(x, axis=-1), np.stack(dx, axis=-1), np.stack(ddx, axis=-1))

    def task_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`task` at one time ``t`` [s], with scalar arithmetic (the control loop's path;
        symbolic too, for the fast engine)."""
        o = ops_of(t, self.ee_x0)
        w, a = self.ee_omega, self.ee_amplitude
        s, c = o.sin(w * t), o.cos(w * t)
        cd, sd = o.cos(self.path_direction), o.sin(self.path_direction)
        along, across, d_across, dd_across = self.ee_speed * t, a * s, a * w * c, -a * w * w * s
        xy = [cd * along - sd * across + self.ee_x0, sd * along + cd * across + self.ee_y0]
        dxy = [cd * self.ee_speed - sd * d_across, sd * self.ee_speed + cd * d_across]
        ddxy = [-sd * dd_across, cd * dd_across]
        if self.ee_z0 is None:
            return o.vector(xy), o.vector(dxy), o.vector(ddxy)
        wz, az = self.ee_z_omega, self.ee_z_amplitude
        sz, cz = o.sin(wz * t), o.cos(wz * t)
        x = [*xy, self.ee_z0 + az * sz]
        dx = [*dxy, az * wz * cz]
        ddx = [*ddxy, -az * wz * wz * sz]
        if self.ee_orientation is not None:
            x += list(self.ee_orientation)
            dx += [0.0, 0.0, 0.0]
            ddx += [0.0, 0.0, 0.0]
        return o.vector(x), o.vector(dx), o.vector(ddx)

    def platform(self, t: float) -> PlatformReference:
        """Desired platform pose and velocities at ``t`` [s] (heading along the line unless
        ``platform_heading`` is given; ``v``, ``v_lateral`` in the reference's own frame)."""
        o = ops_of(t, self.platform_speed)
        d, v = self.path_direction, self.platform_speed
        cd, sd = o.cos(d), o.sin(d)
        if self.platform_heading is None:
            return PlatformReference(cd * v * t, sd * v * t + self.platform_y, d, v, 0.0)
        off = d - self.platform_heading
        x, y = cd * v * t, sd * v * t + self.platform_y
        return PlatformReference(x, y, self.platform_heading, o.cos(off) * v, 0.0, o.sin(off) * v)

    # ---- the fast engine's parameter protocol (docs/performance.md) ----------------------------
    def parameters(self) -> dict[str, float | tuple[float, ...]]:
        """The trajectory's numbers, which the compiled step takes as run-time parameters.

        Whether ``ee_z0``, ``ee_orientation`` and ``platform_heading`` are given is structure (it
        sets m, or the reference's form); their values are parameters.
        """
        names = [f.name for f in fields(self)]
        return {n: getattr(self, n) for n in names if getattr(self, n) is not None}

    def structure(self) -> tuple:
        """What the compiled step bakes in: whether ``ee_z0`` and ``ee_orientation`` are given
        (they set the task's dimension); every number is a parameter."""
        return (
            qualified_name(self),
            self.ee_z0 is None,
            self.ee_orientation is None,
            self.platform_heading is None,
        )

    def with_parameters(self, values: dict) -> PaperTrajectory:
        """A copy whose numbers are ``values`` (e.g. CasADi symbols), without validation."""
        new = copy.copy(self)
        for k, v in values.items():
            if k == "ee_orientation":
                v = tuple(v[i] for i in range(3))
            object.__setattr__(new, k, v)
        return new

    def platform_path(self, t: np.ndarray) -> np.ndarray:
        """Desired platform positions at times ``t`` (N,) → (N, 2) [m]."""
        t = np.asarray(t, dtype=float)
        d, v = self.path_direction, self.platform_speed
        return np.stack([math.cos(d) * v * t, math.sin(d) * v * t + self.platform_y], axis=-1)

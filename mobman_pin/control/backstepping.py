"""Backstepping trajectory tracking of the platform (paper Sec. 3.2, eqs. 20-22).

Kanayama's kinematic tracking law gives velocity commands from the pose error (eqs. 20-21)

.. code-block:: text

    ⎡e_1⎤   ⎡ cos φ  sin φ  0⎤ ⎡x_p^d − x_p⎤
    ⎢e_2⎥ = ⎢−sin φ  cos φ  0⎥ ⎢y_p^d − y_p⎥          e_3 wrapped to (−π, π]      (eq. 21)
    ⎣e_3⎦   ⎣   0      0    1⎦ ⎣ φ^d − φ   ⎦

    v_c = v_d cos e_3 + k_1 e_1,     w_c = w_d + k_2 v_d e_2 + k_3 v_d sin e_3     (eq. 20)

and a velocity loop turns them into wheel accelerations, the null-space command (eq. 22)

.. code-block:: text

    u_N = [θ̈_R, θ̈_L] = R [K_pv (v_c − v),  K_pw (w_c − w)]ᵀ,

with ``R`` the map from the platform's (linear, angular) accelerations to wheel
accelerations, the inverse of ``[v, ω] = [[r/2, r/2], [r/(2b), −r/(2b)]] [θ̇_R, θ̇_L]``
(``R = (1/r) [[1, b], [1, −b]]`` on the paper's robot; the general form comes from
:meth:`mobman_pin.constraints.DiffDriveGeometry.body_twist_map`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from ..model.constraints import DiffDriveGeometry
from ..ops import ops_of
from ..settings import Positive, Settings, setting
from ..validation import qualified_name
from .trajectory import PlatformReference

__all__ = ["BacksteppingController", "BacksteppingGains", "GainParameters", "PlatformCommand", "wrap_angle"]


def wrap_angle(a: float) -> float:
    """``a`` wrapped to (−π, π] [rad].

    Symbolically (the fast engine) ``a + 2π ⌊½ − a/2π⌋``: exactly ``a`` for ``|a| < π``, π at
    every odd multiple of π (as the reference), and the reference's ``math.remainder`` to one
    rounding beyond.
    """
    o = ops_of(a)
    if o.symbolic:
        w = a + 2.0 * math.pi * o.floor(0.5 - a / (2.0 * math.pi))
        w = o.select(w <= -math.pi, w + 2.0 * math.pi, w)  # the rounding of a far multiple of π
        return o.fmin(w, math.pi)
    w = math.remainder(a, 2.0 * math.pi)  # in [−π, π]
    return math.pi if w == -math.pi else w


@dataclass(frozen=True)
class BacksteppingGains(Settings):
    """Gains of eqs. 20 and 22 (the paper gives none; these defaults are documented choices).

    Attributes:
        k1: Along-track gain [1/s].
        k2: Cross-track gain [1/m²] (multiplies v_d e_2).
        k3: Heading gain [1/m] (multiplies v_d sin e_3).
        K_pv: Linear-velocity loop gain [1/s].
        K_pw: Angular-velocity loop gain [1/s].
    """

    k1: float = setting(1.0, "k1", Positive("1/s"), "along-track gain of eq. 20")
    k2: float = setting(25.0, "k2", Positive("1/m²"), "cross-track gain of eq. 20")
    k3: float = setting(10.0, "k3", Positive("1/m"), "heading gain of eq. 20")
    K_pv: float = setting(10.0, "K_pv", Positive("1/s"), "linear-velocity loop gain of eq. 22")
    K_pw: float = setting(10.0, "K_pw", Positive("1/s"), "angular-velocity loop gain of eq. 22")


class PlatformCommand(NamedTuple):
    """Output of the platform controller at one step.

    Attributes:
        u_wheels: Wheel acceleration command ``u_N`` of eq. 22, (2,) [rad/s²].
        e: Tracking errors ``(e_1, e_2, e_3)`` of eq. 21 [m, m, rad].
        v_c: Commanded linear velocity [m/s].
        w_c: Commanded angular velocity [rad/s].
    """

    u_wheels: np.ndarray
    e: tuple[float, float, float]
    v_c: float
    w_c: float


class GainParameters:
    """The fast engine's parameter protocol of a part whose numbers are its ``gains`` (a frozen
    :class:`~mobman_pin.settings.Settings`): they are run-time parameters of the compiled step."""

    gains: Settings

    def parameters(self) -> dict[str, float]:
        """The gains, by name: run-time parameters of the compiled step."""
        return {f.name: getattr(self.gains, f.name) for f in fields(self.gains)}

    def with_parameters(self, values: dict):
        """A copy whose gains are ``values`` (e.g. CasADi symbols), without validation."""
        new = copy.copy(self)
        gains = copy.copy(self.gains)
        for k, v in values.items():
            object.__setattr__(gains, k, v)
        new.gains = gains
        return new


class BacksteppingController(GainParameters):
    """The platform's tracking controller of eqs. 20-22 (the platform-controller protocol of
    :mod:`mobman_pin.control.parts`: ``command(pose, wheel_rates, ref) -> PlatformCommand``).

    Args:
        geometry: Wheel geometry (radius, track) of the robot.
        gains: Gains ``k1, k2, k3, K_pv, K_pw``.
    """

    def __init__(self, geometry: DiffDriveGeometry, gains: BacksteppingGains | None = None) -> None:
        self.gains = gains or BacksteppingGains()
        B = geometry.body_twist_map()
        self._vw_of_wheels = B[[0, 2]]  # [v, ω] = this @ [θ̇_R, θ̇_L]
        self.R = np.linalg.inv(self._vw_of_wheels)
        self._vw = tuple(tuple(float(x) for x in row) for row in self._vw_of_wheels)
        self._R = tuple(tuple(float(x) for x in row) for row in self.R)

    def errors(self, pose: np.ndarray, ref: PlatformReference) -> tuple[float, float, float]:
        """``(e_1, e_2, e_3)`` of eq. 21 for the pose ``(x, y, φ)``."""
        o = ops_of(pose, ref.x)
        x, y, phi = pose[0], pose[1], pose[2]
        if not o.symbolic:
            x, y, phi = float(x), float(y), float(phi)
        c, s = o.cos(phi), o.sin(phi)
        dx, dy = ref.x - x, ref.y - y
        return c * dx + s * dy, -s * dx + c * dy, wrap_angle(ref.phi - phi)

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def __call__(self, pose: np.ndarray, wheel_rates: np.ndarray, ref: PlatformReference) -> PlatformCommand:
        """The same as :meth:`command`."""
        return self.command(pose, wheel_rates, ref)

    def command(self, pose: np.ndarray, wheel_rates: np.ndarray, ref: PlatformReference) -> PlatformCommand:
        """Wheel accelerations ``u_N`` (eq. 22) for the pose ``(x, y, φ)`` and ``[θ̇_R, θ̇_L]``.

        Args:
            pose: ``(x, y, φ, …)``: the first three entries are used [m, m, rad].
            wheel_rates: ``(θ̇_R, θ̇_L, …)``: the first two entries are used [rad/s].
            ref: The platform reference at this time.
        """
        g = self.gains
        o = ops_of(pose, wheel_rates, g.k1)
        e1, e2, e3 = self.errors(pose, ref)
        v_c = ref.v * o.cos(e3) + g.k1 * e1
        w_c = ref.w + g.k2 * ref.v * e2 + g.k3 * ref.v * o.sin(e3)
        (a, b), (c, d) = self._vw, self._R
        wr, wl = wheel_rates[0], wheel_rates[1]
        if not o.symbolic:
            wr, wl = float(wr), float(wl)
        dv, dw = g.K_pv * (v_c - (a[0] * wr + a[1] * wl)), g.K_pw * (w_c - (b[0] * wr + b[1] * wl))
        u = o.vector([c[0] * dv + c[1] * dw, d[0] * dv + d[1] * dw])
        return PlatformCommand(u, (e1, e2, e3), v_c, w_c)

    # ---- the fast engine's parameter protocol (docs/performance.md) ----------------------------
    def structure(self) -> tuple:
        """What the compiled step bakes in: the wheel geometry's map (the gains are parameters)."""
        return (qualified_name(self), self._vw, self._R)

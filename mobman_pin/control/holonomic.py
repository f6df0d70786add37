"""Trajectory tracking of a holonomic platform (mecanum wheels): the platform controller of a base
whose feasible velocities are its own twist ``[v_x, v_y, ω]`` (:mod:`mobman_pin.model.mecanum`).

Such a base can correct an error in any direction at once, so no Kanayama-type law is needed:
the pose error in the body frame (eq. 21's ``e``) feeds a proportional twist on top of the
reference's, and a velocity loop turns the commanded twist into the base's entries of ``u_N``:

.. code-block:: text

    e = R(φ)ᵀ (p_d − p),  e_3 = wrap(φ_d − φ)                                  [m, m, rad]
    v_c = R(e_3) v_d + k_p e,     ω_c = ω_d + k_φ e_3        v_d: the reference's body twist
    u_N,base = [K_v (v_c − v),  K_ω (ω_c − ω)]                                 [m/s², rad/s²]

The gains are this package's choices (:class:`HolonomicGains`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..ops import ops_of
from ..settings import Positive, Settings, setting
from ..validation import qualified_name
from .backstepping import GainParameters, PlatformCommand, wrap_angle
from .trajectory import PlatformReference

__all__ = ["HolonomicController", "HolonomicGains"]


@dataclass(frozen=True)
class HolonomicGains(Settings):
    """Gains of the holonomic platform controller (this package's choices).

    Attributes:
        kp: Position gain, both directions [1/s].
        kphi: Heading gain [1/s].
        Kv: Linear-velocity loop gain [1/s].
        Kw: Angular-velocity loop gain [1/s].
    """

    kp: float = setting(2.0, "holonomic_kp", Positive("1/s"), "position gain of a holonomic base")
    kphi: float = setting(2.0, "holonomic_kphi", Positive("1/s"), "heading gain of a holonomic base")
    Kv: float = setting(10.0, "holonomic_Kv", Positive("1/s"), "linear-velocity loop gain (holonomic)")
    Kw: float = setting(10.0, "holonomic_Kw", Positive("1/s"), "angular-velocity loop gain (holonomic)")


class HolonomicController(GainParameters):
    """The platform controller of a holonomic base (module docstring; the platform-controller
    protocol of :mod:`mobman_pin.control.parts`: ``command(pose, rates, ref) -> PlatformCommand``,
    with ``rates`` starting with the base's twist and ``u_wheels`` the twist's accelerations (3,)).

    Args:
        gains: :class:`HolonomicGains`.
    """

    def __init__(self, gains: HolonomicGains | None = None) -> None:
        self.gains = gains or HolonomicGains()

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def command(self, pose: np.ndarray, rates: np.ndarray, ref: PlatformReference) -> PlatformCommand:
        """The base's accelerations ``[v̇_x, v̇_y, ω̇]`` for the pose ``(x, y, φ, …)`` and the twist
        ``(v_x, v_y, ω, …)``; ``PlatformCommand.v_c`` is the commanded speed ``‖v_c‖``."""
        g = self.gains
        o = ops_of(pose, rates, g.kp)
        x, y, phi = pose[0], pose[1], pose[2]
        vx, vy, w = rates[0], rates[1], rates[2]
        if not o.symbolic:
            x, y, phi, vx, vy, w = (float(a) for a in (x, y, phi, vx, vy, w))
        c, s = o.cos(phi), o.sin(phi)
        dx, dy = ref.x - x, ref.y - y
        e1, e2, e3 = c * dx + s * dy, -s * dx + c * dy, wrap_angle(ref.phi - phi)
        c3, s3 = o.cos(e3), o.sin(e3)
        vxc = c3 * ref.v - s3 * ref.v_lateral + g.kp * e1
        vyc = s3 * ref.v + c3 * ref.v_lateral + g.kp * e2
        wc = ref.w + g.kphi * e3
        u = o.vector([g.Kv * (vxc - vx), g.Kv * (vyc - vy), g.Kw * (wc - w)])
        return PlatformCommand(u, (e1, e2, e3), o.sqrt(vxc * vxc + vyc * vyc), wc)

    __call__ = command

    # ---- the fast engine's parameter protocol (docs/performance.md): GainParameters -----------
    def structure(self) -> tuple:
        """What a compiled step bakes in: only the controller's kind (the gains are parameters)."""
        return (qualified_name(self),)

"""Ground reaction forces of a holonomic base on mecanum wheels, in its ideal motion.

A mecanum wheel's roller turns freely about its own axis, so the floor pushes on the wheel only
**along the roller axis** ``a_k = (−sin γ_k, cos γ_k)`` (and normally). Its size is the
multiplier ``λ_k`` of that wheel's rolling constraint (:mod:`mobman_pin.model.mecanum`), which
the wheel's own row of the unreduced dynamics gives (the wheel turns under its motor and the
floor, nothing else acts on its joint):

.. code-block:: text

    (H a + b)_wheel k = T_k + s_k r λ_k,      a = S_pin z̈,  b = Pinocchio's nonlinear effects
    F_k = λ_k (−1, cot γ_k)   in the platform frame   (longitudinal, lateral),   ‖F_k‖ = |λ_k| / |sin γ_k|

With four wheels the three in-plane components of the floor's wrench do not fix the four
``λ_k``: the wheels can push against each other. Each wheel's torque does: ``λ`` depends on the
torques ``T`` one by one, not only on the generalized force ``Sᵀ E T`` (tests/test_mecanum.py
checks ``λ`` against the multipliers of Pinocchio's KKT dynamics). The normal loads come from the
floor's total wrench as for a differential drive (:class:`~mobman_pin.model.ground.FloorWrench`:
four wheels on a rigid platform are statically indeterminate too, and the minimum-norm loads —
equal springs — are taken). Everything is affine in ``T`` at a given state.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ModelError
from .ground import FloorWrench, GroundForces
from .robot import MobileManipulator

__all__ = ["MecanumGroundModel"]


class MecanumGroundModel(FloorWrench):
    """Ground reaction forces of a holonomic robot's ideal motion (module docstring).

    Args:
        robot: A robot with mecanum wheels.
        supports: Passive supports ``(x, y)`` (k, 2) [m] (default: from the collision model).
    """

    def __init__(self, robot: MobileManipulator, supports: np.ndarray | None = None) -> None:
        if not robot.holonomic:
            raise ModelError(
                f"MecanumGroundModel needs mecanum wheels; {robot.name!r} has a differential drive"
            )
        g = robot.geometry
        super().__init__(robot, [[w.x, w.y] for w in g.wheels], supports)
        m = robot.model
        self._iw = np.array([m.joints[m.getJointId(n)].idx_v for n in robot.wheel_joints])
        self._sr = np.array([w.s * w.r for w in g.wheels])
        self._cot = np.array([np.cos(w.roller_angle) / np.sin(w.roller_angle) for w in g.wheels])
        self._sin = np.array([abs(np.sin(w.roller_angle)) for w in g.wheels])
        self.n_wheels = len(g.wheels)
        #: Number of outputs of :meth:`affine`: ``[λ_1 … λ_nw, N_1 … N_nw, N_s1 … N_sk]``.
        self.n_out = 2 * self.n_wheels + len(self.supports)

    @property
    def roller_scales(self) -> np.ndarray:
        """``s_k r_k`` (n_w,): a wheel's roller-axis force is ``((H a + b)_k − T_k) / (s_k r_k)``."""
        return self._sr.copy()

    @property
    def normal_map(self) -> np.ndarray:
        """The map (n_w + k, 3) from the floor wrench's ``(F_z, M_x, M_y)`` to the wheels' and
        supports' normal loads."""
        return self._normal.copy()

    @property
    def roller_sines(self) -> np.ndarray:
        """``|sin γ_k|`` (n_w,): a wheel's floor force is ``|λ_k| / |sin γ_k|``."""
        return self._sin.copy()

    def _wheel_rows(self, q: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(b_w, H_w S_pin)``: the wheels' rows of the unreduced dynamics, ``(H a + b)_w =
        b_w + H_w S_pin z̈``."""
        robot, m, d = self.robot, self.robot.model, self._data
        qp = robot.to_pinocchio(q)
        H = pin.crba(m, d, qp)
        H = np.triu(H) + np.triu(H, 1).T
        b = pin.nonLinearEffects(m, d, qp, self._S_pin @ dz)
        return b[self._iw], H[self._iw] @ self._S_pin

    def affine(
        self, q: np.ndarray, dz: np.ndarray, M: np.ndarray, CG: np.ndarray, Minv: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(f0, G)`` with ``f = f0 + G T`` = ``[λ_1 … λ_nw, N_1 … N_nw, N_s…]`` [N] at ``(q, ż)``
        for the actuators' torques ``T`` (n_act,)."""
        robot = self.robot
        Minv = np.linalg.inv(M) if Minv is None else Minv
        A = robot.actuation
        ddz0, ddz_T = -Minv @ CG, Minv @ A  # z̈ = ddz0 + ddz_T T
        bw, HwS = self._wheel_rows(q, dz)
        E = np.zeros((self.n_wheels, robot.n_act))
        E[np.arange(self.n_wheels), np.arange(self.n_wheels)] = 1.0
        lam0 = (bw + HwS @ ddz0) / self._sr
        lamT = (HwS @ ddz_T - E) / self._sr[:, None]
        W0, Wa = self._wrench(q, dz)
        N0 = self._normal @ (W0 + Wa @ ddz0)[[2, 3, 4]]
        NT = self._normal @ (Wa @ ddz_T)[[2, 3, 4]]
        return np.concatenate([lam0, N0]), np.vstack([lamT, NT])

    def forces(self, q: np.ndarray, dz: np.ndarray, tau: np.ndarray) -> GroundForces:
        """The floor's forces while the actuators' torques ``tau`` (n_act,) act at ``(q, ż)``:
        per wheel ``[longitudinal, lateral, normal]`` [N] in the platform frame."""
        M, CG = self.robot.mass_and_bias(q, dz)
        f0, G = self.affine(q, dz, M, CG)
        return self.forces_of(f0 + G @ np.asarray(tau, float))

    def forces_of(self, f: np.ndarray) -> GroundForces:
        """:class:`~mobman_pin.model.ground.GroundForces` of the output vector of :meth:`affine`."""
        nw = self.n_wheels
        lam, normal = f[:nw], f[nw : 2 * nw]
        wheels = np.column_stack([-lam, lam * self._cot, normal])
        return GroundForces(wheels, np.asarray(f[2 * nw :], dtype=float))

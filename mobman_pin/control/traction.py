"""The floor's limits as rows of the constraint stack (:mod:`mobman_pin.control.constraint_stack`):
the ideal model's ground forces, affine in the torques at a step, kept inside each wheel's friction
cone and above a lift-off margin — :class:`TractionConstraint` for a differential drive (rows in
``τ``), :class:`MecanumTractionConstraint` for a holonomic base (rows in the actuators' torques
``T``: each mecanum wheel's floor force depends on its own torque)."""

from __future__ import annotations

import math

import numpy as np

from ..model.ground import GroundModel
from ..model.mecanum_ground import MecanumGroundModel
from ..ops import ops_of
from .constraint_stack import Priority

__all__ = ["MecanumTractionConstraint", "TractionConstraint"]


class TractionConstraint:
    """The floor's limits as linear inequalities on the torques: ``C τ ≤ d`` at one step.

    With the ideal model's ground forces ``f = f0 + G τ`` (:meth:`GroundModel.affine`), the
    friction cone of each wheel, linearised as the inscribed square pyramid, and a lift-off
    margin on every support:

    .. code-block:: text

        |F_long,k| ≤ μ/√2 · N_k   (each wheel),       |F_y| ≤ μ/√2 · (N_R + N_L)   (the lateral
        force, shared in proportion to the loads),    N_i ≥ N_min,i   (wheels and supports)

    so that ``‖F_t,k‖ ≤ μ N_k`` holds for each wheel.

    Args:
        ground: The robot's :class:`~mobman_pin.model.ground.GroundModel`.
        mu: The friction coefficient the controller may use (``traction_limit``).
        min_load: ``N_min`` [N]: one number for every support, or one per support (2 + k).
    """

    name = "traction"
    priority = Priority.TRACTION

    def __init__(self, ground: GroundModel, mu: float, min_load: float | np.ndarray) -> None:
        self.ground = ground
        self.mu = float(mu)
        n = ground.n_out
        self.min_load = np.broadcast_to(np.asarray(min_load, dtype=float), (n - 3,)).copy()
        m = self.mu / math.sqrt(2.0)
        E = np.zeros((6 + n - 3, n))  # rows on f = [F_R, F_L, F_y, N_R, N_L, N_s…]
        for k in (0, 1):  # wheel k: ±F_k − μ/√2 N_k ≤ 0
            E[2 * k : 2 * k + 2, k] = (1.0, -1.0)
            E[2 * k : 2 * k + 2, 3 + k] = -m
        E[4, 2], E[4, 3], E[4, 4] = 1.0, -m, -m
        E[5, 2], E[5, 3], E[5, 4] = -1.0, -m, -m
        E[6:, 3:] = -np.eye(n - 3)
        self._E = E
        self._d = np.concatenate([np.zeros(6), -self.min_load])
        self._split = ground.split_matrix

    def rows(self, step) -> tuple[np.ndarray, np.ndarray]:
        """``(C, d)`` with ``C τ ≤ d`` at the step's state: the floor's wrench ``W0 + Wa z̈`` of the
        step's model (numeric or symbolic, :class:`~mobman_pin.model.step_model.StepModel`) split
        into the wheels' and supports' forces, ``f = f0 + G τ``."""
        W0, Wa = step.model.floor_wrench()
        o = ops_of(step.M)
        E, split = o.const(self._E), o.const(self._split)
        G = split @ (Wa @ step.Minv)
        f0 = split @ (W0 - Wa @ (step.Minv @ step.CG))
        return E @ G, o.const(self._d) - E @ f0


class MecanumTractionConstraint:
    """The floor's limits of a holonomic base as rows in the actuators' torques, ``C T ≤ d``.

    A mecanum wheel's floor force lies along its roller axis (:mod:`mobman_pin.model.mecanum_ground`),
    so its friction cone is exact as two rows, no pyramid: ``±λ_k ≤ μ |sin γ_k| N_k``
    (``‖F_k‖ = |λ_k| / |sin γ_k| ≤ μ N_k``), and ``N_i ≥ N_min,i`` on every wheel and support.

    Args:
        ground: The robot's :class:`~mobman_pin.model.mecanum_ground.MecanumGroundModel`.
        mu: The friction coefficient the controller may use (``traction_limit``).
        min_load: ``N_min`` [N]: one number, or one per wheel and support.
    """

    name = "traction"
    priority = Priority.TRACTION
    #: Its rows are in the actuators' torques ``T`` (the stack composes the others with ``Sᵀ E``).
    in_actuators = True

    def __init__(self, ground: MecanumGroundModel, mu: float, min_load: float | np.ndarray) -> None:
        self.ground = ground
        self.mu = float(mu)
        nw, n = ground.n_wheels, ground.n_out
        self.min_load = np.broadcast_to(np.asarray(min_load, dtype=float), (n - nw,)).copy()
        E = np.zeros((2 * nw + n - nw, n))  # rows on f = [λ_1…λ_nw, N_1…N_nw, N_s…]
        k = np.arange(nw)
        E[2 * k, k], E[2 * k + 1, k] = 1.0, -1.0
        E[2 * k, nw + k] = E[2 * k + 1, nw + k] = -self.mu * ground.roller_sines
        E[2 * nw :, nw:] = -np.eye(n - nw)
        self._E = E
        self._d = np.concatenate([np.zeros(2 * nw), -self.min_load])
        self._nw = nw
        self._A = ground.robot.actuation  # Sᵀ E: z̈ = M⁻¹ (Sᵀ E T − C − G)
        self._sr = ground.roller_scales  # each wheel's s r
        self._normal = ground.normal_map  # (F_z, M_x, M_y) → the normal loads
        self._own = np.eye(nw, ground.robot.n_act)  # a wheel's own drive torque among T

    def rows(self, step) -> tuple[np.ndarray, np.ndarray]:
        """``(C, d)`` with ``C T ≤ d`` at the step's state: each wheel's roller-axis force
        ``λ = ((H a + b)_w − T_w) / (s r)`` from the unreduced dynamics and the normal loads from
        the floor's wrench, both affine in ``T`` through ``z̈ = M⁻¹ (Sᵀ E T − C − G)``, from the
        step's model (numeric or symbolic, :class:`~mobman_pin.model.step_model.StepModel`;
        :meth:`MecanumGroundModel.affine <mobman_pin.model.mecanum_ground.MecanumGroundModel.affine>`
        is the same forces)."""
        o, nw = ops_of(step.M), self._nw
        b, HS = step.model.actuated_torques()
        W0, Wa = step.model.floor_wrench()
        ddz0 = -(step.Minv @ step.CG)
        ddz_T = step.Minv @ o.const(self._A)  # z̈ = ddz0 + ddz_T T
        inv_sr = o.const(1.0 / self._sr)
        HwS = HS[:nw, :]
        lam0 = (b[:nw] + HwS @ ddz0) * inv_sr
        lamT = o.scale_rows(inv_sr, HwS @ ddz_T - o.const(self._own))
        normal = o.const(self._normal)
        N0 = normal @ (W0 + Wa @ ddz0)[2:5]
        NT = normal @ (Wa @ ddz_T)[2:5, :]
        E = o.const(self._E)
        return E @ o.vstack([lamT, NT]), o.const(self._d) - E @ o.concat([lam0, N0])

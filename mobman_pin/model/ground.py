"""Ground reaction forces of the ideal model: what the floor must supply for the motion to happen.

The ideal model rolls without slipping whatever force that takes. These are the forces: per
driven wheel, longitudinal, lateral and normal [N] in the platform frame, and a normal force
per passive support (caster) — the numbers a real floor must be able to give.

**How.** The floor's total wrench on the robot follows from Newton-Euler for the whole system,
with Pinocchio's centroidal dynamics (the bodies' motion, any joint model): with ``h_G`` the
centroidal momentum (``ḣ_G = A_G a + Ȧ_G v``, affine in the accelerations ``a = S_pin z̈``),

.. code-block:: text

    Σ F_i = L̇ − m g,        Σ (p_i − o) × F_i = K̇_G + (c − o) × Σ F_i,

about the planar frame's origin ``o`` on the ground, expressed in the platform frame. The
contacts are points on the ground (z = 0): the two wheels at ``(x_a, y_R)``, ``(x_a, y_L)`` and
the supports at their ``(x_s, y_s)``. Then

- the longitudinal forces ``F_R``, ``F_L`` and the total lateral force ``F_y`` follow from the
  three in-plane equations (``F_x``, ``F_y``, ``M_z``; the supports are frictionless), the same
  numbers as the KKT multipliers of the rolling and no-side-slip constraints
  (``tests/test_ground.py`` checks it);
- the normal forces follow from ``F_z``, ``M_x``, ``M_y``. With one support they are determinate;
  with more (TIAGo's four casters) they are not, and **the minimum-norm solution is taken: the
  loads of supports that behave as equal springs on a rigid platform** (they are affine in the
  contact positions, ``N_i = α + β y_i − γ x_i``);
- **the lateral force is shared by the two wheels in proportion to their normal loads**
  (statically indeterminate too: both wheels act on the same line): both then use the same
  fraction of their load.

Everything is affine in the torques at a given state (``z̈ = M⁻¹ (τ − C − G)``):
:meth:`GroundModel.affine` gives that map, which the traction limits of the ``qp`` mechanism use.

**Supports** are read from the collision model: every sphere whose lowest point is within 1 mm
of the ground at the neutral pose and that is not on a driven wheel (the paper robot's caster,
TIAGo's four casters). A sphere that hangs above the ground (the paper robot's tip-stop) is not a
support of the ideal model.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import ModelError
from .robot import MobileManipulator
from .step_model import floor_wrench_affine, platform_wrench

__all__ = ["ChassisSphere", "GroundForces", "GroundModel", "chassis_spheres", "support_points"]

#: Gravitational acceleration [m/s²] (Pinocchio's default model.gravity).
_G = 9.81
#: Lowest point of a sphere within this height of the ground [m]: a support.
_TOUCH = 1e-3


class GroundForces(NamedTuple):
    """The floor's forces on the robot at one state.

    Attributes:
        wheels: (2, 3): per driven wheel (right, left), ``[longitudinal, lateral, normal]`` [N] in
            the platform frame (longitudinal along the heading, lateral to its left, normal up).
        supports: (k,) normal force of each passive support [N].
    """

    wheels: np.ndarray
    supports: np.ndarray

    @property
    def friction_required(self) -> float:
        """``max_k ‖(F_long, F_lat)_k‖ / F_normal,k`` over the wheels (inf if a wheel is not loaded)."""
        t = np.hypot(self.wheels[:, 0], self.wheels[:, 1])
        n = self.wheels[:, 2]
        if np.any(n <= 0.0):
            return math.inf
        return float(np.max(t / n))


class ChassisSphere(NamedTuple):
    """A collision sphere on the chassis (a caster, a tip-stop).

    Attributes:
        name: The collision object's name.
        center: Its centre (3,) [m] in the platform frame (the planar joint's, on the ground).
        radius: Its radius [m].
    """

    name: str
    center: np.ndarray
    radius: float


def chassis_spheres(robot: MobileManipulator) -> list[ChassisSphere]:
    """The collision spheres attached to the chassis (the planar joint's body, locked joints merged)."""
    cm = robot.collision_model
    if cm is None:
        return []
    m = robot.model
    planar = next(j for j in range(1, m.njoints) if m.joints[j].shortname() == "JointModelPlanar")
    return [
        ChassisSphere(obj.name, obj.placement.translation.copy(), float(obj.geometry.radius))
        for obj in cm.geometryObjects
        if obj.parentJoint == planar and type(obj.geometry).__name__ == "Sphere"
    ]


def support_points(robot: MobileManipulator) -> np.ndarray:
    """The passive supports (k, 2): ``(x, y)`` [m] in the platform frame of every collision sphere
    on the chassis that touches the ground (within 1 mm) at the neutral pose (module docstring)."""
    pts = [s.center[:2] for s in chassis_spheres(robot) if abs(s.center[2] - s.radius) <= _TOUCH]
    return np.array(pts, dtype=float).reshape(-1, 2)


class FloorWrench:
    """The floor's total wrench on a robot in its ideal motion, and the normal loads it puts on
    contact points (module docstring): what every base's ground model shares.

    Args:
        robot: The robot.
        wheels: The driven wheels' contact points ``(x, y)`` (n_w, 2) [m] in the platform frame.
        supports: Passive supports ``(x, y)`` (k, 2) [m] (default: :func:`support_points`).

    Raises:
        ModelError: If the contacts cannot carry a vertical load (all on one line).
    """

    def __init__(
        self, robot: MobileManipulator, wheels: np.ndarray, supports: np.ndarray | None = None
    ) -> None:
        self.robot = robot
        self.supports = (
            support_points(robot) if supports is None else np.asarray(supports, float).reshape(-1, 2)
        )
        self.points = np.vstack([np.asarray(wheels, float).reshape(-1, 2), self.supports])
        xs, ys = self.points[:, 0], self.points[:, 1]
        # Normal loads from (F_z, M_x, M_y): rows [1, y_i, −x_i]; minimum-norm solution.
        A = np.vstack([np.ones(len(xs)), ys, -xs])
        if np.linalg.matrix_rank(A) < 3 and len(self.supports) > 0:
            raise ModelError(f"the wheels and supports of {robot.name!r} are on one line: no stable support")
        self._normal = np.linalg.pinv(A)  # (n_w + k, 3)
        self._data = robot.model.createData()
        self._mass = float(sum(body.mass for body in robot.model.inertias))
        self._S_pin = robot.S_pin
        self._weight = np.array([0.0, 0.0, self._mass * _G])  # −m g

    def run_forces(self, q, dz, tau, floor_wrench: np.ndarray | None = None) -> np.ndarray:
        """The floor's force on each wheel (N, n_w, 3) ``[longitudinal, lateral, normal]`` [N] in
        the platform frame along a recorded run: :meth:`forces` at each step's state and torque."""
        return np.array([self.forces(*step).wheels for step in zip(q, dz, tau, strict=True)])

    @property
    def mass(self) -> float:
        """Total mass of the robot [kg]."""
        return self._mass

    def _wrench(self, q: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Floor wrench ``W = W0 + Wa z̈`` (6,) [N, N·m] in the platform frame, about ``o`` on the ground."""
        robot = self.robot
        pose = (float(q[0]), float(q[1]), float(q[2]))
        return floor_wrench_affine(robot.model, self._data, robot.to_pinocchio(q), pose, self._S_pin, dz)

    def _wrench_at(self, q: np.ndarray, dz: np.ndarray, ddz: np.ndarray) -> np.ndarray:
        """The floor wrench (6,) for the motion ``(q, ż, z̈)``: one Pinocchio pass."""
        robot, m, d = self.robot, self.robot.model, self._data
        Sp = self._S_pin
        dh = pin.computeCentroidalMomentumTimeVariation(m, d, robot.to_pinocchio(q), Sp @ dz, Sp @ ddz)
        return platform_wrench(
            d.com[0], (float(q[0]), float(q[1]), float(q[2])), dh.linear + self._weight, dh.angular
        )


class GroundModel(FloorWrench):
    """Ground reaction forces of a robot's ideal motion (module docstring).

    Args:
        robot: The robot.
        supports: Passive supports ``(x, y)`` (k, 2) [m] in the platform frame; by default read
            from the robot's collision model (:func:`support_points`). With none, the two wheels
            must carry the robot alone, which they can only if its mass is on the axle.

    Raises:
        ModelError: If the supports and wheels cannot carry a vertical load (all on one line).
    """

    def __init__(self, robot: MobileManipulator, supports: np.ndarray | None = None) -> None:
        if robot.holonomic:
            raise ModelError(
                f"GroundModel is a differential drive's; {robot.name!r} has mecanum wheels "
                "(mobman_pin.model.mecanum_ground.MecanumGroundModel)"
            )
        g = robot.geometry
        super().__init__(robot, [[g.x_axle, g.y_right], [g.x_axle, g.y_left]], supports)
        # Tangential from (F_x, M_z − x_a F_y): [[1, 1], [−y_R, −y_L]] [F_R, F_L]ᵀ.
        self._tangent = np.linalg.inv(np.array([[1.0, 1.0], [-g.y_right, -g.y_left]]))
        self._x_axle = g.x_axle
        #: Number of outputs of :meth:`affine`: ``[F_R, F_L, F_y, N_R, N_L, N_s1 … N_sk]``.
        self.n_out = 5 + len(self.supports)
        self.n_wheels = 2

    @property
    def split_matrix(self) -> np.ndarray:
        """The linear map (n_out, 6) from the floor wrench to ``[F_R, F_L, F_y, N_R, N_L, N_s…]``."""
        return self._split(np.eye(6))

    def _split(self, W: np.ndarray) -> np.ndarray:
        """``[F_R, F_L, F_y, N_R, N_L, N_s…]`` of wrenches ``W`` (6,) or (6, n): linear."""
        Fx, Fy, Fz, Mx, My, Mz = W
        FR, FL = self._tangent @ np.array([Fx, Mz - self._x_axle * Fy])
        N = self._normal @ np.array([Fz, Mx, My])
        return np.concatenate([np.array([FR, FL, Fy]).reshape(3, -1), np.atleast_2d(N).reshape(len(N), -1)])

    def affine(
        self, q: np.ndarray, dz: np.ndarray, M: np.ndarray, CG: np.ndarray, Minv: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(f0, G)`` with ``f = f0 + G τ`` = ``[F_R, F_L, F_y, N_R, N_L, N_s…]`` [N] at ``(q, ż)``.

        Args:
            q: Configuration (5 + n,).
            dz: Feasible velocity (h,) [rad/s].
            M: Reduced inertia (h, h).
            CG: ``C + G`` (h,) [N·m].
            Minv: ``M⁻¹`` if already known.
        """
        W0, Wa = self._wrench(q, dz)
        Minv = np.linalg.inv(M) if Minv is None else Minv
        G = self._split(Wa @ Minv)
        f0 = self._split(W0 - Wa @ (Minv @ CG)).ravel()
        return f0, G

    def of_accelerations(self, q: np.ndarray, dz: np.ndarray, ddz: np.ndarray) -> GroundForces:
        """The forces for the motion ``(q, ż, z̈)``."""
        return self.forces_of(self._split(self._wrench_at(q, dz, np.asarray(ddz, float))).ravel())

    def forces(self, q: np.ndarray, dz: np.ndarray, tau: np.ndarray) -> GroundForces:
        """The forces while the torques ``tau`` act at ``(q, ż)`` (the ideal model's z̈)."""
        return self.of_accelerations(
            q, dz, self.robot.constrained_acceleration(q, dz, np.asarray(tau, float))
        )

    def forces_of(self, f: np.ndarray) -> GroundForces:
        """:class:`GroundForces` of the output vector ``[F_R, F_L, F_y, N_R, N_L, N_s…]``."""
        FR, FL, Fy, NR, NL = (float(x) for x in f[:5])
        total = NR + NL
        share = (NR / total, NL / total) if total > 0 else (0.5, 0.5)
        wheels = np.array([[FR, Fy * share[0], NR], [FL, Fy * share[1], NL]])
        return GroundForces(wheels, np.asarray(f[5:], dtype=float))

    def run_forces(self, q, dz, tau, floor_wrench: np.ndarray | None = None) -> np.ndarray:
        """:meth:`FloorWrench.run_forces`; from the run's floor wrenches (:meth:`wheel_forces`) when
        the engine recorded them."""
        if floor_wrench is not None:
            return self.wheel_forces(floor_wrench)
        return super().run_forces(q, dz, tau)

    def wheel_forces(self, W: np.ndarray) -> np.ndarray:
        """Per-wheel forces (n, 2, 3) ``[longitudinal, lateral, normal]`` [N] of floor wrenches
        ``W`` (n, 6) in the platform frame about ``o``: :meth:`forces_of` for many steps at once
        (the lateral force shared in proportion to the loads; equally where they sum to ≤ 0)."""
        W = np.asarray(W, dtype=float).reshape(-1, 6)
        FR, FL, Fy, NR, NL = self._split(W.T)[:5]
        total = NR + NL
        loaded = total > 0
        safe = np.where(loaded, total, 1.0)
        out = np.empty((len(W), 2, 3))
        out[:, 0] = np.column_stack([FR, Fy * np.where(loaded, NR / safe, 0.5), NR])
        out[:, 1] = np.column_stack([FL, Fy * np.where(loaded, NL / safe, 0.5), NL])
        return out

    def static_loads(self, q: np.ndarray) -> np.ndarray:
        """Normal loads ``[N_R, N_L, N_s…]`` [N] at rest at ``q``."""
        f = self.of_accelerations(q, np.zeros(self.robot.h), np.zeros(self.robot.h))
        return np.concatenate([f.wheels[:, 2], f.supports])

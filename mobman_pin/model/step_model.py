"""What a limit may ask of the robot at a step, beyond :class:`~mobman_pin.control.limits.LimiterInput`'s
``M``, ``C + G`` and the task: any frame's pose, Jacobian and drift, and the floor's wrench.

One interface, two implementations: :class:`NumericStepModel` (Pinocchio, for the reference engine
and the Python limiter) and :class:`SymbolicStepModel` (CasADi, from
:class:`~mobman_pin.model.symbolic.SymbolicRobot`, for the compiled loop). A limit that writes its
rows against it is traced like the built-in ones (docs/extending.md). Both are lazy: a step whose
limits ask nothing costs nothing.

Conventions (both implementations, to rounding):

- ``frame(name)`` → :class:`FrameMotion` ``(R, p, J, drift)``: the frame's world rotation and
  position, its Jacobian ``J`` (6, h) with ``[v; ω] = J ż`` (world axes, at the frame's origin,
  Pinocchio's ``LOCAL_WORLD_ALIGNED``), and ``drift`` (6,): the classical acceleration of its
  origin and its angular acceleration at ``z̈ = 0``, so that ``[a; α] = J z̈ + drift`` (no gravity).
- ``floor_wrench()`` → ``(W0, Wa)``: the floor's wrench on the robot ``W = W0 + Wa z̈`` (6,) [N,
  N·m] in the platform frame about its origin on the ground
  (:class:`~mobman_pin.model.ground.GroundModel`'s module docstring).
- ``actuated_torques()`` → ``(b, HS)``: the actuated joints' torques of the unreduced dynamics,
  ``(H a + b)_act = b + HS z̈`` (n_act,) [N·m] with ``a = S_pin z̈`` (the rotors' armature in ``H``),
  before the rolling constraints' forces share them out.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from ..errors import ConfigError

__all__ = [
    "FrameMotion",
    "NumericStepModel",
    "StepModel",
    "SymbolicStepModel",
    "floor_wrench_affine",
    "platform_wrench",
]

_G = 9.81
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class FrameMotion(NamedTuple):
    """A frame at a step (module docstring).

    Attributes:
        R: World rotation (3, 3).
        p: World position (3,) [m].
        J: ``[v; ω] = J ż`` (6, h), world axes at the frame's origin.
        drift: ``[a; α]`` at ``z̈ = 0`` (6,) [m/s², rad/s²]: ``[a; α] = J z̈ + drift``.
    """

    R: Any
    p: Any
    J: Any
    drift: Any


class StepModel(Protocol):
    """The robot at one step, as a limit may ask it (module docstring)."""

    def frame(self, name: str) -> FrameMotion:
        """The frame ``name``'s pose, Jacobian and drift."""
        ...

    def floor_wrench(self) -> tuple[Any, Any]:
        """``(W0, Wa)`` with the floor's wrench ``W = W0 + Wa z̈``."""
        ...

    def actuated_torques(self) -> tuple[Any, Any]:
        """``(b, HS)`` with the actuated joints' unreduced torques ``b + HS z̈``."""
        ...


def frame_id(model: pin.Model, name: str, robot_name: str) -> int:
    """The Pinocchio frame id of ``name`` (ConfigError listing the body frames if there is none)."""
    if not model.existFrame(name):
        frames = ", ".join(f.name for f in model.frames if f.type == pin.FrameType.BODY)
        raise ConfigError(f"{robot_name!r} has no frame named {name!r}; its body frames: {frames}")
    return model.getFrameId(name)


def floor_wrench_affine(
    model: pin.Model, data: pin.Data, qp: np.ndarray, pose: tuple[float, float, float], S_pin: np.ndarray, dz
) -> tuple[np.ndarray, np.ndarray]:
    """The floor's wrench ``W = W0 + Wa z̈`` (6,) in the platform frame about ``o`` on the ground,
    from Pinocchio's centroidal dynamics at the Pinocchio configuration ``qp`` and the platform's
    ``pose = (x, y, φ)``: ``Σ F = L̇ − m g``, ``Σ (p − o) × F = K̇_G + (c − o) × Σ F``."""
    Ag = pin.computeCentroidalMap(model, data, qp) @ S_pin  # (6, h), world-aligned, at the COM
    dh0 = pin.computeCentroidalMomentumTimeVariation(model, data, qp, S_pin @ dz, np.zeros(model.nv))
    com = data.com[0]
    W0 = platform_wrench(com, pose, dh0.linear + np.array([0.0, 0.0, data.mass[0] * _G]), dh0.angular)
    return W0, platform_wrench(com, pose, Ag[:3], Ag[3:])


def platform_wrench(
    com: np.ndarray, pose: tuple[float, float, float], F: np.ndarray, K: np.ndarray
) -> np.ndarray:
    """The wrench ``[Σ F, Σ (p − o) × F]`` in the platform frame (``pose = (x, y, φ)``, ``o`` its
    origin on the ground) from ``F = L̇ − m g`` and ``K = K̇_G`` about the COM ``com`` (world
    axes): vectors (3,), or the columns (3, h) of an affine map's part."""
    x, y, phi = pose
    r = com - np.array([x, y, 0.0])
    c, s = math.cos(phi), math.sin(phi)
    Rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world → platform
    rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])  # r × ·
    return np.concatenate([Rt @ F, Rt @ (K + rx @ F)])


class NumericStepModel:
    """:class:`StepModel` of a :class:`~mobman_pin.model.robot.MobileManipulator` at ``(q, ż)``
    (Pinocchio; its kinematics computed on the first question, once per step).

    Args:
        robot: The robot.
        data: A Pinocchio ``Data`` of its model to compute in (the robot's scratch data).
        q: Configuration (nq,).
        dz: Feasible velocity (h,).
    """

    def __init__(self, robot: Any, data: pin.Data, q: np.ndarray, dz: np.ndarray) -> None:
        self._robot, self._data, self._q, self._dz = robot, data, q, dz
        self._kinematics = False

    def _ready(self) -> None:
        if self._kinematics:
            return
        robot, m, d = self._robot, self._robot.model, self._data
        qp = robot.to_pinocchio(self._q)
        pin.forwardKinematics(m, d, qp, robot.S_pin @ self._dz, np.zeros(m.nv))
        pin.computeJointJacobians(m, d, qp)
        pin.updateFramePlacements(m, d)
        self._kinematics = True

    def frame(self, name: str) -> FrameMotion:
        m, d = self._robot.model, self._data
        fid = frame_id(m, name, self._robot.name)
        self._ready()
        oMf = d.oMf[fid]
        J = pin.getFrameJacobian(m, d, fid, _LWA) @ self._robot.S_pin
        acc = pin.getFrameClassicalAcceleration(m, d, fid, _LWA)
        drift = np.concatenate([acc.linear, acc.angular])
        return FrameMotion(oMf.rotation.copy(), oMf.translation.copy(), J, drift)

    def floor_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        robot, q = self._robot, self._q
        qp = robot.to_pinocchio(q)
        self._kinematics = False  # the centroidal pass overwrites the kinematics
        return floor_wrench_affine(
            robot.model, self._data, qp, (float(q[0]), float(q[1]), float(q[2])), robot.S_pin, self._dz
        )

    def actuated_torques(self) -> tuple[np.ndarray, np.ndarray]:
        robot, m, d = self._robot, self._robot.model, self._data
        qp = robot.to_pinocchio(self._q)
        self._kinematics = False  # crba's pass overwrites the kinematics
        H = pin.crba(m, d, qp)
        H = np.triu(H) + np.triu(H, 1).T
        Sp, iv = robot.S_pin, robot.actuated_velocity_indices
        b = pin.nonLinearEffects(m, d, qp, Sp @ self._dz)
        return b[iv], H[iv] @ Sp


class SymbolicStepModel:
    """:class:`StepModel` of a :class:`~mobman_pin.model.symbolic.SymbolicRobot` at symbolic
    ``(q, ż)``: the same quantities as CasADi expressions (the joints' motions of
    :meth:`~mobman_pin.model.symbolic.SymbolicRobot.joint_motions`, moved to the frame)."""

    def __init__(self, sym_robot: Any, q: Any, dz: Any) -> None:
        self._robot, self._q, self._dz = sym_robot, q, dz

    def frame(self, name: str) -> FrameMotion:
        import casadi as ca

        m = self._robot.robot.model
        f = m.frames[frame_id(m, name, self._robot.name)]
        j = int(f.parentJoint)
        if j == 0:  # the world frame's children do not move
            R, p = ca.DM(f.placement.rotation), ca.DM(f.placement.translation)
            return FrameMotion(R, p, ca.SX.zeros(6, self._robot.h), ca.SX.zeros(6))
        Rj, pj, v, w, a, al, J = self._robot.joint_motions(self._q, self._dz, (j,))[j]
        r = Rj @ ca.DM(f.placement.translation)
        Jv, Jw = J[:3, :], J[3:, :]
        Jf = ca.vertcat(Jv - ca.skew(r) @ Jw, Jw)  # v_f = v + ω × r
        acc = a + ca.cross(al, r) + ca.cross(w, v + ca.cross(w, r))  # classical, at z̈ = 0
        return FrameMotion(Rj @ ca.DM(f.placement.rotation), pj + r, Jf, ca.vertcat(acc, al))

    def actuated_torques(self) -> tuple[Any, Any]:
        return self._affine(self._robot.actuated_torques)

    def floor_wrench(self) -> tuple[Any, Any]:
        return self._affine(self._robot.floor_wrench)

    def _affine(self, of) -> tuple[Any, Any]:
        """``(y0, Y)`` with ``of(q, ż, z̈) = y0 + Y z̈`` (affine in z̈)."""
        import casadi as ca

        a = ca.SX.sym("ddz", self._robot.h)
        W = of(self._q, self._dz, a)
        Wa = ca.jacobian(W, a)
        return ca.substitute(W, a, ca.DM.zeros(a.shape[0])), Wa

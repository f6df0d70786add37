"""The constraint layer of a holonomic platform on mecanum (or omni) wheels.

A mecanum wheel carries passive rollers on its rim; the roller touching the floor turns freely
about its own axis, so the contact can slide along the roller's rolling direction and only the
velocity along the roller's **axis** is tied to the wheel's rate. With the wheel ``k`` centred at
``(x_k, y_k)`` in the platform frame, spinning about ``±y`` (``s_k``, the sign that makes a positive
rate drive the platform forward), radius ``r`` and the roller axis at the **roller angle** ``γ_k``
from the wheel's axle (45° on usual mecanum wheels, 90° for an omni wheel), no slip along the
roller axis ``a_k = (−sin γ_k, cos γ_k)`` gives one Pfaffian constraint per wheel:

.. code-block:: text

    v_c,k = (v_x − ω y_k,  v_y + ω x_k)          the wheel centre's velocity
    v_c,k · a_k = −s_k r sin γ_k θ̇_k   ⇔   θ̇_k = s_k (v_x − v_y cot γ_k − ω (y_k + x_k cot γ_k)) / r

The base's feasible velocities are its own twist ``[v_x, v_y, ω]`` (body frame, Pinocchio's planar
velocity): every twist is feasible when the wheel-rate map ``W`` (n_w, 3) above has rank 3, and
the wheel rates follow, ``θ̇ = W [v_x, v_y, ω]``. With four wheels the base is over-actuated:
``Wᵀ`` maps four wheel torques onto three twist components, and which of the torques that give
one generalized force is applied is the limiter's choice (:mod:`mobman_pin.control.limits`).

The roller's orientation is not in a URDF: it is the user's declaration (``γ_k`` per wheel). On
the usual "X" arrangement (rollers of the front-left and rear-right wheels at +45°, the others at
−45°), ``θ̇ = (v_x ∓ v_y ∓ (l_x + l_y) ω) / r``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np

from ..errors import ModelError

__all__ = ["MecanumGeometry", "MecanumWheel", "OverActuation", "WheelKind"]


class WheelKind(str, Enum):
    """Kinds of driven wheels (passive supports are the ground model's, :mod:`~mobman_pin.model.ground`)."""

    STANDARD = "standard"  #: rolls, no side slip (a differential drive's wheels)
    MECANUM = "mecanum"  #: only the velocity along the roller axis is constrained (90°: omni)


class OverActuation(NamedTuple):
    """How the actuators' torques ``T`` (n_act,) of an over-actuated base act on ``ż``:
    ``τ = Sᵀ E T``, and what follows from that map (built once, :meth:`of`).

    Attributes:
        matrix: ``Sᵀ E`` (h, n_act).
        allocation: Its pseudo-inverse (n_act, h): the least-norm torques of a generalized force.
        internal: ``I − (Sᵀ E)⁺ Sᵀ E`` (n_act, n_act): the projector onto the internal forces (the
            torques that give no generalized force: the wheels pushing against each other).
    """

    matrix: np.ndarray
    allocation: np.ndarray
    internal: np.ndarray

    @classmethod
    def of(cls, matrix: np.ndarray) -> OverActuation:
        """The maps of ``Sᵀ E`` (h, n_act)."""
        matrix = np.asarray(matrix, dtype=float)
        allocation = np.linalg.pinv(matrix)
        return cls(matrix, allocation, np.eye(matrix.shape[1]) - allocation @ matrix)

    def limits(self, torque_limits: np.ndarray) -> np.ndarray:
        """The bounds (h,) of the generalized forces the torque box ``|T| ≤ torque_limits``
        reaches on each entry of ``ż`` alone, ``|Sᵀ E| torque_limits``."""
        return np.abs(self.matrix) @ torque_limits


@dataclass(frozen=True)
class MecanumWheel:
    """One mecanum wheel in the platform frame.

    Attributes:
        x: Longitudinal position of the centre [m].
        y: Lateral position of the centre [m].
        r: Radius [m].
        roller_angle: ``γ``, the roller axis's angle from the wheel's axle [rad], in (−π/2, π/2]
            without 0 (45°: mecanum, 90°: omni).
        s: +1 if a positive rate drives the platform forward, else −1.
    """

    x: float
    y: float
    r: float
    roller_angle: float
    s: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.r) and self.r > 0):
            raise ModelError(f"wheel radius must be a positive finite number [m], got {self.r!r}")
        g = self.roller_angle
        if not (math.isfinite(g) and 1e-6 < abs(g) <= math.pi / 2 + 1e-12):
            raise ModelError(
                f"roller_angle must be in (−π/2, π/2] without 0 [rad] (45° = 0.785: mecanum, "
                f"90° = 1.571: omni), got {g!r}"
            )
        if self.s not in (1.0, -1.0):
            raise ModelError(f"the spin sign s must be +1 or -1, got {self.s!r}")

    def row(self) -> np.ndarray:
        """``W``'s row of this wheel: ``θ̇ = row · [v_x, v_y, ω]`` [rad/m, rad/rad]."""
        cot = math.cos(self.roller_angle) / math.sin(self.roller_angle)
        return self.s / self.r * np.array([1.0, -cot, -(self.y + self.x * cot)])


@dataclass(frozen=True)
class MecanumGeometry:
    """The wheels of a holonomic platform, in the platform (planar-joint) frame.

    Attributes:
        wheels: The wheels, in the order of their angles in ``q``.
    """

    wheels: tuple[MecanumWheel, ...]

    #: The base's entries of ``ż``: its body-frame twist.
    n_base = 3
    holonomic = True
    velocity_names = ("v_x", "v_y", "omega")
    #: What its wheels are called in a robot's description.
    wheels_label = "mecanum wheels"
    #: ``q`` and ``ż`` as a check's message describes them.
    q_layout = "= [x, y, φ, wheel angles…, θ_1 … θ_n]"
    dz_layout = "= [v_x, v_y, ω, θ̇_1 … θ̇_n]"

    #: Whether the platform can move along its path with any heading (it can: sideways too).
    any_heading = True

    def footprint(self) -> np.ndarray:
        """The platform's outline drawn in figures: the wheels' rectangle, corners (4, 2) [m] in its frame."""
        xs, ys = [w.x for w in self.wheels], [w.y for w in self.wheels]
        (x0, x1), (y0, y1) = (min(xs), max(xs)), (min(ys), max(ys))
        return np.array([[x1, y1], [x0, y1], [x0, y0], [x1, y0]])

    def summary(self, wheel_joints: tuple[str, ...]) -> str:
        """One line for ``mobman-pin info``."""
        angles = ", ".join(
            f"{n} {math.degrees(w.roller_angle):+.0f}°"
            for n, w in zip(wheel_joints, self.wheels, strict=True)
        )
        return f"mecanum wheels, r = {self.r:.4g} m, roller angles: {angles}"

    @staticmethod
    def base_velocity_entries(planar_v: np.ndarray, wheel_v: np.ndarray) -> np.ndarray:
        """Which of Pinocchio's velocity entries are ``ż``'s base entries: the planar joint's twist."""
        return planar_v

    @staticmethod
    def base_q_index(n_wheels: int) -> np.ndarray:
        """The index in ``q`` of the coordinate each base entry of ``ż`` is the rate of: none
        (``−1``: the twist is not a coordinate's rate)."""
        return np.full(3, -1)

    def base_velocity_map(self) -> np.ndarray:
        """``ż``'s base entries as a map of the chassis' twist and the wheels' rates
        ``[v_x, v_y, ω, θ̇_1 … θ̇_nw]``, (3, 3 + n_w): they are the twist."""
        return np.hstack([np.eye(3), np.zeros((3, len(self.wheels)))])

    def slip_map(self) -> np.ndarray:
        """The rolling constraints' residual, each wheel's slip along its roller axis
        ``(W_k [v_x, v_y, ω] − θ̇_k) r_k sin γ_k`` [m/s], as a map of ``[v_x, v_y, ω, θ̇_1 … θ̇_nw]``
        (body frame), (n_w, 3 + n_w)."""
        nw = len(self.wheels)
        S = np.zeros((nw, 3 + nw))
        for k, w in enumerate(self.wheels):
            sr = w.r * math.sin(w.roller_angle)
            S[k, :3], S[k, 3 + k] = sr * w.row(), -sr
        return S

    @property
    def roller_angles(self) -> tuple[float, ...]:
        """Each wheel's roller angle ``γ`` [rad] (never 0: a wheel of rollers)."""
        return tuple(w.roller_angle for w in self.wheels)

    @property
    def wheel_labels(self) -> tuple[str, ...]:
        """How each wheel is called in a plant: its index."""
        return tuple(str(k) for k in range(len(self.wheels)))

    @staticmethod
    def over_actuation(actuation: np.ndarray) -> OverActuation:
        """How the actuators' torques ``T`` act on ``ż``: ``τ = Sᵀ E T`` (``actuation``), more
        torques than entries."""
        return OverActuation.of(actuation)

    def loader_options(self) -> dict:
        """The options that rebuild this base from the same model
        (:class:`~mobman_pin.model.robot.MobileManipulator`'s ``wheel_radius``, ``half_track``)."""
        return {"wheel_radius": None if len({w.r for w in self.wheels}) > 1 else self.r, "half_track": None}

    @staticmethod
    def torque_layout(actuator_names: tuple[str, ...]) -> str:
        """A torque's entries as a check's message describes them."""
        return f"= the torques of {list(actuator_names)} [N·m]"

    def __post_init__(self) -> None:
        if len(self.wheels) < 3:
            raise ModelError(f"a holonomic base needs at least 3 mecanum wheels, got {len(self.wheels)}")
        W = self.wheel_rate_map()
        if np.linalg.matrix_rank(W, tol=1e-9 * float(np.abs(W).max())) < 3:
            raise ModelError(
                "the mecanum wheels cannot move the base in every direction (their rate map has rank < 3): "
                f"check the roller angles {[round(w.roller_angle, 4) for w in self.wheels]} rad"
            )

    @property
    def r(self) -> float:
        """The wheels' radius [m] (their mean if they differ)."""
        return float(np.mean([w.r for w in self.wheels]))

    @property
    def half_track(self) -> float:
        """Half the lateral distance between the outermost wheel centres [m]."""
        ys = [w.y for w in self.wheels]
        return 0.5 * (max(ys) - min(ys))

    def body_twist_map(self) -> np.ndarray:
        """``[v_x, v_y, ω] = B ż_base``: the identity (3, 3), the twist is the base's ``ż``."""
        return np.eye(3)

    def wheel_rate_map(self) -> np.ndarray:
        """``W`` (n_w, 3): the wheel rates ``θ̇ = W [v_x, v_y, ω]`` [rad/m, rad/rad]."""
        return np.array([w.row() for w in self.wheels])

    def pinocchio_constraint_matrix(self) -> np.ndarray:
        """The constraints on ``[v_x, v_y, ω, θ̇_1 … θ̇_nw]`` (body frame), (n_w, 3 + n_w), constant:
        ``θ̇_k − W_k [v_x, v_y, ω] = 0`` scaled by ``s_k r_k`` (a force along the roller axis per
        unit multiplier, times ``sin γ_k``)."""
        nw = len(self.wheels)
        A = np.zeros((nw, 3 + nw))
        for k, w in enumerate(self.wheels):
            A[k, :3] = -w.s * w.r * w.row()
            A[k, 3 + k] = w.s * w.r
        return A

    def constraint_matrix(self, phi: float | np.ndarray, n_arm: int) -> np.ndarray:
        """``A(q)`` of eq. 2 on ``q̇ = [ẋ, ẏ, φ̇, θ̇_1 … θ̇_nw, θ̇_arm…]``, (n_w, 3 + n_w + n_arm); an
        array of headings (N,) gives (N, n_w, 3 + n_w + n_arm)."""
        phi = np.asarray(phi, dtype=float)
        c, s = np.cos(phi), np.sin(phi)
        A_small = self.pinocchio_constraint_matrix()
        nw = len(self.wheels)
        A = np.zeros((*phi.shape, nw, 3 + nw + n_arm))
        # body twist: v_x = c ẋ + s ẏ, v_y = −s ẋ + c ẏ
        for k in range(nw):
            a, b = A_small[k, 0], A_small[k, 1]
            A[..., k, 0] = a * c - b * s
            A[..., k, 1] = a * s + b * c
            A[..., k, 2] = A_small[k, 2]
            A[..., k, 3 + k] = A_small[k, 3 + k]
        return A


def mecanum_geometry_from_model(
    model, planar_id: int, wheel_ids: list[int], roller_angles: list[float], wheel_radius: float | None = None
) -> MecanumGeometry:
    """Read a holonomic base's wheels from a Pinocchio model at its neutral configuration: each
    wheel's centre and spin axis in the planar-joint frame, its radius the height of its centre
    (unless ``wheel_radius`` [m] is given); the roller angles [rad] are the caller's.

    Raises:
        ModelError: If a wheel is not a revolute joint on the platform spinning about its lateral axis.
    """
    import pinocchio as pin

    from .constraints import wheel_axis_and_centre

    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    wheels = []
    for jid, gamma in zip(wheel_ids, roller_angles, strict=True):
        p, s = wheel_axis_and_centre(model, data, planar_id, jid, model.names[jid])
        r = float(p[2]) if wheel_radius is None else float(wheel_radius)
        if wheel_radius is None and r <= 0:
            raise ModelError(
                f"cannot read the radius of {model.names[jid]!r}: its centre is {r:.6g} m above the "
                "planar frame (expected > 0); pass wheel_radius"
            )
        wheels.append(MecanumWheel(float(p[0]), float(p[1]), r, float(gamma), s))
    return MecanumGeometry(tuple(wheels))

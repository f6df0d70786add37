"""The nonholonomic constraint layer of a differential-drive platform (paper Sec. 2, eqs. 2-3).

A differential-drive platform moves in the plane with pose ``(x, y, φ)``. Its two coaxial
wheels roll without slipping and the platform cannot slide sideways: three Pfaffian
constraints ``A(q) q̇ = 0`` (eq. 2) on the paper's generalized coordinates

.. code-block:: text

    q  = [x, y, φ, θ_R, θ_L, θ_1 … θ_n]        (5 + n,)   [m, m, rad, rad, ...]
    ż  = [θ̇_R, θ̇_L, θ̇_1 … θ̇_n]                (h,) = (2 + n,)   [rad/s]
    q̇  = S(q) ż                                 (eq. 3)

Written in the *body* frame of the platform (Pinocchio's planar-joint velocity
``v = [v_x, v_y, ω]``) the map from wheel rates to the platform twist is constant,

.. code-block:: text

    [v_x, v_y, ω]ᵀ = B [θ̇_R, θ̇_L]ᵀ                    B: (3, 2), constant

so Pinocchio's velocity is ``v_pin = S_pin ż`` with a *constant* ``S_pin``; the paper's
world-frame ``S(q)`` is ``S_pin`` with the first two rows rotated by ``R(φ)``.

The geometry is general: each wheel ``k`` has its centre at ``(x_a, y_k)`` in the platform
frame (``x_a`` common to both wheels: the axle), radius ``r``, and a spin axis ``±y``
(``s_k = ±1``, the sign that makes a positive wheel rate drive the platform forward).
Rolling and no lateral slip at the contact point give, for each wheel,

.. code-block:: text

    v_x − ω y_k = s_k r θ̇_k        (rolling)
    v_y + ω x_a = 0                  (no lateral slip)

For the paper's robot (``y_R = −b``, ``y_L = +b``, ``x_a = 0``, ``s = +1``) this is
``v = r(θ̇_R + θ̇_L)/2``, ``ω = r(θ̇_R − θ̇_L)/(2b)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ModelError

__all__ = ["DiffDriveGeometry", "wheel_axis_and_centre", "wheel_geometry_from_model"]

_AXIS_TOL = 1e-9


@dataclass(frozen=True)
class DiffDriveGeometry:
    """Geometry of the two driven wheels in the platform (planar-joint) frame.

    Attributes:
        r: Wheel radius [m].
        y_right: Lateral position of the right wheel centre [m] (``−b`` on the paper's robot).
        y_left: Lateral position of the left wheel centre [m] (``+b``).
        x_axle: Longitudinal position of the axle [m] (0 when the planar frame is on the axle).
        s_right: +1 if a positive right-wheel rate drives the platform forward, else −1.
        s_left: +1 if a positive left-wheel rate drives the platform forward, else −1.
    """

    r: float
    y_right: float
    y_left: float
    x_axle: float = 0.0
    s_right: float = 1.0
    s_left: float = 1.0

    #: The base's entries of ``ż``: the two wheel rates.
    n_base = 2
    holonomic = False
    #: Names of the base's entries of ``ż`` (``None``: the wheel joints' own names).
    velocity_names = None
    #: What its wheels are called in a robot's description.
    wheels_label = "wheels"
    #: ``q`` and ``ż`` as a check's message describes them.
    q_layout = "= [x, y, φ, θ_R, θ_L, θ_1 … θ_n]"
    dz_layout = "= [θ̇_R, θ̇_L, θ̇_1 … θ̇_n]"

    #: Whether the platform can move along its path with any heading (it cannot: it drives along it).
    any_heading = False

    def footprint(self) -> np.ndarray:
        """The platform's outline drawn in figures: corners (4, 2) [m] in its frame (along the axle,
        1.5 half-tracks ahead and behind)."""
        half_l = max(1.5 * self.half_track, 0.1)
        y_l, y_r = self.y_left, self.y_right
        return np.array([[half_l, y_l], [-half_l, y_l], [-half_l, y_r], [half_l, y_r]])

    def summary(self, wheel_joints: tuple[str, ...]) -> str:
        """One line for ``mobman-pin info``."""
        return f"wheel radius r = {self.r:.4g} m, half-track b = {self.half_track:.4g} m"

    @staticmethod
    def base_velocity_entries(planar_v: np.ndarray, wheel_v: np.ndarray) -> np.ndarray:
        """Which of Pinocchio's velocity entries are ``ż``'s base entries: the wheels' rates."""
        return wheel_v

    @staticmethod
    def base_q_index(n_wheels: int) -> np.ndarray:
        """The index in ``q`` of the coordinate each base entry of ``ż`` is the rate of: the wheel angles."""
        return 3 + np.arange(n_wheels)

    @staticmethod
    def base_velocity_map() -> np.ndarray:
        """``ż``'s base entries as a map of the chassis' twist and the wheels' rates
        ``[v_x, v_y, ω, θ̇_R, θ̇_L]``, (2, 5): they are the wheel rates."""
        return np.hstack([np.zeros((2, 3)), np.eye(2)])

    def slip_map(self) -> np.ndarray:
        """The rolling constraints' residual ``[lateral slip of the axle, longitudinal slip right,
        left]`` [m/s] as a map of ``[v_x, v_y, ω, θ̇_R, θ̇_L]`` (body frame), (3, 5)."""
        return self.pinocchio_constraint_matrix()

    #: Each wheel's roller angle [rad]: 0, plain tyres. And how each wheel is called in a plant.
    roller_angles = (0.0, 0.0)
    wheel_labels = ("right", "left")

    @staticmethod
    def over_actuation(actuation: np.ndarray) -> None:
        """How the actuators' torques act on ``ż`` beyond ``τ = T``: not at all (one torque per entry)."""
        return None

    def loader_options(self) -> dict:
        """The options that rebuild this base from the same model
        (:class:`~mobman_pin.model.robot.MobileManipulator`'s ``wheel_radius``, ``half_track``)."""
        return {"wheel_radius": self.r, "half_track": self.half_track}

    @staticmethod
    def torque_layout(actuator_names: tuple[str, ...]) -> str:
        """A torque's entries as a check's message describes them."""
        return "= [τ_R, τ_L, τ_1 … τ_n] [N·m]"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.r) and self.r > 0):
            raise ModelError(f"wheel radius r must be a positive finite number [m], got {self.r!r}")
        if not abs(self.y_left - self.y_right) > 1e-9:
            raise ModelError(
                f"the two wheels must be apart along the axle, got y_right={self.y_right!r}, "
                f"y_left={self.y_left!r} [m]"
            )
        for name in ("s_right", "s_left"):
            if getattr(self, name) not in (1.0, -1.0):
                raise ModelError(f"{name} must be +1 or -1, got {getattr(self, name)!r}")

    @property
    def half_track(self) -> float:
        """Half the distance between the wheel centres, ``b`` [m]."""
        return 0.5 * abs(self.y_left - self.y_right)

    def body_twist_map(self) -> np.ndarray:
        """``B`` (3, 2): ``[v_x, v_y, ω] = B [θ̇_R, θ̇_L]`` in the platform frame [m/rad, rad/rad].

        Solves the rolling and no-slip constraints of both wheels (module docstring).
        """
        den = self.y_left - self.y_right
        c_r = self.s_right * self.r / den  # ∂ω/∂θ̇_R
        c_l = -self.s_left * self.r / den  # ∂ω/∂θ̇_L
        return np.array(
            [
                [self.s_right * self.r + self.y_right * c_r, self.y_right * c_l],
                [-self.x_axle * c_r, -self.x_axle * c_l],
                [c_r, c_l],
            ]
        )

    def wheel_rate_map(self) -> np.ndarray:
        """The wheel rates from the base's ``ż``: the identity (2, 2), ``ż`` holds them."""
        return np.eye(2)

    def constraint_matrix(self, phi: float | np.ndarray, n_arm: int) -> np.ndarray:
        """``A(q)`` of eq. 2, shape (3, 5 + n): no lateral slip, right rolls, left rolls.

        Only the heading ``φ`` [rad] enters; the columns follow
        ``q = [x, y, φ, θ_R, θ_L, θ_1 … θ_n]``. For an array of headings (N,) the result is
        (N, 3, 5 + n), one matrix per heading.
        """
        phi = np.asarray(phi, dtype=float)
        c, s = np.cos(phi), np.sin(phi)
        A = np.zeros((*phi.shape, 3, 5 + n_arm))
        A[..., 0, 0], A[..., 0, 1], A[..., 0, 2] = -s, c, self.x_axle
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = c, s, -self.y_right, -self.s_right * self.r
        A[..., 2, 0], A[..., 2, 1], A[..., 2, 2], A[..., 2, 4] = c, s, -self.y_left, -self.s_left * self.r
        return A

    def pinocchio_constraint_matrix(self) -> np.ndarray:
        """The same constraints on ``[v_x, v_y, ω, θ̇_R, θ̇_L]`` (body frame), shape (3, 5), constant."""
        return np.array(
            [
                [0.0, 1.0, self.x_axle, 0.0, 0.0],
                [1.0, 0.0, -self.y_right, -self.s_right * self.r, 0.0],
                [1.0, 0.0, -self.y_left, 0.0, -self.s_left * self.r],
            ]
        )


def wheel_axis_and_centre(model: pin.Model, data: pin.Data, planar_id: int, jid: int, name: str):
    """Wheel centre and spin axis of joint ``jid`` in the planar-joint frame at the neutral pose."""
    joint = model.joints[jid]
    if joint.nv != 1:
        raise ModelError(
            f"wheel joint {name!r} must have one degree of freedom (revolute or continuous), "
            f"it is a {joint.shortname()} with {joint.nv}"
        )
    if model.parents[jid] != planar_id:
        parent = model.names[model.parents[jid]]
        raise ModelError(
            f"wheel joint {name!r} must be attached to the platform (child of the planar joint "
            f"{model.names[planar_id]!r}), but its parent joint is {parent!r}"
        )
    base_M_wheel = data.oMi[planar_id].actInv(data.oMi[jid])
    # The wheel joint's motion subspace, expressed in its own frame, then in the platform frame.
    pin.computeJointJacobians(model, data)
    J_local = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL)[:, joint.idx_v]
    if np.linalg.norm(J_local[:3]) > 1e-9:
        raise ModelError(f"wheel joint {name!r} must be revolute, its motion has a linear part")
    axis = base_M_wheel.rotation @ J_local[3:]
    axis /= np.linalg.norm(axis)
    if abs(abs(axis[1]) - 1.0) > 1e-6:
        raise ModelError(
            f"wheel joint {name!r} must spin about the platform's lateral (y) axis for a "
            f"differential drive; its axis in the platform frame is {np.round(axis, 6).tolist()}"
        )
    return base_M_wheel.translation.copy(), float(np.sign(axis[1]))


def wheel_geometry_from_model(
    model: pin.Model,
    planar_id: int,
    right_id: int,
    left_id: int,
    wheel_radius: float | None = None,
    half_track: float | None = None,
) -> DiffDriveGeometry:
    """Read the differential-drive geometry from a Pinocchio model.

    The wheel centres and spin axes come from the joint placements at the neutral
    configuration, in the frame of the planar root joint. When ``wheel_radius`` is not
    given it is the height of the wheel centres above the planar frame (the ground);
    when ``half_track`` is given the wheels are placed at ``∓half_track`` about the
    measured axle midpoint instead of their URDF positions (the inertia stays the URDF's).

    Args:
        model: A model whose joint ``planar_id`` is a ``JointModelPlanar``.
        planar_id: Index of the planar root joint.
        right_id: Index of the right wheel joint.
        left_id: Index of the left wheel joint.
        wheel_radius: Wheel radius [m], or ``None`` to read it from the model.
        half_track: Half the axle track ``b`` [m], or ``None`` to read it from the model.

    Returns:
        The wheel geometry in the platform frame.

    Raises:
        ModelError: If the wheels are not a coaxial differential drive on the platform.
    """
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    p_r, s_r = wheel_axis_and_centre(model, data, planar_id, right_id, model.names[right_id])
    p_l, s_l = wheel_axis_and_centre(model, data, planar_id, left_id, model.names[left_id])
    if abs(p_r[0] - p_l[0]) > 1e-6:
        raise ModelError(
            f"the wheels must be coaxial: right wheel at x={p_r[0]:.6g} m, left at x={p_l[0]:.6g} m "
            "in the platform frame"
        )
    if wheel_radius is None:
        if abs(p_r[2] - p_l[2]) > 1e-6 or min(p_r[2], p_l[2]) <= 0:
            raise ModelError(
                "cannot read the wheel radius from the model: the wheel centres are at heights "
                f"{p_r[2]:.6g} m and {p_l[2]:.6g} m above the planar frame (expected equal and "
                "positive); pass wheel_radius"
            )
        wheel_radius = float(0.5 * (p_r[2] + p_l[2]))
    y_r, y_l = float(p_r[1]), float(p_l[1])
    if half_track is not None:
        if not (np.isfinite(half_track) and half_track > 0):
            raise ModelError(f"half_track must be a positive finite number [m], got {half_track!r}")
        mid = 0.5 * (y_r + y_l)
        sign = 1.0 if y_l > y_r else -1.0
        y_r, y_l = mid - sign * half_track, mid + sign * half_track
    return DiffDriveGeometry(
        r=float(wheel_radius),
        y_right=y_r,
        y_left=y_l,
        x_axle=float(0.5 * (p_r[0] + p_l[0])),
        s_right=s_r,
        s_left=s_l,
    )

"""A nonholonomic mobile manipulator on Pinocchio: coordinates, constraints, reduced dynamics.

The paper (Sec. 2) writes the dynamics in generalized coordinates
``q = [x, y, φ, θ_R, θ_L, θ_1 … θ_n]`` (eq. 1), constrained by ``A(q) q̇ = 0`` (eq. 2),
and reduces them onto the feasible velocities ``ż = [θ̇_R, θ̇_L, θ̇_1 … θ̇_n]`` with
``q̇ = S(q) ż`` (eq. 3), giving (eq. 6)

.. code-block:: text

    M(q) z̈ + C(q, ż) + G(q) = τ,      M = Sᵀ H S,   C = Sᵀ (H Ṡ ż + V),   G = Sᵀ g,   τ = Sᵀ E T.

:class:`MobileManipulator` computes these with Pinocchio's CRBA and RNEA on the model with a
planar root joint. In Pinocchio's own velocity coordinates (the planar joint's body-frame
twist ``[v_x, v_y, ω]`` followed by the joint rates) the feasible-velocity map is a
*constant* matrix ``S_pin`` (see :mod:`mobman_pin.constraints`), so ``Ṡ_pin = 0`` and

.. code-block:: text

    M = S_pinᵀ crba(q) S_pin,     C + G = S_pinᵀ nle(q, S_pin ż),     G = S_pinᵀ g(q).

Both forms are the same physics: the kinetic energy ``½ żᵀ M ż`` does not depend on the
coordinates the velocity is written in. See ``docs/model.md``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..errors import InputError, ModelError
from ..validation import as_vector
from .constraints import DiffDriveGeometry, wheel_geometry_from_model
from .coordinates import ConfigurationMap
from .joint_roles import resolve_joints
from .mecanum import MecanumGeometry, OverActuation, mecanum_geometry_from_model
from .source import RobotSource
from .step_model import NumericStepModel
from .terms import TASK_DIMS, ControlTerms, Dynamics, DynamicsRates, UnconstrainedDynamics
from .urdf import load_urdf_model

__all__ = ["MobileManipulator"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _symmetrize_upper(H: np.ndarray) -> np.ndarray:
    """CRBA may fill only the upper triangle: mirror it."""
    return np.triu(H) + np.triu(H, 1).T


def _rates(value: Any, n: int) -> np.ndarray:
    """Torque rate limits (n,) [N·m/s] of ``None`` (none), one number or n; ModelError otherwise."""
    if value is None:
        return np.full(n, np.inf)
    try:
        r = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise ModelError(
            f"torque_rate_limits must be one number or {n} (one per actuated joint) [N·m/s], got {value!r}"
        ) from None
    if np.any(~(r > 0.0)):
        raise ModelError(f"torque_rate_limits must be > 0 (inf: none) [N·m/s], got {r.tolist()}")
    return r


def _checked(value: Any, what: str, unit: str = "", *, positive: bool = False) -> float:
    """``value`` as a float if it is a finite real ≥ 0 (> 0 with ``positive``), else ModelError."""
    real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (real and math.isfinite(value) and (value > 0 if positive else value >= 0)):
        bound = ("> 0" if positive else "≥ 0") + (f" [{unit}]" if unit else "")
        raise ModelError(f"{what} must be a finite number {bound}, got {value!r}")
    return float(value)


class MobileManipulator:
    """A wheeled platform carrying an arm, with the paper's coordinates.

    Build it from a Pinocchio model whose root joint is planar (``pin.JointModelPlanar``),
    with driven wheel joints on the platform — two standard wheels of a differential drive
    (``right_wheel``, ``left_wheel``) or the mecanum wheels of a holonomic base
    (``mecanum_wheels``, :mod:`mobman_pin.model.mecanum`) — and an arm chain of
    one-degree-of-freedom joints; every other joint must be locked beforehand (see :meth:`from_urdf`).

    On a holonomic base the base's entries of ``ż`` are its body twist ``[v_x, v_y, ω]`` and the
    wheel rates follow from it; ``q`` keeps the wheel angles: ``q = [x, y, φ, θ_w1 … θ_wk, θ_1 …
    θ_n]``, ``ż = [v_x, v_y, ω, θ̇_1 … θ̇_n]`` and the torques ``T`` (:attr:`n_act`,) are the wheels'
    and the arm's, acting on ``ż`` through :attr:`actuation` (``Sᵀ E``).

    Coordinates (eqs. 1 and 3), used by every method:

    - ``q = [x, y, φ, θ_R, θ_L, θ_1 … θ_n]`` (5 + n,) — platform position [m] and heading
      [rad], wheel angles and arm joint angles [rad] (plain angles, not cos/sin);
    - ``dz = [θ̇_R, θ̇_L, θ̇_1 … θ̇_n]`` (h,) = (2 + n,) [rad/s];
    - ``tau`` (h,) [N·m], the torques of the same joints (``Sᵀ E = I``, so ``τ = T``; on a
      holonomic base ``T`` has :attr:`n_act` entries and ``τ = Sᵀ E T``).

    Args:
        model: Pinocchio model with a planar root joint. It is copied; the object never
            modifies the model you pass.
        right_wheel: Name of the right wheel joint (a differential drive).
        left_wheel: Name of the left wheel joint.
        ee_frame: Name of the end-effector frame.
        arm_joints: Names of the arm joints in the order of ``θ_1 … θ_n``; by default every
            other joint, in the model's (tree) order.
        mecanum_wheels: A holonomic base instead: each mecanum wheel's joint name → its roller
            angle [rad] (the URDF has no rollers; 45° = π/4 on usual mecanum wheels), in the
            order of their angles in ``q``.
        wheel_radius: Wheel radius [m]; by default the height of the wheel centres above the
            planar frame.
        half_track: Half the axle track ``b`` [m]; by default read from the wheel placements.
        visual_model: Optional ``pin.GeometryModel`` of the visuals (for animation).
        collision_model: Optional ``pin.GeometryModel`` of the collision shapes.
        name: A name for reports.
        source: How to build the robot again (:class:`~mobman_pin.model.source.RobotSource`).
        torque_rate_limits: How fast each actuator's drive can change its torque, one number for
            all or one per actuated joint (n_act,) [N·m/s] (``inf``: no limit; URDFs do not say:
            the maker's data, e.g. Franka's 1000 N·m/s, which :func:`~mobman_pin.model.mount.
            mount` gives for the Panda). Default: none.

    Raises:
        ModelError: If the model is not a planar-root differential drive with an arm of
            one-degree-of-freedom joints, or a named joint or frame does not exist.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        right_wheel: str | None = None,
        left_wheel: str | None = None,
        ee_frame: str,
        arm_joints: Sequence[str] | None = None,
        mecanum_wheels: dict[str, float] | None = None,
        wheel_radius: float | None = None,
        half_track: float | None = None,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        name: str | None = None,
        source: RobotSource | None = None,
        torque_rate_limits: float | Sequence[float] | None = None,
    ) -> None:
        self.model = pin.Model(model)
        #: How to build this robot again (registry name or URDF, and payload); ``None`` for a
        #: robot built in code. Results record it, so that they can be reloaded and animated.
        self.source = source
        self.visual_model = visual_model
        self.collision_model = collision_model
        self.name = name or model.name
        m = self.model

        roles = resolve_joints(m, right_wheel, left_wheel, mecanum_wheels, arm_joints, ee_frame)
        self._planar_id = roles.planar
        wheel_names, wheel_ids = roles.wheel_names, list(roles.wheels)
        arm_joints, arm_ids = list(roles.arm_names), list(roles.arm)
        self.right_wheel, self.left_wheel, self.ee_frame = right_wheel, left_wheel, ee_frame
        #: The driven wheels' joint names, in the order of their angles in ``q``.
        self.wheel_joints: tuple[str, ...] = wheel_names
        #: The roller angle of each mecanum wheel [rad] (``None``: a differential drive).
        self.mecanum_wheels = (
            None if mecanum_wheels is None else {k: float(v) for k, v in mecanum_wheels.items()}
        )
        self.arm_joints: tuple[str, ...] = tuple(arm_joints)
        self.n_arm = len(arm_ids)
        self._ee_id = m.getFrameId(ee_frame)
        if mecanum_wheels is None:
            rid, lid = wheel_ids
            self.geometry: DiffDriveGeometry | MecanumGeometry = wheel_geometry_from_model(
                m, self._planar_id, rid, lid, wheel_radius=wheel_radius, half_track=half_track
            )
        else:
            self.geometry = mecanum_geometry_from_model(
                m, self._planar_id, wheel_ids, list(self.mecanum_wheels.values()), wheel_radius
            )
        nb, nw = self.geometry.n_base, len(wheel_ids)
        #: Whether the base moves in every direction of the plane (mecanum wheels).
        self.holonomic: bool = bool(self.geometry.holonomic)
        self.n_base, self.n_wheels = nb, nw
        self.h = nb + self.n_arm
        self.nq = 3 + nw + self.n_arm
        #: The number of actuated joints (wheels and arm), the entries of a torque ``T``.
        self.n_act = nw + self.n_arm
        #: How fast each drive can change its torque (n_act,) [N·m/s] (``inf``: no limit).
        self.torque_rate_limits = _rates(torque_rate_limits, self.n_act)

        # Index maps between the paper's coordinates and Pinocchio's, by joint name.
        act_ids = [*wheel_ids, *arm_ids]  # the joints of q[3:], in order
        self._act_ids = tuple(act_ids)
        self._configuration = ConfigurationMap(m, self._planar_id, act_ids)
        self._pv = m.joints[self._planar_id].idx_v
        self._iv_act = np.array([m.joints[j].idx_v for j in act_ids])
        iv_arm = self._iv_act[nw:]
        # the entries of Pinocchio's v that are ż's own (the base's, as its kind says), then the arm
        base_v = self.geometry.base_velocity_entries(self._pv + np.arange(3), self._iv_act[:nw])
        self._iz = np.concatenate([base_v, iv_arm]).astype(int)

        B = self.geometry.body_twist_map()
        W = self.geometry.wheel_rate_map()
        S_pin = np.zeros((m.nv, self.h))
        S_pin[self._pv : self._pv + 3, :nb] = B
        S_pin[np.ix_(self._iv_act[:nw], np.arange(nb))] = W
        S_pin[iv_arm, nb + np.arange(self.n_arm)] = 1.0
        self._S_pin = S_pin
        self._B, self._W = B, W
        A_small = self.geometry.pinocchio_constraint_matrix()
        A_pin = np.zeros((A_small.shape[0], m.nv))
        A_pin[:, self._pv : self._pv + 3] = A_small[:, :3]
        A_pin[:, self._iv_act[:nw]] = A_small[:, 3:]
        self._A_pin = A_pin
        #: How the actuators' torques act on ż on an over-actuated base (``None`` on a
        #: differential drive, where ``Sᵀ E = I``).
        self.over_actuation: OverActuation | None = self.geometry.over_actuation(S_pin[self._iv_act].T)
        self._tau_pin = np.zeros(m.nv)
        self._g0 = np.zeros(A_pin.shape[0])
        self._data = m.createData()
        self._step_data: pin.Data | None = None  # step_model's scratch data, made on first use
        self._a0 = np.zeros(m.nv)
        # Pinocchio 4's Python crba returns the full matrix; older versions only the upper part.
        H0 = pin.crba(m, self._data, pin.neutral(m))
        self._crba_full = bool(np.allclose(H0, H0.T))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        *,
        right_wheel: str | None = None,
        left_wheel: str | None = None,
        ee_frame: str,
        arm_joints: Sequence[str] | None = None,
        mecanum_wheels: dict[str, float] | None = None,
        locked_joints: dict[str, float] | Sequence[str] = (),
        lock_other_joints: bool = False,
        package_dirs: Sequence[str | Path] | None = None,
        add_planar_root: bool = False,
        load_geometry: bool = True,
        wheel_radius: float | None = None,
        half_track: float | None = None,
        name: str | None = None,
        torque_rate_limits: float | Sequence[float] | None = None,
    ) -> MobileManipulator:
        """Load a mobile manipulator from a URDF file.

        Args:
            urdf_path: Path of the URDF.
            right_wheel: Name of the right wheel joint (a differential drive).
            left_wheel: Name of the left wheel joint.
            ee_frame: Name of the end-effector frame (a link name works).
            arm_joints: Arm joints in the order ``θ_1 … θ_n`` (default: every joint left).
            mecanum_wheels: A holonomic base instead: wheel joint name → roller angle [rad].
            locked_joints: Joints to remove, as names (locked at their neutral value) or a
                mapping name → value (locked there) [rad or m].
            lock_other_joints: Also lock, at neutral, every joint that is not the planar
                root, a wheel or in ``arm_joints`` (requires ``arm_joints``).
            package_dirs: Folders that ``package://`` mesh paths resolve against.
            add_planar_root: Add a ``JointModelPlanar`` root (for URDFs without a ``planar``
                joint, such as TIAGo's). Otherwise the URDF itself must have one.
            load_geometry: Also load the visual geometry (for animation); the collision geometry
                (the ground contacts) is always loaded.
            wheel_radius: Wheel radius [m] (default: from the URDF).
            half_track: Half the axle track [m] (default: from the URDF).
            name: A name for reports (default: the URDF's robot name).
            torque_rate_limits: How fast the drives can change their torques [N·m/s] (see the
                class; URDFs do not say).

        Raises:
            ModelError: If the file does not exist, cannot be parsed, or does not describe a
                planar-root differential-drive mobile manipulator.
        """
        model, visual, collision = load_urdf_model(
            urdf_path,
            keep=(
                *((right_wheel, left_wheel) if mecanum_wheels is None else tuple(mecanum_wheels)),
                *(arm_joints or ()),
            ),
            locked_joints=locked_joints,
            lock_other_joints=lock_other_joints,
            arm_joints_given=arm_joints is not None,
            package_dirs=package_dirs,
            add_planar_root=add_planar_root,
            load_geometry=load_geometry,
        )
        options = {
            "right_wheel": right_wheel,
            "left_wheel": left_wheel,
            "ee_frame": ee_frame,
            "arm_joints": None if arm_joints is None else list(arm_joints),
            "mecanum_wheels": (
                None if mecanum_wheels is None else {k: float(v) for k, v in mecanum_wheels.items()}
            ),
            "locked_joints": dict(locked_joints) if isinstance(locked_joints, dict) else list(locked_joints),
            "lock_other_joints": lock_other_joints,
            "package_dirs": [str(d) for d in (package_dirs or [])],
            "add_planar_root": add_planar_root,
            "wheel_radius": wheel_radius,
            "half_track": half_track,
            "name": name,
            "torque_rate_limits": (
                None if torque_rate_limits is None else np.asarray(torque_rate_limits, dtype=float).tolist()
            ),
        }
        return cls(
            model,
            right_wheel=right_wheel,
            left_wheel=left_wheel,
            ee_frame=ee_frame,
            arm_joints=arm_joints,
            mecanum_wheels=mecanum_wheels,
            wheel_radius=wheel_radius,
            half_track=half_track,
            visual_model=visual,
            collision_model=collision,
            name=name,
            source=RobotSource.urdf(urdf_path, options),
            torque_rate_limits=torque_rate_limits,
        )

    def __repr__(self) -> str:
        g = self.geometry
        return (
            f"MobileManipulator({self.name!r}, h={self.h}, {g.wheels_label}={self.wheel_joints!r}, "
            f"arm={list(self.arm_joints)}, ee={self.ee_frame!r}, r={g.r:.4g} m, b={g.half_track:.4g} m)"
        )

    def with_payload(self, mass: float) -> MobileManipulator:
        """A copy of the robot with a point mass ``mass`` [kg] at the end-effector frame.

        The mass is added to the inertia of the body that carries the end-effector frame.
        """
        mass = _checked(mass, "payload mass", "kg")
        model = pin.Model(self.model)
        frame = model.frames[self._ee_id]
        jid = frame.parentJoint
        model.inertias[jid] = model.inertias[jid] + pin.Inertia(
            float(mass), frame.placement.translation, np.zeros((3, 3))
        )
        source = None if self.source is None else self.source.with_payload(self.source.payload + mass)
        return self._copy(model, f"{self.name} + {mass:g} kg payload" if mass else self.name, source)

    def with_wheel_armature(self, armature: float) -> MobileManipulator:
        """A copy of the robot with ``armature`` [kg·m²] on each driven wheel's joint (replacing
        what was there): the reflected inertia of the wheel's motor and gearbox, ``J_rotor N²``.

        It spins with the wheel and pushes on nothing else: Pinocchio adds it to the diagonal of
        CRBA and RNEA (``model.armature``), the fast engine's RNEA adds ``armature · z̈`` to the
        wheel's torque, and the MuJoCo plant gives each wheel hinge the same ``armature``.
        """
        armature = _checked(armature, "wheel armature", "kg·m²")
        model = pin.Model(self.model)
        model.armature[self._iv_act[: self.n_wheels]] = armature
        source = None if self.source is None else self.source.with_wheel_armature(armature)
        name = self.name.split(" + wheel armature")[0]
        return self._copy(model, f"{name} + wheel armature {armature:g} kg·m²" if armature else name, source)

    def with_mass_scale(self, scale: float) -> MobileManipulator:
        """A copy of the robot with every body's mass and inertia multiplied by ``scale`` (> 0):
        the same centres of mass, all ten dynamic parameters scaled (the drives' armature kept)."""
        scale = _checked(scale, "mass scale", positive=True)
        model = pin.Model(self.model)
        for j in range(1, model.njoints):
            model.inertias[j] = pin.Inertia.FromDynamicParameters(
                scale * model.inertias[j].toDynamicParameters()
            )
        name = f"{self.name} × {scale:g} mass" if scale != 1 else self.name
        return self._copy(model, name, None)  # not a registry robot any more

    @property
    def wheel_armature(self) -> float:
        """The armature of the driven wheels [kg·m²] (:meth:`with_wheel_armature`)."""
        return float(self.model.armature[self._iv_act[0]])

    def _copy(self, model: pin.Model, name: str, source: RobotSource | None) -> MobileManipulator:
        """The robot on another (modified) copy of its Pinocchio model."""
        return MobileManipulator(
            model,
            right_wheel=self.right_wheel,
            left_wheel=self.left_wheel,
            ee_frame=self.ee_frame,
            arm_joints=self.arm_joints,
            mecanum_wheels=self.mecanum_wheels,
            **self.geometry.loader_options(),
            visual_model=self.visual_model,
            collision_model=self.collision_model,
            name=name,
            source=source,
            torque_rate_limits=self.torque_rate_limits,
        )

    # ------------------------------------------------------------------ coordinates
    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Names of the entries of ``q``: ``x, y, φ``, then the wheel and arm joint names."""
        return ("x", "y", "phi", *self.wheel_joints, *self.arm_joints)

    @property
    def actuator_names(self) -> tuple[str, ...]:
        """Names of the actuated joints, the entries of a torque (:attr:`n_act`): wheels, then arm."""
        return (*self.wheel_joints, *self.arm_joints)

    @property
    def velocity_names(self) -> tuple[str, ...]:
        """Names of the entries of ``ż`` (h): the wheels' (differential drive) or ``v_x, v_y,
        omega`` (holonomic), then the arm joints'."""
        base = self.geometry.velocity_names or self.wheel_joints
        return (*base, *self.arm_joints)

    @property
    def actuation(self) -> np.ndarray:
        """``Sᵀ E`` (h, n_act): the generalized force on ``ż`` of the actuators' torques ``T``
        (the identity on a differential drive; ``[Wᵀ 0; 0 I]`` on a holonomic base)."""
        oa = self.over_actuation
        return np.eye(self.h) if oa is None else oa.matrix.copy()

    def allocate(self, tau: np.ndarray) -> np.ndarray:
        """The actuator torques (n_act,) of least norm that give the generalized force ``tau``
        (h,) [N·m]: ``tau`` itself on a differential drive, ``(Sᵀ E)⁺ τ`` on a holonomic base.
        (Under limits the limiter chooses among them instead.)"""
        return tau if self.over_actuation is None else self.over_actuation.allocation @ tau

    def generalized_limits(self, limits: np.ndarray) -> np.ndarray:
        """The bounds (h,) of the generalized forces the actuators' torque box ``|T| ≤ limits``
        (n_act,) [N·m] reaches on each entry of ``ż`` alone, ``|Sᵀ E| limits`` (the box itself on
        a differential drive): what a weighting of eq. 13 scales each entry by."""
        return limits if self.over_actuation is None else self.over_actuation.limits(limits)

    def generalized_force(self, torques: np.ndarray) -> np.ndarray:
        """``τ = Sᵀ E T`` (h,) of the actuator torques ``T`` (n_act,) [N·m]."""
        return torques if self.over_actuation is None else self.over_actuation.matrix @ torques

    @property
    def tau_limits(self) -> np.ndarray:
        """Effort limits of the wheel and arm joints from the URDF, (n_act,) [N·m]."""
        return self.model.effortLimit[self._iv_act].copy()

    @property
    def joint_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """The URDF's ranges of the actuated joints (n_act,) ``(lower, upper)`` [rad or m],
        ``∓inf`` where unbounded (the same as :attr:`position_limits` on a differential drive)."""
        m = self.model
        lo, hi = np.full(self.n_act, -np.inf), np.full(self.n_act, np.inf)
        for k, j in enumerate(self._act_ids):
            joint = m.joints[j]
            if joint.nq == 1:
                a, b = float(m.lowerPositionLimit[joint.idx_q]), float(m.upperPositionLimit[joint.idx_q])
                lo[k] = a if a > -1e300 else -np.inf
                hi[k] = b if b < 1e300 else np.inf
        return lo, hi

    def arm_ranges(self, unbounded: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """The arm joints' part of :attr:`joint_ranges` (n_arm,) ``(lower, upper)`` [rad or m],
        ``∓unbounded`` where the URDF gives none (a continuous joint: ``unbounded = π`` is one turn)."""
        lo, hi = (b[self.n_act - self.n_arm :] for b in self.joint_ranges)
        return np.where(np.isfinite(lo), lo, -unbounded), np.where(np.isfinite(hi), hi, unbounded)

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The URDF's joint ranges of the entries of ``ż``, ``(lower, upper)``, each (h,) [rad or
        m]; ``∓inf`` for continuous joints (Pinocchio's cos/sin joints), for joints whose range
        is unbounded and for a holonomic base's twist."""
        lo, hi = self.joint_ranges
        k = self.q_index - 3  # the actuated joint each entry is the rate of (< 0: none)
        free = k < 0
        return np.where(free, -np.inf, lo[np.maximum(k, 0)]), np.where(free, np.inf, hi[np.maximum(k, 0)])

    @property
    def velocity_limits(self) -> np.ndarray:
        """The URDF's velocity limits of the actuated joints (n_act,) [rad/s or m/s] (wheels,
        then arm); ``inf`` where the URDF gives none (or 0). The joints' rates are
        :attr:`joint_rate_map` ``ż``."""
        v = self.model.velocityLimit[self._iv_act].astype(float)
        return np.where((v > 0) & (v < 1e300), v, np.inf)

    @property
    def joint_rate_map(self) -> np.ndarray | None:
        """The actuated joints' rates from ``ż``, (n_act, h); ``None`` where it is the identity
        (a differential drive: ``ż`` holds them)."""
        return None if self.over_actuation is None else self._S_pin[self._iv_act].copy()

    def joint_rates(self, dz: np.ndarray) -> np.ndarray:
        """The actuated joints' rates (wheels, then arm) [rad/s] at the feasible velocity ``ż``."""
        return self._S_pin[self._iv_act] @ np.asarray(dz, float)

    @property
    def q_index(self) -> np.ndarray:
        """For each entry of ``ż`` (h,), the index in ``q`` of the coordinate it is the rate of
        (−1 for a holonomic base's twist, which is not a coordinate's rate)."""
        arm = 3 + self.n_wheels + np.arange(self.n_arm)
        return np.concatenate([self.geometry.base_q_index(self.n_wheels), arm]).astype(int)

    @property
    def actuated_velocity_indices(self) -> np.ndarray:
        """The actuated joints' entries (n_act,) in Pinocchio's velocity (wheels, then arm)."""
        return self._iv_act.copy()

    @property
    def S_pin(self) -> np.ndarray:
        """Constant feasible-velocity map in Pinocchio's velocity coordinates, (nv, h)."""
        return self._S_pin.copy()

    @property
    def A_pin(self) -> np.ndarray:
        """Constant constraint matrix on Pinocchio's velocity, ``A_pin v = 0``, (3, nv)."""
        return self._A_pin.copy()

    def _check_q(self, q) -> np.ndarray:
        return as_vector(q, self.nq, "q", self.geometry.q_layout)

    def _check_dz(self, dz) -> np.ndarray:
        return as_vector(dz, self.h, "dz", self.geometry.dz_layout)

    def _check_torques(self, tau) -> np.ndarray:
        return as_vector(tau, self.n_act, "tau", self.geometry.torque_layout(self.actuator_names))

    def _q_pin(self, q: np.ndarray) -> np.ndarray:
        return self._configuration.to_pinocchio(q)

    def qdot(self, q: np.ndarray, dz: np.ndarray) -> np.ndarray:
        """``q̇ = S(q) ż`` (nq,) without forming S; unchecked (the integrator's hot path)."""
        phi = float(q[2])
        c, s = math.cos(phi), math.sin(phi)
        dq = np.empty(self.nq)
        nb, nw = self.n_base, self.n_wheels
        zb = dz[:nb]
        vx, vy, w = (self._B @ zb).tolist()  # the body twist
        dq[0], dq[1], dq[2] = c * vx - s * vy, s * vx + c * vy, w
        dq[3 : 3 + nw] = self._W @ zb  # the wheels' rates
        dq[3 + nw :] = dz[nb:]
        return dq

    def to_pinocchio(self, q) -> np.ndarray:
        """Pinocchio configuration (model.nq,) of the paper coordinates ``q`` (5 + n,)."""
        return self._q_pin(self._check_q(q))

    def from_pinocchio(self, q_pin) -> np.ndarray:
        """Paper coordinates ``q`` of a Pinocchio configuration.

        Angles of unbounded joints (cos/sin) come back in (−π, π]: the number of turns is
        not in a Pinocchio configuration.
        """
        return self._configuration.from_pinocchio(as_vector(q_pin, self.model.nq, "q_pin"))

    def velocity_to_pinocchio(self, dz) -> np.ndarray:
        """Pinocchio velocity ``v = S_pin ż`` (model.nv,) of the feasible velocities ``dz``."""
        return self._S_pin @ self._check_dz(dz)

    # ------------------------------------------------------------------ constraints
    def constraint_matrix(self, q) -> np.ndarray:
        """``A(q)`` of eq. 2, (k, nq): no lateral slip, right wheel rolls, left wheel rolls (a
        differential drive, k = 3), or no slip along each mecanum wheel's roller axis (k = n_w)."""
        q = self._check_q(q)
        return self.geometry.constraint_matrix(q[2], self.n_arm)

    def _S(self, phi: float) -> np.ndarray:
        c, s = np.cos(phi), np.sin(phi)
        B, nb, nw = self._B, self.n_base, self.n_wheels
        S = np.zeros((self.nq, self.h))
        S[0, :nb] = c * B[0] - s * B[1]
        S[1, :nb] = s * B[0] + c * B[1]
        S[2, :nb] = B[2]
        S[3 : 3 + nw, :nb] = self._W
        S[3 + nw :, nb:] = np.eye(self.n_arm)
        return S

    def feasible_velocity_matrix(self, q) -> np.ndarray:
        """``S(q)`` of eq. 3, (5 + n, h), with ``A(q) S(q) = 0`` and ``q̇ = S ż``."""
        return self._S(self._check_q(q)[2])

    def feasible_velocity_matrix_dot(self, q, dz) -> np.ndarray:
        """``Ṡ(q, ż)``, (5 + n, h): only the platform rows depend on ``φ``, ``φ̇ = ω``."""
        q, dz = self._check_q(q), self._check_dz(dz)
        c, s = np.cos(q[2]), np.sin(q[2])
        B, nb = self._B, self.n_base
        w = B[2] @ dz[:nb]
        Sd = np.zeros((self.nq, self.h))
        Sd[0, :nb] = w * (-s * B[0] - c * B[1])
        Sd[1, :nb] = w * (c * B[0] - s * B[1])
        return Sd

    def input_matrix(self) -> np.ndarray:
        """``E`` of eq. 1, (nq, n_act): the wheel and arm torques act on their own coordinates."""
        E = np.zeros((self.nq, self.n_act))
        E[3:, :] = np.eye(self.n_act)
        return E

    # ------------------------------------------------------------------ dynamics
    def _mass_bias(self, qp: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reduced ``M`` and ``C + G`` from CRBA and RNEA (``nonLinearEffects``)."""
        m, d, Sp = self.model, self._data, self._S_pin
        H = pin.crba(m, d, qp)
        if not self._crba_full:
            H = _symmetrize_upper(H)
        nle = pin.nonLinearEffects(m, d, qp, v)
        return Sp.T @ (H @ Sp), Sp.T @ nle

    def constrained_acceleration(self, q: np.ndarray, dz: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``z̈`` (h,) from Pinocchio's KKT constrained dynamics on the unreduced model; unchecked.

        ``pin.forwardDynamics`` solves ``H a + nle = τ_pin + A_pinᵀ λ``, ``A_pin a = 0`` (``A_pin``
        constant, so no drift term); the feasible accelerations are the wheel and arm entries
        of ``a`` (``a = S_pin z̈``). One C++ call: cheaper than CRBA + RNEA + a numpy solve.
        """
        tp = self._tau_pin
        tp[self._iv_act] = tau
        a = pin.forwardDynamics(
            self.model, self._data, self._q_pin(q), self._S_pin @ dz, tp, self._A_pin, self._g0
        )
        return a[self._iz]

    # ------------------------------------------------------------------ unchecked fast path
    # The control loop's entry points: q and dz are trusted to be finite float arrays of the
    # right shapes (the checked methods above and below validate them first).
    def control_terms(self, q: np.ndarray, dz: np.ndarray, task_dim: int = 2) -> ControlTerms:
        """``M, C + G, J, J̇ż, x_ee, R_ee`` for a controller: one CRBA, one RNEA, one kinematics pass.

        The same as :meth:`dynamics` without splitting ``G`` from ``C`` and without forming ``S``;
        unchecked (the control loop's path).
        """
        m, d, Sp = self.model, self._data, self._S_pin
        qp = self._q_pin(q)
        v = Sp @ dz
        M, CG = self._mass_bias(qp, v)
        pin.forwardKinematics(m, d, qp, v, self._a0)
        pin.computeJointJacobians(m, d)
        fid = self._ee_id
        placement = pin.updateFramePlacement(m, d, fid)
        if task_dim == 2:
            J = pin.getFrameJacobian(m, d, fid, _LWA)[:2] @ Sp
            Jdot_dz = pin.getFrameClassicalAcceleration(m, d, fid, _LWA).linear[:2]
            return ControlTerms(M, CG, J, Jdot_dz, placement.translation[:2], placement.rotation)
        J = pin.getFrameJacobian(m, d, fid, _LWA)[:task_dim] @ Sp
        acc = pin.getFrameClassicalAcceleration(m, d, fid, _LWA)
        Jdot_dz = acc.linear.copy() if task_dim == 3 else np.concatenate([acc.linear, acc.angular])
        return ControlTerms(M, CG, J, Jdot_dz, placement.translation.copy(), placement.rotation.copy())

    def mass_and_bias(self, q: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reduced ``M`` (h, h) and ``C + G`` (h,) [N·m] from CRBA and RNEA; unchecked."""
        return self._mass_bias(self._q_pin(q), self._S_pin @ dz)

    def control_rates(self, q: np.ndarray, dz: np.ndarray, task_dim: int = 2) -> DynamicsRates:
        """:meth:`rates` without input validation (the control loop's path)."""
        m, d, Sp = self.model, self._data, self._S_pin
        qp, v = self._q_pin(q), Sp @ dz
        Cor = pin.computeCoriolisMatrix(m, d, qp, v)
        pin.computeJointJacobiansTimeVariation(m, d, qp, v)
        Jd = pin.getFrameJacobianTimeVariation(m, d, self._ee_id, _LWA)[:task_dim]
        return DynamicsRates(Mdot=Sp.T @ (Cor + Cor.T) @ Sp, Jdot=Jd @ Sp)

    def _dynamics(self, q: np.ndarray, dz: np.ndarray, task_dim: int = 2) -> Dynamics:
        M, CG, J, Jdot_dz, x_ee, R_ee = self.control_terms(q, dz, task_dim)
        G = self._S_pin.T @ pin.computeGeneralizedGravity(self.model, self._data, self._q_pin(q))
        return Dynamics(M=M, C=CG - G, G=G, J=J, Jdot_dz=Jdot_dz, S=self._S(q[2]), x_ee=x_ee, R_ee=R_ee)

    def dynamics(self, q: ArrayLike, dz: ArrayLike, task_dim: int = 2) -> Dynamics:
        """The reduced dynamics (eq. 6) and task kinematics (eqs. 4-5) at ``(q, ż)``.

        Args:
            q: Configuration (5 + n,) ``[x, y, φ, θ_R, θ_L, θ_1 … θ_n]`` [m, m, rad, rad…].
            dz: Feasible velocity (h,) ``[θ̇_R, θ̇_L, θ̇_1 … θ̇_n]`` [rad/s].
            task_dim: The task's dimension m (:data:`~mobman_pin.model.terms.TASK_DIMS`): 2 (the
                paper), 3 or 6.

        Returns:
            :class:`Dynamics` with ``M, C, G, J, Jdot_dz, S, x_ee``.

        Raises:
            InputError: On a wrong shape or a non-finite entry.
        """
        if task_dim not in TASK_DIMS:
            raise InputError(f"task_dim must be one of {TASK_DIMS}, got {task_dim!r}")
        d = self._dynamics(self._check_q(q), self._check_dz(dz), task_dim)
        if not (np.isfinite(d.M).all() and np.isfinite(d.C).all() and np.isfinite(d.Jdot_dz).all()):
            raise InputError(
                "the dynamics overflow at this state (C or J̇ż is not finite): "
                f"|dz| = {float(np.abs(dz).max()):.3g} rad/s is too large"
            )
        return d

    def rates(self, q, dz, task_dim: int = 2) -> DynamicsRates:
        """``Ṁ`` and ``J̇`` at ``(q, ż)`` (exact, from Pinocchio's Coriolis matrix and ``J̇``).

        Needed for ``d/dt J̄`` in eq. 17. ``S_pin`` is constant, so ``Ṁ = S_pinᵀ Ḣ_pin S_pin``
        and ``Ḣ_pin = C_pin + C_pinᵀ`` (Pinocchio's Coriolis matrix is skew-consistent).
        """
        return self.control_rates(self._check_q(q), self._check_dz(dz), task_dim)

    def unconstrained_dynamics(self, q: ArrayLike, dq: ArrayLike) -> UnconstrainedDynamics:
        """``H, V, g, A, E`` of eq. 1 in the paper's coordinates, from Pinocchio's CRBA and RNEA.

        With ``T`` the map from Pinocchio's velocity to ``q̇`` (a rotation by ``φ`` of the
        platform's linear velocity, then the joint rates in the paper's order),
        ``H = T⁻ᵀ H_pin T⁻¹`` and ``V = T⁻ᵀ (nle_pin − g_pin + H_pin (d/dt T⁻¹) q̇)``.

        Args:
            q: Configuration (5 + n,).
            dq: Generalized velocity ``q̇`` (5 + n,) — any, not only a feasible one.
        """
        q = self._check_q(q)
        dq = as_vector(dq, self.nq, "dq", "= [ẋ, ẏ, φ̇, θ̇_R, θ̇_L, θ̇_1 … θ̇_n]")
        m, d = self.model, self._data
        c, s = np.cos(q[2]), np.sin(q[2])
        # Tinv: q̇ (paper) → v (Pinocchio); its time derivative only rotates (ẋ, ẏ).
        Tinv = np.zeros((m.nv, self.nq))
        p = self._pv
        Tinv[p : p + 2, :2] = [[c, s], [-s, c]]
        Tinv[p + 2, 2] = 1.0
        Tinv[self._iv_act, np.arange(3, self.nq)] = 1.0
        dTinv_dq = np.zeros(m.nv)
        dTinv_dq[p : p + 2] = dq[2] * np.array([[-s, c], [-c, -s]]) @ dq[:2]
        qp = self._q_pin(q)
        v = Tinv @ dq
        H_pin = _symmetrize_upper(pin.crba(m, d, qp))
        g_pin = pin.computeGeneralizedGravity(m, d, qp)
        nle = pin.nonLinearEffects(m, d, qp, v)
        H = Tinv.T @ H_pin @ Tinv
        V = Tinv.T @ (nle - g_pin + H_pin @ dTinv_dq)
        return UnconstrainedDynamics(
            H=H,
            V=V,
            g=Tinv.T @ g_pin,
            A=self.geometry.constraint_matrix(q[2], self.n_arm),
            E=self.input_matrix(),
        )

    def forward_dynamics(self, q: ArrayLike, dz: ArrayLike, tau: ArrayLike) -> np.ndarray:
        """Feasible accelerations ``z̈ = M⁻¹ (τ − C − G)`` (eq. 6), (h,) [rad/s²].

        Args:
            q: Configuration (5 + n,).
            dz: Feasible velocity (h,) [rad/s].
            tau: Wheel and arm joint torques (n_act,) [N·m].
        """
        q, dz = self._check_q(q), self._check_dz(dz)
        tau = self._check_torques(tau)
        M, CG = self._mass_bias(self._q_pin(q), self._S_pin @ dz)
        return np.linalg.solve(M, self.generalized_force(tau) - CG)

    def end_effector_position(self, q, task_dim: int = 2) -> np.ndarray:
        """End-effector position in the world, in the task's dimension: ``(x, y)`` (2,) for a
        planar task (the paper's), ``(x, y, z)`` (3,) for a 3D or 6D one [m]."""
        if task_dim not in TASK_DIMS:
            raise ModelError(f"task_dim must be one of {TASK_DIMS}, got {task_dim!r}")
        qp = self._q_pin(self._check_q(q))
        pin.forwardKinematics(self.model, self._data, qp)
        p = pin.updateFramePlacement(self.model, self._data, self._ee_id).translation
        return p[: 2 if task_dim == 2 else 3].copy()

    def step_model(self, q: np.ndarray, dz: np.ndarray) -> NumericStepModel:
        """The robot at ``(q, ż)`` as a limit may ask it — any frame's pose, Jacobian and drift, the
        floor's wrench (:class:`~mobman_pin.model.step_model.StepModel`; computed on demand in a
        scratch ``Data`` of its own, so valid until the next step's)."""
        if self._step_data is None:
            self._step_data = self.model.createData()
        return NumericStepModel(self, self._step_data, q, dz)

    def kinetic_energy(self, q, dz) -> float:
        """Kinetic energy ``½ żᵀ M ż`` [J]."""
        q, dz = self._check_q(q), self._check_dz(dz)
        M, _ = self._mass_bias(self._q_pin(q), self._S_pin @ dz)
        return 0.5 * float(dz @ M @ dz)

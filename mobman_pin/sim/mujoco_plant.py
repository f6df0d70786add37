"""A plant on real ground: MuJoCo, with a free-floating chassis, tyres with friction and casters.

The model is generated from the robot's Pinocchio model (:mod:`mobman_pin.sim.mjcf`). The plant
maps MuJoCo's state to the package's ``(q, ż)`` — the chassis' position and (unwrapped) yaw, the
wheel and arm angles, the wheel and arm rates — and records, at every step, what the ideal model
hides (:meth:`MujocoPlant.diagnostics`): the contact forces on the tyres, the wheels' slip
velocities, the supports' loads, the chassis tilt and wheel lift-off.

MuJoCo recovers from a divergence by resetting its state silently (and clearing its warning);
the plant checks the clock, the velocities and the tilt after every step and raises
:class:`~mobman_pin.errors.SimulationError` with the time instead, and MuJoCo's own warning in
the message. MuJoCo's default warning handler prints and appends to ``MUJOCO_LOG.TXT`` in the
working directory; the package installs its own (:data:`MUJOCO_WARNINGS`), so that no run leaves
a file where it was started.

Needs the ``mujoco`` extra (``pip install -e ".[mujoco]"``).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
from collections.abc import Mapping
from enum import Enum

import numpy as np

from ..errors import ConfigError, InputError, SimulationError
from ..model.robot import MobileManipulator
from .mjcf import MjcfModel, MjcfOptions, mjcf_of

__all__ = ["MUJOCO_WARNINGS", "Failure", "MujocoLayout", "MujocoPlant", "diverged"]

#: MuJoCo's latest warnings in this process (its user warning handler; newest last).
MUJOCO_WARNINGS: collections.deque[str] = collections.deque(maxlen=20)

#: Beyond these the run has diverged: |joint or chassis velocity| [rad/s or m/s], tilt [rad].
MAX_SPEED = 1e3
MAX_TILT = math.radians(60.0)
#: Seconds the robot settles on its contacts before t = 0, joints held still.
SETTLE_TIME = 0.5


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - the extra is part of [test]
        raise ConfigError("plant='mujoco' needs MuJoCo: pip install -e '.[mujoco]'") from exc
    if mujoco.get_mju_user_warning() is not _record_warning:
        mujoco.set_mju_user_warning(_record_warning)  # instead of stderr and MUJOCO_LOG.TXT
    return mujoco


def _record_warning(message: str) -> None:
    MUJOCO_WARNINGS.append(str(message).strip())


def _said(since: int) -> str:
    """MuJoCo's warnings since the count ``since``, for an error message ('' if none)."""
    new = list(MUJOCO_WARNINGS)[since:] if since < len(MUJOCO_WARNINGS) else []
    return f" (MuJoCo: {new[-1]})" if new else ""


@dataclasses.dataclass(frozen=True)
class MujocoLayout:
    """Where the plant's quantities are in MuJoCo's model (the compiled step reads them)."""

    #: ``qpos`` and ``qvel`` index of the chassis' free joint, and its body's id.
    root_q: int
    root_v: int
    root_body: int
    #: Each joint's (wheels, then arm) ``qpos`` and ``qvel`` index, and its actuator's id.
    qadr: np.ndarray
    vadr: np.ndarray
    act: np.ndarray
    #: ż's base entries and the rolling constraints' residual (the slip) as maps of the chassis'
    #: twist and the wheels' rates ``[v_x, v_y, ω, θ̇_1 … θ̇_nw]`` (the geometry's own maps).
    base_map: np.ndarray
    slip_map: np.ndarray
    #: The wheel of each tyre geom; the support geoms; the floor geom.
    tyre_wheel: dict[int, int]
    supports: tuple[int, ...]
    floor: int
    #: The geom pairs whose contacts are counted: the arm–body pairs (self-contacts), then the
    #: robot–obstacle pairs (world contacts); ``pair_kind`` is 0 or 1 for each.
    self_pairs: tuple[tuple[int, int], ...]
    pair_kind: tuple[int, ...] = ()


class MujocoPlant:
    """The robot on a floor in MuJoCo (module docstring): the :class:`~mobman_pin.sim.plant.Plant`
    protocol, with diagnostics.

    Args:
        robot: The robot.
        options: How the MuJoCo model is made (:class:`~mobman_pin.sim.mjcf.MjcfOptions`: friction,
            timestep, integrator, contacts), or its fields as keywords.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        options: MjcfOptions | None = None,
        obstacles: tuple = (),
        *,
        spec: MjcfModel | None = None,
        **fields,
    ) -> None:
        mujoco = _mujoco()
        self.robot = robot
        if options is None:
            options = MjcfOptions(**fields)
        elif fields:
            options = dataclasses.replace(options, **fields)
        self.obstacles = tuple(obstacles)
        self.spec: MjcfModel = spec if spec is not None else mjcf_of(robot, options, self.obstacles)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.spec.xml)
        except ValueError as exc:
            raise InputError(f"MuJoCo cannot load the model: {str(exc).splitlines()[0]}") from None
        if spec is not None:  # someone else's model: its own timestep
            options = dataclasses.replace(options, timestep=float(self.model.opt.timestep))
        self.options = options
        self.timestep = options.timestep
        self.data = mujoco.MjData(self.model)
        m = self.model
        root = m.joint(self.spec.root)
        self._root_q, self._root_v = int(root.qposadr[0]), int(root.dofadr[0])
        self._qadr = np.array([int(m.joint(n).qposadr[0]) for n in self.spec.joints])
        self._vadr = np.array([int(m.joint(n).dofadr[0]) for n in self.spec.joints])
        self._act = np.array([m.actuator(n).id for n in (self.spec.actuators or self.spec.joints)])
        self._tyres = [m.geom(n).id for n in self.spec.tyres]
        self._tyre_wheel = dict(zip(self._tyres, self.spec.tyre_wheel, strict=True))
        g = robot.geometry
        self._base_map, self._slip_map = g.base_velocity_map(), g.slip_map()
        self._wheel_v = self._vadr[: robot.n_wheels]
        self._arm_v = self._vadr[robot.n_wheels :]
        self._supports = [m.geom(n).id for n in self.spec.supports]
        self._floor = m.geom(self.spec.floor).id
        self._self_geoms = {frozenset((m.geom(a).id, m.geom(b).id)) for a, b in self.spec.self_pairs}
        self._world_geoms = {frozenset((m.geom(a).id, m.geom(b).id)) for a, b in self.spec.world_pairs}
        self._yaw = 0.0
        self._q = np.zeros(robot.nq)
        self._dz = np.zeros(robot.h)
        self._force = np.zeros(6)
        self.time = 0.0

    @classmethod
    def from_mjcf(
        cls,
        path: str | os.PathLike,
        robot: MobileManipulator,
        joints: Mapping[str, str] | None = None,
        options: MjcfOptions | None = None,
        **fields,
    ) -> MujocoPlant:
        """Someone else's MJCF of ``robot`` as the plant (:mod:`~mobman_pin.sim.mjcf_import`):
        its base's free joint, the robot's joints matched by name (``joints``: the robot's name →
        the MJCF's where they differ), a motor on each, the state read in the package's
        coordinates; its timestep, contacts and everything else its own.

        Args:
            path: The MJCF file (or its text).
            robot: The package's robot the controller uses.
            joints: Names that differ, the robot's → the MJCF's.
            options: The plant's settings (:class:`MjcfOptions`; the timestep is the model's).

        Raises:
            InputError: See :func:`~mobman_pin.sim.mjcf_import.imported_spec`; or MuJoCo cannot
                load the model.
        """
        from .mjcf_import import imported_spec

        return cls(robot, options, spec=imported_spec(path, robot, joints), **fields)

    @property
    def layout(self) -> MujocoLayout:
        """Where the plant's quantities are in MuJoCo's model."""
        return MujocoLayout(
            self._root_q, self._root_v, self.model.body(self.spec.root).id, self._qadr, self._vadr,
            self._act, self._base_map, self._slip_map, dict(self._tyre_wheel), tuple(self._supports),
            self._floor, tuple(tuple(sorted(p)) for g in (self._self_geoms, self._world_geoms) for p in g),
            (0,) * len(self._self_geoms) + (1,) * len(self._world_geoms),
        )  # fmt: skip

    @property
    def yaw(self) -> float:
        """The chassis' heading [rad], unwrapped since the reset."""
        return self._yaw

    # ------------------------------------------------------------------ state
    def _read(self) -> None:
        d = self.data
        p, v = self._root_q, self._root_v
        x, y = d.qpos[p], d.qpos[p + 1]
        yaw = _yaw(d.qpos[p + 3 : p + 7])
        self._yaw += math.remainder(yaw - self._yaw, 2.0 * math.pi)  # unwrapped between steps
        q = self._q
        q[0], q[1], q[2] = x, y, self._yaw
        q[3:] = d.qpos[self._qadr]
        self._body_velocity = d.qvel[v : v + 6].copy()
        # ż's base entries of the chassis' twist in its heading frame and the wheels' rates
        base = self._base_map @ np.concatenate([self._planar_twist(), d.qvel[self._wheel_v]])
        self._dz = np.concatenate([base, d.qvel[self._arm_v]])

    def _planar_twist(self) -> np.ndarray:
        """``[v_x, v_y, ω]`` of the chassis: its linear velocity in the heading frame and its yaw rate."""
        vw, w = self._body_velocity[:3], self._body_velocity[3:]
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        xmat = self.data.xmat[self.model.body(self.spec.root).id].reshape(3, 3)
        return np.array([c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1], float((xmat @ w)[2])])

    def reset(self, q: np.ndarray, dz: np.ndarray) -> None:
        """Place the robot at ``q`` at rest, let it settle on its contacts, then start at ``(q, ż)``."""
        mujoco = _mujoco()
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.place(q)
        # Settle: the joints braked by a strong viscous damping (implicit in MuJoCo, hence stable
        # whatever the wheel's inertia), no torque, the chassis free on its contacts.
        damping = m.dof_damping.copy()
        m.dof_damping[self._vadr] = 100.0
        d.ctrl[:] = 0.0
        for _ in range(round(SETTLE_TIME / self.timestep)):
            mujoco.mj_step(m, d)
        m.dof_damping[:] = damping
        if d.time < SETTLE_TIME - 2 * self.timestep:
            raise SimulationError("MuJoCo diverged while the robot settled on its contacts")
        p = self._root_q
        z, quat = d.qpos[p + 2], d.qpos[p + 3 : p + 7].copy()
        yaw = _yaw(quat)
        # Keep the settled height and tilt; put the heading, the position and the joints back.
        tilt = _quat_mul(_quat_z(-yaw), quat)
        mujoco.mj_resetData(m, d)
        self.place(q, z=z, tilt=tilt)
        # The chassis' twist that ż's base entries mean, the joints' rates that go with them
        dz = np.asarray(dz, float)
        twist = self.robot.geometry.body_twist_map() @ dz[: self.robot.n_base]
        c, s = math.cos(float(q[2])), math.sin(float(q[2]))
        v = self._root_v
        d.qvel[v : v + 2] = c * twist[0] - s * twist[1], s * twist[0] + c * twist[1]
        d.qvel[v + 5] = twist[2]  # body z ≈ world z (the settled tilt is small)
        d.qvel[self._vadr] = self.robot.joint_rates(dz)
        mujoco.mj_forward(m, d)
        self._yaw = float(q[2])
        self.time = 0.0
        self._read()

    @property
    def root_dof(self) -> int:
        """Index in ``qvel`` of the chassis' free joint (world linear, then body angular velocity)."""
        return self._root_v

    def place(self, q: np.ndarray, z: float = 0.0, tilt: np.ndarray | None = None) -> None:
        """Set MuJoCo's configuration to ``q`` (height ``z`` [m], roll/pitch quaternion ``tilt``); no step."""
        d = self.data
        p = self._root_q
        d.qpos[p : p + 3] = q[0], q[1], z
        yaw_quat = _quat_z(float(q[2]))
        d.qpos[p + 3 : p + 7] = yaw_quat if tilt is None else _quat_mul(yaw_quat, tilt)
        d.qpos[self._qadr] = np.asarray(q, float)[3:]

    def step(self, tau: np.ndarray, dt: float) -> None:
        """``dt / timestep`` MuJoCo steps under the motor torques ``tau`` [N·m].

        Raises:
            SimulationError: If MuJoCo diverged (its clock was reset, a velocity exceeds
                :data:`MAX_SPEED` or the chassis tilts more than :data:`MAX_TILT`).
        """
        mujoco = _mujoco()
        m, d = self.model, self.data
        n = round(dt / self.timestep)
        d.ctrl[self._act] = tau
        said = len(MUJOCO_WARNINGS)
        for _ in range(n):
            before = d.time
            mujoco.mj_step(m, d)
            if not d.time > before:
                raise diverged(Failure.RESET, self.time + dt, said=said)
        self.time += dt
        speed = float(np.abs(d.qvel).max())
        if not math.isfinite(speed) or speed > MAX_SPEED:
            raise diverged(Failure.TOO_FAST, self.time, speed)
        tilt = self.tilt()
        if tilt > MAX_TILT:
            raise diverged(Failure.TIPPED, self.time, tilt)
        self._read()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The package's ``(q, ż)`` of MuJoCo's state."""
        return self._q.copy(), self._dz.copy()

    # ------------------------------------------------------------------ diagnostics
    def tilt(self) -> float:
        """Angle between the chassis' vertical and the world's [rad]."""
        qx, qy = self.data.qpos[self._root_q + 4 : self._root_q + 6]
        zz = 1.0 - 2.0 * (qx * qx + qy * qy)  # R[2, 2]
        return math.acos(max(-1.0, min(1.0, zz)))

    def _contact_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame forces of the floor on each wheel (n_w, 3) and each support (k, 3) [N]."""
        mujoco = _mujoco()
        m, d = self.model, self.data
        tyres, supports = np.zeros((self.robot.n_wheels, 3)), np.zeros((len(self._supports), 3))
        f6 = self._force
        for i in range(d.ncon):
            c = d.contact[i]
            pair = (c.geom1, c.geom2)
            if self._floor not in pair:
                continue
            other = c.geom2 if c.geom1 == self._floor else c.geom1
            mujoco.mj_contactForce(m, d, i, f6)
            frame = c.frame.reshape(3, 3)  # rows: normal (from geom1 to geom2), tangents
            f = frame.T @ f6[:3]  # the force geom1 exerts on geom2, world frame
            if other == c.geom1:
                f = -f
            if other in self._tyre_wheel:
                tyres[self._tyre_wheel[other]] += f
            elif other in self._supports:
                supports[self._supports.index(other)] += f
        return tyres, supports

    def diagnostics_layout(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """The names and shapes of :meth:`diagnostics`, in its order (the compiled step's row)."""
        nw = self.robot.n_wheels
        return (
            ("ground_forces", (nw, 3)),
            ("support_loads", (len(self._supports),)),
            ("slip", (len(self._slip_map),)),
            ("tilt", ()),
            ("lift_off", (nw,)),
            ("self_contacts", ()),
            ("world_contacts", ()),
        )

    def diagnostics(self) -> dict[str, np.ndarray | float]:
        """What the ideal model hides, at the current state.

        Keys: ``ground_forces`` (n_w, 3) — the floor's force on each wheel, ``[longitudinal,
        lateral, normal]`` [N] in the platform frame; ``support_loads`` (k,) [N];
        ``slip`` — the residual of the rolling constraints: ``[lateral slip of the axle,
        longitudinal slip right, left]`` [m/s] (differential drive), or each mecanum wheel's slip
        along its roller axis (n_w,) [m/s]; ``tilt`` [rad]; ``lift_off`` (n_w,) —
        1.0 for a wheel without contact; ``self_contacts`` — the arm's contacts with base,
        torso and head; ``world_contacts`` — the robot's contacts with the obstacles.
        """
        tyres, supports = self._contact_forces()
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        wheels = tyres @ R.T
        d = self.data
        # Chassis twist in its own frame: MuJoCo's free joint has the linear velocity in the world
        # frame and the angular velocity in the body frame.
        vw, w = self._body_velocity[:3], self._body_velocity[3:]
        xmat = d.xmat[self.model.body(self.spec.root).id].reshape(3, 3)
        vb = xmat.T @ vw
        # the rolling constraints' residual (the geometry's slip map) in the chassis' frame
        slip = self._slip_map @ np.concatenate([vb[:2], w[2:3], d.qvel[self._wheel_v]])
        return {
            "ground_forces": wheels,
            "support_loads": supports[:, 2].copy(),
            "slip": slip,
            "tilt": self.tilt(),
            "lift_off": (wheels[:, 2] <= 0.0).astype(float),
            "self_contacts": float(self.self_contacts()),
            "world_contacts": float(self.world_contacts()),
        }

    def world_contacts(self) -> int:
        """The robot's contacts with the world's obstacles now."""
        d = self.data
        return sum(frozenset((int(c.geom1), int(c.geom2))) in self._world_geoms for c in d.contact[: d.ncon])

    def self_contacts(self) -> int:
        """How many of MuJoCo's contacts are the arm touching base, torso or head."""
        d = self.data
        return sum(frozenset((int(c.geom1), int(c.geom2))) in self._self_geoms for c in d.contact[: d.ncon])


class Failure(int, Enum):
    """How a MuJoCo step fails (:meth:`MujocoPlant.step`; the codes of ``csrc/mujoco_plant.c``)."""

    RESET = 1  #: MuJoCo reset its state (its clock went back)
    TOO_FAST = 2  #: a velocity is not finite or exceeds :data:`MAX_SPEED`
    TIPPED = 3  #: the chassis tilts more than :data:`MAX_TILT`


def diverged(failure: Failure, t: float, value: float = math.nan, said: int | None = None) -> SimulationError:
    """The error of a failed step at ``t`` [s] (``value``: the speed, or the tilt [rad]; ``said``:
    the count of MuJoCo's warnings before the step, for the reset's message)."""
    if failure is Failure.RESET:
        return SimulationError(
            f"MuJoCo diverged at t = {t:.4f} s (it reset its state; try a smaller mujoco_timestep or "
            f"softer gains){'' if said is None else _said(said)}"
        )
    if failure is Failure.TOO_FAST:
        return SimulationError(f"MuJoCo diverged at t = {t:.4f} s: a velocity reached {value:.3g}")
    tilt = math.degrees(value)
    return SimulationError(f"the robot tipped over at t = {t:.4f} s (chassis tilt {tilt:.1f}°)")


def _yaw(quat: np.ndarray) -> float:
    """The heading [rad] of a (w, x, y, z) quaternion, in (−π, π]."""
    w, qx, qy, qz = quat
    return math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _quat_z(yaw: float) -> np.ndarray:
    return np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )

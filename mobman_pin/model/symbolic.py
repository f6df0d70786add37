"""The robot's reduced dynamics and task kinematics as CasADi expressions, generated from its
Pinocchio model (the fast engine's model, :mod:`mobman_pin.sim.engine`).

Pinocchio stays the source of truth: the kinematic tree, every joint placement, each joint's
motion subspace (read from Pinocchio's own joint data), the frames and the body inertias come
from ``robot.model``; nothing is typed in by hand. From them, in the paper's coordinates
``q = [x, y, φ, θ_R, θ_L, θ_1 … θ_n]`` and ``ż``:

- the recursive Newton-Euler algorithm (RNEA, Featherstone's form in Pinocchio's conventions:
  motions ``(v, ω)`` and forces ``(f, n)`` in the local frame of each joint, gravity as the
  base's acceleration) gives ``C + G = S_pinᵀ rnea(q, S_pin ż, 0)``;
- ``M = S_pinᵀ H S_pin`` by the composite rigid body algorithm (CRBA): each joint's composite
  inertia times its motion, carried up to the root and projected on each ancestor's motion, with
  the rates' constant maps (``B``, a holonomic base's ``W``) as the joints' motion subspaces in
  ``ż``, and the rotors' armature. It is 2.0× to 2.6× fewer operations than the RNEA by unit
  vectors ``M e_k = S_pinᵀ rnea(q, 0, S_pin e_k)`` it replaced (TIAGo: 4658 → 1775; the
  16-link chain: 4807 → 1903), built 5× faster, and the same matrix to 4e-16;
- the end effector's pose ``(x_ee, R_ee)`` by forward kinematics; ``J = ∂x_ee/∂q · S(q)`` (and
  the angular rows from ``vee(Ṙ Rᵀ)``), ``J̇ż``, ``J̇`` and ``Ṁ`` as directional derivatives along
  ``q̇ = S(q) ż`` (algorithmic differentiation, exact: tests/test_engine.py compares them with
  ``crba``, ``nonLinearEffects``, the KKT ``forwardDynamics``, ``getFrameJacobian``,
  ``getFrameClassicalAcceleration``, ``getFrameJacobianTimeVariation`` and
  ``computeCoriolisMatrix`` at random states, to 1e-12 relative).

The body inertias enter as *parameters* (Pinocchio's ten dynamic parameters per body,
``Inertia.toDynamicParameters``, and the joints' armature), so one compiled step serves a robot
and every payload and drive inertia on it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca
import numpy as np
import pinocchio as pin

from ..errors import ModelError
from ..ops import SYMBOLIC
from .robot import MobileManipulator
from .step_model import SymbolicStepModel
from .terms import TASK_DIMS, ControlTerms, DynamicsRates

__all__ = ["SymbolicRobot", "dynamic_parameters", "structure_key"]

_GRAVITY = 9.81


def dynamic_parameters(robot: MobileManipulator) -> np.ndarray:
    """The body inertias of ``robot.model`` as one vector (10·(njoints − 1) + n_act,): per body
    Pinocchio's ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` about the joint
    frame, then the armature of each actuated joint (wheels, arm: ``model.armature``)."""
    m = robot.model
    names = robot.actuator_names
    armature = [m.armature[m.joints[m.getJointId(n)].idx_v] for n in names]
    return np.concatenate([*(m.inertias[j].toDynamicParameters() for j in range(1, m.njoints)), armature])


class _Joint(NamedTuple):
    parent: int
    R0: np.ndarray  # joint placement in the parent joint's frame
    p0: np.ndarray
    kind: str  # "planar", "revolute" or "prismatic"
    axis: np.ndarray  # unit axis (revolute: angular, prismatic: linear); unused for planar
    coord: int  # index among the actuated joints, its angle q[3 + coord] (−1: none)


def _joint_table(robot: MobileManipulator) -> list[_Joint]:
    m = robot.model
    z_of = {m.getJointId(n): k for k, n in enumerate(robot.actuator_names)}
    joints = [_Joint(-1, np.eye(3), np.zeros(3), "universe", np.zeros(3), -1)]
    for j in range(1, m.njoints):
        jm = m.joints[j]
        P = m.jointPlacements[j]
        if jm.shortname() == "JointModelPlanar":
            kind, axis = "planar", np.zeros(3)
        else:
            jd = jm.createData()
            jm.calc(jd, pin.neutral(m))
            S = np.asarray(jd.S).reshape(6, -1)
            if S.shape[1] != 1:
                raise ModelError(f"joint {m.names[j]!r} ({jm.shortname()}) is not a 1-DoF joint")
            lin, ang = S[:3, 0], S[3:, 0]
            if np.linalg.norm(ang) > 0.5 and np.linalg.norm(lin) < 1e-12:
                kind, axis = "revolute", ang
            elif np.linalg.norm(lin) > 0.5 and np.linalg.norm(ang) < 1e-12:
                kind, axis = "prismatic", lin
            else:
                raise ModelError(
                    f"joint {m.names[j]!r} ({jm.shortname()}) is neither revolute nor prismatic; "
                    "the fast engine supports planar, revolute, continuous and prismatic joints"
                )
        joints.append(
            _Joint(m.parents[j], P.rotation.copy(), P.translation.copy(), kind, axis, z_of.get(j, -1))
        )
    return joints


def structure_key(robot: MobileManipulator) -> tuple:
    """Everything of the robot the compiled step bakes in (not its inertias): the tree, the joint
    placements and axes, the end-effector frame, the wheel geometry and the coordinates."""
    m = robot.model
    f = m.frames[m.getFrameId(robot.ee_frame)]
    rows = [
        (j.parent, j.kind, j.coord, *np.round(j.R0, 15).ravel(), *np.round(j.p0, 15), *np.round(j.axis, 15))
        for j in _joint_table(robot)
    ]
    g = robot.geometry
    return (
        tuple(rows),
        f.parentJoint,
        tuple(np.round(f.placement.homogeneous, 15).ravel()),
        float(g.r),
        float(g.half_track),
        tuple(np.round(g.body_twist_map(), 15).ravel()),
        robot.h,
        tuple(np.round(robot.S_pin, 15).ravel()),
        robot.n_act,
    )


def _rot(axis: np.ndarray, c, s):
    """Rodrigues' rotation about a constant unit ``axis`` by the angle of cosine ``c``, sine ``s``."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    K2 = K @ K
    rows = []
    for i in range(3):
        row = []
        for k in range(3):
            e = 1.0 if i == k else 0.0
            if K[i, k]:
                e = e + float(K[i, k]) * s
            if K2[i, k]:
                e = e + float(K2[i, k]) * (1.0 - c)
            row.append(e)
        rows.append(ca.horzcat(*row))
    return ca.vertcat(*rows)


def _motion_inv(R, p, v, w):
    """``M.actInv`` of a motion ``(v, ω)``: ``(Rᵀ (v − p × ω), Rᵀ ω)``."""
    return R.T @ (v - ca.cross(p, w)), R.T @ w


def _force_act(R, p, f, n):
    """``M.act`` of a force ``(f, n)``: ``(R f, R n + p × R f)``."""
    Rf = R @ f
    return Rf, R @ n + ca.cross(p, Rf)


def _inertia_mul(pi, v, w):
    """Spatial inertia (dynamic parameters ``pi`` (10,)) times a motion: ``(m v − h × ω, I ω + h × v)``."""
    mass, hh = pi[0], pi[1:4]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = pi[4], pi[5], pi[6], pi[7], pi[8], pi[9]
    Iw = ca.vertcat(
        Ixx * w[0] + Ixy * w[1] + Ixz * w[2],
        Ixy * w[0] + Iyy * w[1] + Iyz * w[2],
        Ixz * w[0] + Iyz * w[1] + Izz * w[2],
    )
    return mass * v - ca.cross(hh, w), Iw + ca.cross(hh, v)


def _inertia_act(R, p, pi):
    """A body's dynamic parameters ``pi`` (10,) about its frame, expressed in the frame where that
    one sits at ``(R, p)``: ``m``, ``R h + m p`` and, about the new origin,
    ``R I Rᵀ + 2 (p·R h) E − p (R h)ᵀ − (R h) pᵀ + m (p·p E − p pᵀ)`` (the parallel-axis theorem)."""
    mass, hh = pi[0], pi[1:4]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = pi[4], pi[5], pi[6], pi[7], pi[8], pi[9]
    inertia = ca.vertcat(ca.horzcat(Ixx, Ixy, Ixz), ca.horzcat(Ixy, Iyy, Iyz), ca.horzcat(Ixz, Iyz, Izz))
    hR = R @ hh
    shift = 2.0 * ca.dot(p, hR) + mass * ca.dot(p, p)
    Io = R @ inertia @ R.T - p @ hR.T - hR @ p.T - mass * (p @ p.T)
    return ca.vertcat(
        mass,
        hR + mass * p,
        Io[0, 0] + shift,
        Io[0, 1],
        Io[1, 1] + shift,
        Io[0, 2],
        Io[1, 2],
        Io[2, 2] + shift,
    )


def _cross_motion(v1, w1, v2, w2):
    return ca.cross(w1, v2) + ca.cross(v1, w2), ca.cross(w1, w2)


class SymbolicRobot:
    """A :class:`~mobman_pin.model.robot.MobileManipulator`'s fast-path methods on CasADi ``SX``.

    It has the methods the controller's parts call on a robot — :meth:`control_terms`,
    :meth:`control_rates`, :meth:`qdot`, :meth:`mass_and_bias`, :meth:`constrained_acceleration`
    — and the attributes ``h``, ``nq``, ``n_arm``, ``geometry``, ``name``; each returns
    expressions in its arguments.

    Args:
        robot: The robot; its model is read, never changed.
        inertia: The body inertias (:func:`dynamic_parameters`), an ``SX`` symbol to make them
            parameters or numbers (default: the model's own).
        outline: Build :meth:`constrained_acceleration` as a call of one shared function (for
            generated C) rather than inline (for the VM).
    """

    def __init__(self, robot: MobileManipulator, inertia: Any = None, *, outline: bool = False) -> None:
        self.robot = robot
        self.outline = bool(outline)
        self.h, self.nq, self.n_arm, self.n_act = robot.h, robot.nq, robot.n_arm, robot.n_act
        self.n_base, self.n_wheels = robot.n_base, robot.n_wheels
        self.geometry = robot.geometry
        self.name = robot.name
        self.inertia = dynamic_parameters(robot) if inertia is None else inertia
        self._joints = _joint_table(robot)
        m = robot.model
        f = m.frames[m.getFrameId(robot.ee_frame)]
        self._ee_joint = f.parentJoint
        self._ee_R, self._ee_p = f.placement.rotation.copy(), f.placement.translation.copy()
        #: the base's maps, of any kind: the body twist ``B ż_base`` and the wheel rates ``W ż_base``
        #: (a differential drive's ``W`` and a mecanum base's ``B`` are identities, which CasADi's
        #: products drop), and ``Sᵀ E`` (the identity where the actuators' torques are ``τ``)
        self._B, self._W = ca.DM(robot.geometry.body_twist_map()), ca.DM(robot.geometry.wheel_rate_map())
        self._E = ca.DM(robot.actuation)
        oa = robot.over_actuation
        self._A = None if oa is None else ca.DM(oa.matrix)
        self._Ainv = None if oa is None else ca.DM(oa.allocation)
        self._cache: dict = {}
        self._accel: ca.Function | None = None

    # ---- joint motion ------------------------------------------------------------------------
    def _placements(self, q) -> list:
        """``(R, p)`` of each joint in its parent's frame, for the configuration ``q``."""
        key = ("place", id(q))
        if key not in self._cache:
            out: list = [None]
            for j in self._joints[1:]:
                if j.kind == "planar":
                    RJ = _rot(np.array([0.0, 0.0, 1.0]), ca.cos(q[2]), ca.sin(q[2]))
                    pJ = ca.vertcat(q[0], q[1], 0.0)
                elif j.coord < 0:
                    RJ, pJ = ca.SX.eye(3), ca.SX.zeros(3)
                elif j.kind == "revolute":
                    th = q[3 + j.coord]
                    RJ, pJ = _rot(j.axis, ca.cos(th), ca.sin(th)), ca.SX.zeros(3)
                else:
                    RJ, pJ = ca.SX.eye(3), ca.DM(j.axis) * q[3 + j.coord]
                out.append((ca.DM(j.R0) @ RJ, ca.DM(j.p0) + ca.DM(j.R0) @ pJ))
            self._cache[key] = (out, q)
        return self._cache[key][0]

    def _rate(self, coord: int, z):
        """The rate of the actuated joint ``coord`` for the rates ``z``: a wheel's ``W_k ż_base``
        (``z``'s own entry on a differential drive), an arm joint's ``z[n_base + k]``."""
        nb, nw = self.n_base, self.n_wheels
        if coord < nw:
            return (self._W[coord, :] @ z[:nb])[0]
        return z[nb + coord - nw]

    def _joint_rate(self, j: _Joint, z):
        """The joint's velocity ``(v, ω)`` in its own frame for the rates ``z`` (planar: the body
        twist ``B ż_base``)."""
        if j.kind == "planar":
            t = self._B @ z[: self.n_base]
            return ca.vertcat(t[0], t[1], 0.0), ca.vertcat(0.0, 0.0, t[2])
        if j.coord < 0:
            return ca.SX.zeros(3), ca.SX.zeros(3)
        if j.kind == "revolute":
            return ca.SX.zeros(3), ca.DM(j.axis) * self._rate(j.coord, z)
        return ca.DM(j.axis) * self._rate(j.coord, z), ca.SX.zeros(3)

    def _rnea(self, q, dz, ddz, gravity: bool, root: bool = False, joints_only: bool = False):
        """``S_pinᵀ rnea(q, S_pin ż, S_pin z̈)`` (h,), with or without gravity; with ``root``, the
        spatial force ``(f, n)`` (6,) the world exerts through the planar root joint instead; with
        ``joints_only``, the actuated joints' own torques (n_act,) before the projection (their
        rotors' armature included, as Pinocchio's ``crba``)."""
        joints, pi = self._joints, self.inertia
        place = self._placements(q)
        n = len(joints)
        vel = [(ca.SX.zeros(3), ca.SX.zeros(3))] * n
        acc = [(ca.vertcat(0.0, 0.0, _GRAVITY if gravity else 0.0), ca.SX.zeros(3))] * n
        frc: list = [None] * n
        for i in range(1, n):
            j = joints[i]
            R, p = place[i]
            vJ, wJ = self._joint_rate(j, dz)
            aJ, bJ = self._joint_rate(j, ddz)
            vp, wp = vel[j.parent]
            v, w = _motion_inv(R, p, vp, wp)
            v, w = v + vJ, w + wJ
            ap, bp = acc[j.parent]
            a, b = _motion_inv(R, p, ap, bp)
            cv, cw = _cross_motion(v, w, vJ, wJ)
            a, b = a + aJ + cv, b + bJ + cw
            vel[i], acc[i] = (v, w), (a, b)
            body = pi[10 * (i - 1) : 10 * i]
            fa, na = _inertia_mul(body, a, b)
            fv, nv = _inertia_mul(body, v, w)
            # f = I a + v ×* (I v), with v ×* (f, n) = (ω × f, ω × n + v × f)
            frc[i] = [fa + ca.cross(w, fv), na + ca.cross(w, nv) + ca.cross(v, fv)]
        tau = [ca.SX(0.0)] * self.n_act  # the actuated joints' torques (the wheels', the arm's)
        planar = ca.SX.zeros(3)
        for i in range(n - 1, 0, -1):
            j = joints[i]
            f, nn = frc[i]
            if j.kind == "planar":
                if root:
                    return ca.vertcat(f, nn)
                planar = ca.vertcat(f[0], f[1], nn[2])
            elif j.coord >= 0:
                tau[j.coord] = ca.dot(ca.DM(j.axis), nn if j.kind == "revolute" else f)
            if j.parent > 0:
                R, p = place[i]
                fp, np_ = _force_act(R, p, f, nn)
                frc[j.parent][0] = frc[j.parent][0] + fp
                frc[j.parent][1] = frc[j.parent][1] + np_
        armature = pi[10 * (n - 1) :]  # the rotors' inertia: on their own joint only (Pinocchio's)
        if isinstance(armature, np.ndarray):
            armature = ca.DM(armature)
        # Sᵀ of the joints' forces: Bᵀ the planar joint's, and Sᵀ E the actuated joints' (with the
        # rotors' armature times their own rates)
        rates = ca.vertcat(*[self._rate(k, ddz) for k in range(self.n_act)])
        joint = ca.vertcat(*tau) + armature * rates
        if joints_only:
            return joint
        return ca.vertcat(self._B.T @ planar, ca.SX.zeros(self.n_arm)) + self._E @ joint

    def _motion_subspaces(self) -> list[list[tuple[int, np.ndarray, np.ndarray]]]:
        """Each joint's motion for each rate it moves with: ``[(k, v, ω)]`` with ``(v, ω)`` the
        joint's local velocity for ``ż = e_k`` (constant: the planar joint's ``B``, or a
        holonomic base's twist; a wheel's or an arm joint's axis)."""
        if "subspaces" not in self._cache:
            out: list = [[]]
            for j in self._joints[1:]:
                cols = []
                for k in range(self.h):
                    e = ca.DM(np.eye(self.h)[:, k])
                    v, w = (np.asarray(ca.evalf(x), dtype=float).ravel() for x in self._joint_rate(j, e))
                    if v.any() or w.any():
                        cols.append((k, v, w))
                out.append(cols)
            self._cache["subspaces"] = out
        return self._cache["subspaces"]

    def _crba(self, q):
        """``M = S_pinᵀ H S_pin`` (h, h), plus the rotors' armature, by the composite rigid body
        algorithm: each joint's composite inertia (its body and every body below it, moved into
        its frame by :func:`_inertia_act`) times its motion, carried up to the root, projected on
        each ancestor's motion. The same matrix as :meth:`_rnea` column by column with ``z̈ = e_k``
        (Walker and Orin's unit vectors), in far fewer operations."""
        joints, pi, h = self._joints, self.inertia, self.h
        place = self._placements(q)
        n = len(joints)
        body = [None] + [pi[10 * (i - 1) : 10 * i] for i in range(1, n)]
        if isinstance(pi, np.ndarray):
            body = [None] + [ca.DM(b) for b in body[1:]]
        for i in range(n - 1, 0, -1):  # the composite inertias, children before parents
            parent = joints[i].parent
            if parent > 0:
                body[parent] = body[parent] + _inertia_act(*place[i], body[i])
        S = self._motion_subspaces()
        M = [[ca.SX(0.0)] * h for _ in range(h)]

        def project(v, w, f, nn):
            return sum(float(v[r]) * f[r] for r in range(3) if v[r]) + sum(
                float(w[r]) * nn[r] for r in range(3) if w[r]
            )

        for i in range(1, n):
            forces = [(b, _inertia_mul(body[i], ca.DM(v), ca.DM(w))) for b, v, w in S[i]]
            for a, v, w in S[i]:
                for b, (f, nn) in forces:
                    M[a][b] = M[a][b] + project(v, w, f, nn)
            j = i
            while forces and joints[j].parent > 0:
                forces = [(b, _force_act(*place[j], f, nn)) for b, (f, nn) in forces]
                j = joints[j].parent
                for a, v, w in S[j]:
                    for b, (f, nn) in forces:
                        value = project(v, w, f, nn)
                        M[a][b] = M[a][b] + value
                        M[b][a] = M[b][a] + value
        armature = pi[10 * (n - 1) :]
        eye = np.eye(h)
        for k in range(self.n_act):  # the rotor of actuated joint k: armature · (∂rate_k/∂ż)ᵀ(∂rate_k/∂ż)
            row = np.array([float(ca.evalf(self._rate(k, ca.DM(eye[:, c])))) for c in range(h)])
            for a in np.flatnonzero(row):
                for b in np.flatnonzero(row):
                    M[a][b] = M[a][b] + armature[k] * (row[a] * row[b])
        full = ca.vertcat(*[ca.horzcat(*r) for r in M])
        return ca.triu(full) + ca.triu(full, False).T  # exactly symmetric (its upper triangle)

    def joint_motions(self, q, dz, joints) -> dict:
        """Each Pinocchio joint of ``joints``: its world pose, its spatial velocity and
        acceleration at ``z̈ = 0`` (no gravity) in world axes at its origin, and its Jacobian
        ``(R, p, v, ω, a, α, J)`` — Pinocchio's ``oMi`` and ``v``, ``a`` of
        ``forwardKinematics(q, S_pin ż, 0)``, rotated to the world, and ``J`` (6, h) with
        ``(v, ω) = J ż`` (``LOCAL_WORLD_ALIGNED``), each column the ancestors' motions for that
        rate moved to the joint's origin (no differentiation of ``v``: a third of the operations)."""
        wanted = set(int(j) for j in joints)
        place = self._placements(q)
        S = self._motion_subspaces()
        zero = ca.SX.zeros(self.h)
        n = len(self._joints)
        world: list = [(ca.SX.eye(3), ca.SX.zeros(3))] + [None] * (n - 1)
        vel = [(ca.SX.zeros(3), ca.SX.zeros(3))] * n
        acc = [(ca.SX.zeros(3), ca.SX.zeros(3))] * n
        out = {}
        if 0 in wanted:  # the universe: what the world's bodies move with (they do not)
            z3 = ca.SX.zeros(3)
            out[0] = (ca.SX.eye(3), z3, z3, z3, z3, z3, ca.SX.zeros(6, self.h))
        for i in range(1, n):
            j = self._joints[i]
            R, p = place[i]
            Rp, pp = world[j.parent]
            world[i] = (Rp @ R, pp + Rp @ p)
            vJ, wJ = self._joint_rate(j, dz)
            aJ, bJ = self._joint_rate(j, zero)
            v, w = _motion_inv(R, p, *vel[j.parent])
            v, w = v + vJ, w + wJ
            a, b = _motion_inv(R, p, *acc[j.parent])
            cv, cw = _cross_motion(v, w, vJ, wJ)
            vel[i], acc[i] = (v, w), (a + aJ + cv, b + bJ + cw)
            if i in wanted:
                Rw, pw = world[i]
                (a, b) = acc[i]
                out[i] = (Rw, pw, Rw @ v, Rw @ w, Rw @ a, Rw @ b, self._jacobian(i, world, S))
        return out

    def _jacobian(self, i: int, world: list, S: list):
        """Joint ``i``'s Jacobian (6, h) in world axes at its origin, from its ancestors' world
        poses and motion subspaces: column k is ``Σ_a (R_a v + R_a ω × (p_i − p_a), R_a ω)``."""
        cols = [[ca.SX(0.0)] * 6 for _ in range(self.h)]
        p_i = world[i][1]
        a = i
        while a > 0:
            Ra, pa = world[a]
            r = p_i - pa
            for k, v, w in S[a]:
                wl = Ra @ ca.DM(w)
                vl = Ra @ ca.DM(v) + ca.cross(wl, r)
                column = [vl[0], vl[1], vl[2], wl[0], wl[1], wl[2]]
                cols[k] = [c + x for c, x in zip(cols[k], column, strict=True)]
            a = self._joints[a].parent
        return ca.horzcat(*[ca.vertcat(*c) for c in cols])

    def _ee_pose(self, q):
        joints = self._joints
        chain = []
        i = self._ee_joint
        while i > 0:
            chain.append(i)
            i = joints[i].parent
        R, p = ca.SX.eye(3), ca.SX.zeros(3)
        place = self._placements(q)
        for i in reversed(chain):
            Ri, pi = place[i]
            p = p + R @ pi
            R = R @ Ri
        return R @ ca.DM(self._ee_R), p + R @ ca.DM(self._ee_p)

    # ---- the fast-path methods of MobileManipulator --------------------------------------------
    def step_model(self, q, dz) -> SymbolicStepModel:
        """The robot at symbolic ``(q, ż)`` as a limit may ask it
        (:class:`~mobman_pin.model.step_model.StepModel`)."""
        return SymbolicStepModel(self, q, dz)

    def allocate(self, tau):
        """The actuators' least-norm torques of the generalized force ``tau`` (a differential
        drive's torques are its generalized forces: ``tau`` itself)."""
        return tau if self._Ainv is None else self._Ainv @ tau

    def generalized_force(self, torques):
        """``Sᵀ E T`` of the actuators' torques (``T`` itself on a differential drive)."""
        return torques if self._A is None else self._A @ torques

    def S(self, q):
        """``S(q)`` of eq. 3 (nq, h)."""
        c, s = ca.cos(q[2]), ca.sin(q[2])
        nb, nw, na = self.n_base, self.n_wheels, self.n_arm
        R = ca.vertcat(ca.horzcat(c, -s, 0.0), ca.horzcat(s, c, 0.0), ca.horzcat(0.0, 0.0, 1.0))
        return ca.vertcat(
            ca.horzcat(R @ self._B, ca.SX.zeros(3, na)),  # the platform: R(φ) B
            ca.horzcat(self._W, ca.SX.zeros(nw, na)),  # the wheels: W
            ca.horzcat(ca.SX.zeros(na, nb), ca.SX.eye(na)),  # the arm
        )

    def qdot(self, q, dz):
        """``q̇ = S(q) ż`` (nq,)."""
        nb = self.n_base
        t = self._B @ dz[:nb]  # the body twist
        c, s = ca.cos(q[2]), ca.sin(q[2])
        return ca.vertcat(c * t[0] - s * t[1], s * t[0] + c * t[1], t[2], self._W @ dz[:nb], dz[nb:])

    def mass_and_bias(self, q, dz):
        """Reduced ``M`` (h, h) and ``C + G`` (h,)."""
        key = ("mb", id(q), id(dz))
        if key not in self._cache:
            zero = ca.SX.zeros(self.h)
            self._cache[key] = (self._crba(q), self._rnea(q, dz, zero, True), q, dz)
        return self._cache[key][:2]

    def floor_wrench(self, q, dz, ddz):
        """The floor's wrench on the robot ``[Σ F, Σ (p − o) × F]`` (6,) [N, N·m] for the motion
        ``(q, ż, z̈)``: the root joint's force in its own frame, the platform frame about its
        origin ``o`` on the ground (what :class:`~mobman_pin.model.ground.GroundModel` computes
        from the centroidal dynamics; the same number by Newton-Euler for the whole tree).

        Raises:
            ModelError: If the planar joint's placement is not the identity (the platform frame
                would not be the joint's).
        """
        planar = next(j for j in self._joints if j.kind == "planar")
        if not (np.allclose(planar.R0, np.eye(3), atol=0) and not planar.p0.any()):
            raise ModelError(f"the planar root joint of {self.name!r} has a placement: no floor wrench")
        return self._rnea(q, dz, ddz, True, root=True)

    def actuated_torques(self, q, dz, ddz):
        """The actuated joints' torques (n_act,) of the unreduced dynamics ``H a + b`` for the motion
        ``(q, ż, z̈)`` (gravity on): what each joint's drive must give, before the rolling
        constraints' forces share them out (a mecanum wheel's floor force)."""
        return self._rnea(q, dz, ddz, True, joints_only=True)

    def constrained_acceleration(self, q, dz, tau):
        """``z̈ = M⁻¹ (Sᵀ E T − C − G)`` (h,): the constrained dynamics reduced onto ``ż``.

        With ``outline``, a call of one CasADi function ``(q, ż, τ, inertias) → z̈`` kept out of
        line (``never_inline``): the plant's RK4 stages and the ground forces share one copy of
        its code, which halves the generated C of the larger robots and their compile time (on
        CasADi's VM the calls cost more than they save: there it is inlined).
        """
        if not self.outline:
            M, CG = self.mass_and_bias(q, dz)
            return SYMBOLIC.spd_solve(M, self.generalized_force(tau) - CG)
        if self._accel is None:
            qs, dzs, ts = ca.SX.sym("q", self.nq), ca.SX.sym("dz", self.h), ca.SX.sym("tau", self.n_act)
            pi = ca.SX.sym("inertia", dynamic_parameters(self.robot).size)
            M, CG = SymbolicRobot(self.robot, pi).mass_and_bias(qs, dzs)
            self._accel = ca.Function(
                "mobman_accel",
                [qs, dzs, ts, pi],
                [SYMBOLIC.spd_solve(M, self.generalized_force(ts) - CG)],
                {"never_inline": True, "cse": True},
            )
        return self._accel(q, dz, tau, self.inertia)

    def _task(self, q, dz, task_dim: int):
        key = ("task", id(q), id(dz), task_dim)
        if key not in self._cache:
            R, p = self._ee_pose(q)
            S = self.S(q)
            qd = S @ dz
            Jp = ca.jacobian(p, q) @ S
            if task_dim == 6:
                Rd = ca.reshape(ca.jtimes(ca.vec(R), q, qd), 3, 3)
                Om = Rd @ R.T
                w = 0.5 * ca.vertcat(Om[2, 1] - Om[1, 2], Om[0, 2] - Om[2, 0], Om[1, 0] - Om[0, 1])
                J = ca.vertcat(Jp, ca.jacobian(w, dz))
            else:
                J = Jp[:task_dim, :]
            Jdz = J @ dz
            self._cache[key] = (R, p, J, ca.jtimes(Jdz, q, qd), qd, q, dz)
        return self._cache[key][:5]

    def control_terms(self, q, dz, task_dim: int = 2) -> ControlTerms:
        """``M, C + G, J, J̇ż, x_ee, R_ee`` as expressions (see ``MobileManipulator.control_terms``)."""
        if task_dim not in TASK_DIMS:
            raise ModelError(f"task_dim must be one of {TASK_DIMS}, got {task_dim!r}")
        M, CG = self.mass_and_bias(q, dz)
        R, p, J, Jdot_dz, _ = self._task(q, dz, task_dim)
        return ControlTerms(M, CG, J, Jdot_dz, p[:2] if task_dim == 2 else p, R)

    def control_rates(self, q, dz, task_dim: int = 2) -> DynamicsRates:
        """``Ṁ`` and ``J̇`` along ``q̇ = S(q) ż``, by forward-mode differentiation."""
        M, _ = self.mass_and_bias(q, dz)
        _, _, J, _, qd = self._task(q, dz, task_dim)
        h = self.h
        Mdot = ca.reshape(ca.jtimes(ca.vec(M), q, qd), h, h)
        Jdot = ca.reshape(ca.jtimes(ca.vec(J), q, qd), J.shape[0], h)
        return DynamicsRates(Mdot, Jdot)

    def __repr__(self) -> str:
        return f"SymbolicRobot({self.name!r}, h={self.h})"

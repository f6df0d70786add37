"""Self-collision as a limit of the constraint stack: the arm keeps off base, torso and head.

**Geometry.** The robot's own URDF collision geometry (Pinocchio's collision model) as convex
hulls: one per arm link (the wrist and hand, which all move with the last joint, one), one per
geometry of base, torso and head. coal's GJK between hulls costs about 10 µs a pair; between the
meshes themselves 100 µs and more. A hull contains its meshes, so a distance between hulls is
never larger than between the meshes: the limit is conservative.

**Pairs and padding** as PAL ships them for TIAGo
(``tiago_description/config/collision/collision_parameters.yaml``): every geometry of an arm
link (the links moved by the arm joints, hand included) against every geometry of the base,
torso and head, less PAL's blacklisted link pairs (``arm_2_link`` with ``torso_lift_link``) and
``arm_1_link`` against the torso it is mounted on; the padding (0.025 m)
on PAL's ``links_with_padding``. The distance kept is ``padding + collision_margin``.

**The rows.** For a pair at distance ``d`` with witness points ``p_a`` (arm) and ``p_b`` (body) and
normal ``n`` (from a to b), ``ḋ = nᵀ (J_b − J_a) ż`` and, with ``n`` held over the period,
``d̈ = nᵀ (J_b − J_a) z̈ + nᵀ (a_b − a_a)`` (``a``: the points' accelerations at ``z̈ = 0``;
Pinocchio's planar velocity is ``S_pin ż`` with a constant ``S_pin``, so no other drift). The
second-order barrier ``d̈ + 2α ḋ + α² (d − d_min) ≥ 0`` (critically damped, time constant
``1/α`` = :data:`BARRIER_TIME`) is one row in ``τ`` through ``z̈ = M⁻¹ (τ − C − G)``: the
distance may fall towards ``d_min`` no faster than that.

**Which pairs give a row.** A pair gives a row when its hulls are closer than ``d_min +
activation`` (:data:`ACTIVATION_DISTANCE` by default); the rows of pairs farther apart could only
bind at an approach faster than ``α · activation / 2`` (0.8 m/s). Two lower bounds on a pair's
distance decide most pairs without its hulls, each exact in what it skips: the gap between the
bodies' bounding spheres, then the largest gap between the projections of their oriented
bounding boxes (principal axes of the hull's vertices) on the separating axis test's 15 axes.
Of TIAGo's 54 pairs, about 13 pass the spheres, 5 the boxes, and 1 is near (the arm moving
about its workspace, 0.5 s). The reference path asks coal for the pairs past the spheres and
keeps those within reach; the compiled loop adds the boxes' bound and GJK's own
(``csrc/collision.c``): the same rows.

**The smallest distance recorded** (``min_self_distance``) is each pair's hull distance where it is
below ``d_min + activation``, and beyond that a lower bound: the larger of that threshold and the
spheres' gap. It is exact wherever the limit can act.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model.robot import MobileManipulator
from .collision_geometry import (
    Body,
    convex_hull,
    geometry_vertices,
    joint_frame_vertices,
    link_of,
    oriented_box,
    pal_collision_parameters,
)
from .constraint_stack import LoopKernel, Priority, Rows

__all__ = [
    "ACTIVATION_DISTANCE",
    "BARRIER_TIME",
    "GJK_TOLERANCE",
    "Body",
    "CollisionLimit",
    "CollisionPair",
    "SelfCollisionLimit",
    "arm_bodies",
    "pal_collision_parameters",
    "self_collision_limit",
    "self_collision_parts",
]

#: Time constant of the distance barrier [s].
BARRIER_TIME = 0.05
#: coal's GJK tolerance for the pairs' distances (its default, 1e-6, moves the witness points by
#: a micrometre: TIAGo's arm near its torso then ends 2e-5 rad from the compiled loop's GJK in 3 s;
#: at 1e-12 the two agree to 2e-15 rad).
GJK_TOLERANCE = 1e-12
#: Pairs farther apart than this beyond ``d_min`` give no row [m] (the default ``activation``).
ACTIVATION_DISTANCE = 0.08
_BODY_PREFIXES = ("base_link", "torso", "head")


class CollisionPair(NamedTuple):
    """Two geometries of the collision model and the distance kept between them.

    Attributes:
        arm: Index of the moving geometry (an arm link's, or the robot's against the world).
        body: Index of the other (the base's, torso's or head's; an obstacle's).
        d_min: The distance kept [m] (padding + margin).
    """

    arm: int
    body: int
    d_min: float


class CollisionLimit:
    """Convex bodies kept apart in pairs (module docstring): the arm off base, torso and head, and
    the robot off the world's obstacles (bodies on the universe, joint 0;
    :mod:`~mobman_pin.control.world_collision`).

    Args:
        robot: The robot (its kinematics).
        bodies: The convex objects.
        pairs: ``CollisionPair(arm, body, d_min)`` by index into ``bodies``.
        activation: A pair gives a row when its distance is below ``d_min + activation`` [m].
        groups: The name of each group's smallest distance in the diagnostics.
        pair_groups: Each pair's group, an index into ``groups`` (default: all the first).
        name: The limit's name in reports.
    """

    priority = Priority.SAFETY
    #: The compiled loop computes its rows in C (:class:`~mobman_pin.control.constraint_stack.LoopKernel`).
    loop_kernel = LoopKernel.CONVEX_PAIRS

    def __init__(
        self,
        robot: MobileManipulator,
        bodies: list[Body],
        pairs: list[CollisionPair],
        activation: float = ACTIVATION_DISTANCE,
        groups: tuple[str, ...] = ("min_self_distance",),
        pair_groups: list[int] | np.ndarray | None = None,
        name: str = "self-collision",
    ) -> None:
        if not (np.isfinite(activation) and activation >= 0.0):
            raise ConfigError(f"the collision activation distance must be ≥ 0 m, got {activation!r}")
        self.robot = robot
        self.name = name
        self.groups = tuple(groups)
        self.activation = float(activation)
        self.bodies = list(bodies)
        self.pairs = list(pairs)
        gm = pin.GeometryModel()
        for b in self.bodies:
            gm.addGeometryObject(
                pin.GeometryObject(b.name, b.joint, pin.SE3.Identity(), convex_hull(b.points))
            )
        for a, b, _ in self.pairs:
            gm.addCollisionPair(pin.CollisionPair(a, b))
        self.geometry = gm
        self._gdata = pin.GeometryData(gm)
        for request in self._gdata.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE
        self._model = robot.model
        self._data = robot.model.createData()
        self._S = robot.S_pin
        self._joint = np.array([b.joint for b in self.bodies])
        centre = [b.points.mean(axis=0) for b in self.bodies]
        self._centre = np.array(centre)
        self._radius = np.array(
            [np.linalg.norm(b.points - c, axis=1).max() for b, c in zip(self.bodies, centre, strict=True)]
        )
        self._pa = np.array([p.arm for p in self.pairs])
        self._pb = np.array([p.body for p in self.pairs])
        self._dmin = np.array([p.d_min for p in self.pairs])
        self._group = (
            np.zeros(len(self.pairs), dtype=int) if pair_groups is None else np.array(pair_groups, int)
        )
        if self._group.shape != (len(self.pairs),) or (
            self.pairs and not 0 <= self._group.min() <= self._group.max() < len(self.groups)
        ):
            raise ConfigError(f"a collision pair's group is not one of {self.groups}")
        self._reach = self._dmin + self.activation
        self._boxes = tuple(
            np.array(x) for x in zip(*(oriented_box(b.points) for b in self.bodies), strict=True)
        )
        #: Each group's smallest distance over its pairs at the last :meth:`rows` [m] (exact below
        #: a pair's ``d_min + activation``, a lower bound beyond it: module docstring).
        self.last_min_distances = np.full(len(self.groups), np.inf)

    @property
    def spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """The broad phase's bounding spheres: centres (n_bodies, 3) in their joints' frames, radii."""
        return self._centre, self._radius

    @property
    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bodies' oriented bounding boxes in their joints' frames: centres (n_bodies, 3),
        axes (n_bodies, 3, 3; the columns), half extents (n_bodies, 3)."""
        return self._boxes

    @property
    def pair_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pairs as arrays: arm body, other body (indices into :attr:`bodies`), ``d_min`` [m]."""
        return self._pa, self._pb, self._dmin

    @property
    def pair_groups(self) -> np.ndarray:
        """Each pair's group (an index into :attr:`groups`)."""
        return self._group

    @property
    def last_min_distance(self) -> float:
        """The smallest distance over every pair at the last :meth:`rows` [m]."""
        return float(self.last_min_distances.min()) if self.groups else np.inf

    def hull_vertices(self) -> list[np.ndarray]:
        """Each body's convex hull's vertices (k, 3) in its joint's frame (the hull coal holds;
        fewer than the body's points: 26 of 1702 for TIAGo's wrist and hand)."""
        return [
            np.asarray(geometry_vertices(go.geometry), dtype=float) for go in self.geometry.geometryObjects
        ]

    def hull_neighbours(self) -> list[list[list[int]]]:
        """Each hull's vertices' neighbours along its edges (indices into :meth:`hull_vertices`):
        a support point is found by climbing them (a vertex no neighbour beats maximizes a linear
        function over a convex polytope)."""
        out = []
        for go in self.geometry.geometryObjects:
            g = go.geometry
            out.append([[int(j) for j in g.neighbors(i)] for i in range(g.num_points)])
        return out

    def distances(self, q: np.ndarray) -> np.ndarray:
        """The distance of every pair at ``q`` (no broad phase) [m]."""
        m, d = self._model, self._data
        pin.forwardKinematics(m, d, self.robot.to_pinocchio(q))
        pin.updateGeometryPlacements(m, d, self.geometry, self._gdata)
        return np.array(
            [pin.computeDistance(self.geometry, self._gdata, k).min_distance for k in range(len(self.pairs))]
        )

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Each group's smallest distance [m] at the last :meth:`rows` (``min_self_distance``,
        ``min_world_distance``)."""
        return {name: np.array(d) for name, d in zip(self.groups, self.last_min_distances, strict=True)}

    def group_minima(self, distances: np.ndarray) -> np.ndarray:
        """Each group's smallest of per-pair ``distances`` (inf for a group without a pair)."""
        out = np.full(len(self.groups), np.inf)
        np.minimum.at(out, self._group, distances)
        return out

    def _gaps(self) -> np.ndarray:
        """Bounding-sphere gaps of every pair at the current kinematics (a lower bound) [m]."""
        d = self._data
        joints = np.unique(self._joint)
        R = {j: d.oMi[int(j)].rotation for j in joints}
        t = {j: d.oMi[int(j)].translation for j in joints}
        world = np.array([R[j] @ c + t[j] for j, c in zip(self._joint, self._centre, strict=True)])
        sep = np.linalg.norm(world[self._pa] - world[self._pb], axis=1)
        return sep - self._radius[self._pa] - self._radius[self._pb]

    def rows(self, step) -> Rows:
        m, d, robot = self._model, self._data, self.robot
        h = step.tau.size
        qp = robot.to_pinocchio(step.q)
        pin.forwardKinematics(m, d, qp, self._S @ step.dz, np.zeros(m.nv))
        # each pair's distance where it is below its reach, else a lower bound at or beyond it (the
        # boxes' bound, which the C loop adds, changes no row: here coal is cheaper than it)
        bound = self._gaps()
        maybe = np.flatnonzero(bound < self._reach)
        bound = np.maximum(bound, self._reach)
        if maybe.size:
            pin.updateGeometryPlacements(m, d, self.geometry, self._gdata)
        found = [(k, pin.computeDistance(self.geometry, self._gdata, int(k))) for k in maybe]
        found = [(k, res) for k, res in found if res.min_distance < self._reach[k]]
        for k, res in found:
            bound[k] = res.min_distance
        self.last_min_distances = self.group_minima(bound)
        if not found:
            return Rows(np.zeros((0, h)), np.zeros(0))
        pin.computeJointJacobians(m, d, qp)
        near = np.array([k for k, _ in found])
        pa = np.array([res.getNearestPoint1() for _, res in found])  # first: the arm
        pb = np.array([res.getNearestPoint2() for _, res in found])
        n = np.array([res.normal for _, res in found])  # the normal points from the arm to the body
        dist = bound[near]
        Ja, aa = self._points_motion(self._joint[self._pa[near]], pa, n)
        Jb, ab = self._points_motion(self._joint[self._pb[near]], pb, n)
        Jd = (Jb - Ja) @ self._S  # (k, h): ḋ = Jd ż
        rate, drift = Jd @ step.dz, ab - aa
        # d̈ + 2α ḋ + α² (d − d_min) ≥ 0 with d̈ = Jd M⁻¹ (τ − C − G) + drift
        alpha = 1.0 / BARRIER_TIME
        rows = Jd @ step.Minv
        hh = drift - rows @ step.CG + 2 * alpha * rate + alpha**2 * (dist - self._dmin[near])
        return Rows(-rows, hh)

    def _points_motion(
        self, joints: np.ndarray, p: np.ndarray, n: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """For points ``p`` (k, 3) [m, world] moving with ``joints`` (k,): ``nᵀ J_p`` (k, nv), the
        rows of their velocity along ``n`` (k, 3), and ``nᵀ a_p`` (k,), their acceleration along
        it at zero joint acceleration."""
        m, d = self._model, self._data
        k = len(joints)
        J = np.empty((k, 6, m.nv))
        o, w, v, al, a = (np.empty((k, 3)) for _ in range(5))
        for j in np.unique(joints):
            sel = joints == j
            oMi = d.oMi[int(j)]
            R = oMi.rotation
            J[sel] = pin.getJointJacobian(m, d, int(j), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            o[sel] = oMi.translation
            vj, aj = d.v[int(j)], d.a[int(j)]  # local: rotate to world axes
            w[sel], v[sel] = R @ vj.angular, R @ vj.linear
            al[sel], a[sel] = R @ aj.angular, R @ aj.linear
        r = p - o
        # v_p = v_lin + ω × r:  nᵀ J_p = nᵀ J_lin − (n × r)ᵀ J_ang
        nJ = np.einsum("ki,kij->kj", n, J[:, :3]) - np.einsum("ki,kij->kj", np.cross(n, r), J[:, 3:])
        acc = a + np.cross(al, r) + np.cross(w, v + np.cross(w, r))
        return nJ, np.einsum("ki,ki->k", n, acc)


def self_collision_limit(
    robot: MobileManipulator, margin: float, dt: float, activation: float = ACTIVATION_DISTANCE
) -> CollisionLimit | None:
    """The self-collision limit of a robot whose pairs are known (TIAGo: PAL's file next to its
    URDF), or ``None`` (:func:`self_collision_parts`)."""
    parts = self_collision_parts(robot, margin)
    return None if parts is None else CollisionLimit(robot, *parts, activation)


def arm_bodies(robot: MobileManipulator, model: pin.GeometryModel) -> list[Body]:
    """One body per arm joint: the hull of ``model``'s geometries that move with it (the wrist
    and the hand, which all move with the last joint, one)."""
    m = robot.model
    out = []
    for joint_name in robot.arm_joints:
        j = m.getJointId(joint_name)
        members = [go for go in model.geometryObjects if go.parentJoint == j]
        if members:
            link = joint_name.replace("_joint", "_link")
            links = frozenset({link, *(link_of(go.name) for go in members)})
            out.append(Body(link, j, links, np.vstack([joint_frame_vertices(go) for go in members])))
    return out


def self_collision_parts(
    robot: MobileManipulator, margin: float
) -> tuple[list[Body], list[CollisionPair]] | None:
    """The bodies and pairs of the self-collision limit of a robot whose pairs are known (TIAGo:
    PAL's file next to its URDF), or ``None``. The arm's geometries are merged per joint
    (:func:`arm_bodies`); the base's, torso's and head's are kept one by one."""
    cm = robot.collision_model
    src = getattr(robot, "source", None)
    if cm is None or getattr(src, "name", None) != "tiago":
        return None
    from ..model.robots import example_robot_data_share

    yaml = (
        example_robot_data_share()
        / "example-robot-data/robots/tiago_description/config/collision/collision_parameters.yaml"
    )
    if not yaml.is_file():
        return None
    padding, padded, blacklist = pal_collision_parameters(yaml)
    m = robot.model
    bodies = arm_bodies(robot, cm)
    arm = list(range(len(bodies)))
    arm_joints = {m.getJointId(n) for n in robot.arm_joints}
    body = []
    for go in cm.geometryObjects:
        link = link_of(go.name)
        if go.parentJoint not in arm_joints and link.startswith(_BODY_PREFIXES):
            body.append(len(bodies))
            bodies.append(Body(go.name, go.parentJoint, frozenset({link}), joint_frame_vertices(go)))
    pairs = []
    for ia in arm:
        for ib in body:
            la, lb = bodies[ia].links, next(iter(bodies[ib].links))
            mounted = bodies[ia].name == "arm_1_link" and lb.startswith("torso")
            if mounted or any(frozenset({x, lb}) in blacklist for x in la):
                continue
            pad = padding if (la & padded or lb in padded) else 0.0
            pairs.append(CollisionPair(ia, ib, pad + float(margin)))
    return (bodies, pairs) if pairs else None


#: The name the limit had when it held self-collision alone.
SelfCollisionLimit = CollisionLimit

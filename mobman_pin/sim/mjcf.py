"""An MJCF (MuJoCo) model generated from a robot's Pinocchio model: the same bodies, inertias and
joints, a free-floating chassis instead of the planar joint, and contact geometry on a floor.

MuJoCo's own URDF import does not fit: it turns a planar joint into two slides and a hinge and
creates no contact geometry without ``<collision>`` elements. Here every body of the reduced
Pinocchio model (locked joints already merged) becomes a MuJoCo body with the same placement,
mass, centre of mass and inertia; the planar root becomes a ``<freejoint/>`` body at the planar
frame (on the ground); every revolute joint a hinge about the same axis, with a motor.

Contact geometry (the known remedies for wheels that bounce and chatter on hard contacts):

- **tyres**: a sphere of the wheel radius at each driven wheel's centre — a primitive with one
  contact point below the axle — or (``tyre="cylinder"``) the wheel's own cylinder,
  :data:`TYRE_WIDTH` wide, about the wheel's spin axis, which touches with two rim points that
  scrub when the base turns; sliding friction ``ground_friction``, no torsional or rolling
  friction (``condim=3``);
- **mecanum wheels** (a holonomic base): ``mujoco_rollers`` passive rollers on each wheel's rim,
  each a body on a frictionless hinge with a sphere of half the wheel's radius, its centre half a
  radius from the axle, its axis at the wheel's roller angle from the axle when it is the one
  below it — so the lowest point of the rim is where the ideal model's contact is, the rim
  dips by ``r/2 (1 − cos(π/N))`` between two rollers (0.7 mm at N = 16 on TIAGo Pro) and the
  roller angle seen at the floor varies by ``tan γ cos(π/N)``; the rollers carry
  :data:`ROLLER_MASS_SHARE` of the wheel's mass (the hub the rest), the ideal model none;
- every hinge gets the Pinocchio model's ``armature`` (a wheel's drive inertia,
  :meth:`~mobman_pin.model.robot.MobileManipulator.with_wheel_armature`);
- **supports**: every collision sphere on the chassis near the ground (casters, tip-stops),
  frictionless (``condim=1``);
- the floor is a plane with friction 0 (MuJoCo combines friction as the maximum of the two
  geoms, so the floor must not add any) and ``condim=1``;
- both geoms of a contact get the same contact parameters, ``solref = (timeconst, 1)`` and
  ``solimp = (0.9, 0.95, 0.001)``: critically damped, time constant :data:`CONTACT_TIMECONST`
  (5 ms, against MuJoCo's default 20 ms), so nothing is mixed between the two;
- elliptic friction cones (MuJoCo's pyramidal cones tip the robot over within 1 ms at μ = 100);
- robot geoms collide with the floor, and with each other only as the robot's self-collision
  limit pairs them (:mod:`mobman_pin.control.self_collision`: TIAGo's arm against its base,
  torso and head, the same convex hulls, as explicit contact pairs), so that an arm driven into
  the torso meets it;
- every joint with a URDF range is a limited hinge (a hard stop at the range, as on the robot).

Measured on the paper scenario (inertia weighting, eq. 17, 20 s; docs/reproduction.md): with
sphere tyres, elliptic cones and 5 ms contacts, μ = 100 reproduces the ideal run's end-effector
RMS error to 0.1 %; without limits, cylinder tyres diverge at μ = 1 within 35 ms; 20 ms contacts
leave the end effector 0.6 mm off over the last 2 s (5 ms: 0.06 mm). Cylinder tyres hop when
their rims scrub; on the paper's bare wheels (0.0002 kg·m²) that is chaotic, with a drive's
inertia (``wheel_armature`` ≥ 0.001 kg·m²) it is not (docs/reproduction.md, "Every limit").
"""

from __future__ import annotations

from typing import NamedTuple
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from ..errors import ModelError
from ..model.ground import chassis_spheres
from ..model.robot import MobileManipulator
from .configs import CONTACT_TIMECONST, PlantConfig

__all__ = ["CONTACT_TIMECONST", "MjcfModel", "MjcfOptions", "mjcf_of"]

#: Width of a cylinder tyre (``mujoco_tyre="cylinder"``) [m].
TYRE_WIDTH = 0.025
#: Collision spheres on the chassis whose lowest point is below this height [m] become supports.
_SUPPORT_HEIGHT = 0.02
#: The share of a mecanum wheel's mass its rollers carry in the MuJoCo model.
ROLLER_MASS_SHARE = 0.1
#: A roller's armature [kg·m²] (MuJoCo's stability with tiny rollers; they spin free otherwise).
ROLLER_ARMATURE = 1e-5


class MjcfModel(NamedTuple):
    """The generated model and the names that map it back to the robot.

    Attributes:
        xml: The MJCF document.
        root: Name of the free-floating chassis body.
        joints: Motor hinge names in the order of the torques (wheels, then arm joints).
        tyres: Geom names of the tyres (right and left; a mecanum wheel's rollers, wheel by wheel).
        supports: Geom names of the passive supports (casters, tip-stops).
        self_pairs: The arm–body geom pairs that collide (the self-collision limit's pairs).
    """

    xml: str
    root: str
    joints: tuple[str, ...]
    tyres: tuple[str, ...]
    supports: tuple[str, ...]
    self_pairs: tuple[tuple[str, str], ...] = ()
    #: The wheel (index in ``robot.wheel_joints``) each tyre geom belongs to.
    tyre_wheel: tuple[int, ...] = (0, 1)
    #: The robot–obstacle geom pairs that collide (the world-collision limit's pairs).
    world_pairs: tuple[tuple[str, str], ...] = ()
    #: The motor of each of ``joints`` (empty: named as the joints, as the generated model's).
    actuators: tuple[str, ...] = ()
    #: The floor's geom.
    floor: str = "floor"


def _v(a) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.asarray(a).ravel())


def _quat(R: np.ndarray) -> str:
    q = pin.Quaternion(R)  # x, y, z, w
    return _v([q.w, q.x, q.y, q.z])


def _z_onto(axis: np.ndarray) -> np.ndarray:
    """A rotation that takes the z axis (a MuJoCo cylinder's) onto the unit vector ``axis``."""
    return pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), np.asarray(axis, float)).matrix()


def _axes(model: pin.Model) -> dict[int, np.ndarray]:
    """The rotation axis (in the joint's frame) of every one-degree-of-freedom joint."""
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    out = {}
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nv == 1:
            J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL)[:, joint.idx_v]
            if np.linalg.norm(J[:3]) > 1e-9:
                raise ModelError(
                    f"joint {model.names[j]!r} is prismatic: the MuJoCo plant supports revolute joints"
                )
            out[j] = J[3:] / np.linalg.norm(J[3:])
    return out


#: How the MuJoCo model is made: the MuJoCo settings of :class:`~mobman_pin.sim.configs.PlantConfig`
#: (``ground_friction``, ``timestep``, ``integrator``, ``tyre``, ``cone``, ``timeconst``),
#: declared once there.
MjcfOptions = PlantConfig


def mjcf_of(robot: MobileManipulator, options: MjcfOptions | None = None, obstacles: tuple = ()) -> MjcfModel:
    """The MJCF of ``robot`` on a floor (module docstring), among ``obstacles``.

    Args:
        robot: The robot (its collision model gives the supports).
        options: How to make it (:class:`MjcfOptions`; the defaults by default).
        obstacles: Static obstacles (:mod:`mobman_pin.model.world`), as the polytopes the
            world-collision limit sees.

    Raises:
        ModelError: If a joint is neither the planar root nor revolute.
    """
    o = options or MjcfOptions()
    ground_friction, timestep, integrator, timeconst, tyre, cone = (
        o.ground_friction, o.timestep, o.integrator.value, o.timeconst, o.tyre.value, o.cone.value
    )  # fmt: skip
    m = robot.model
    axes = _axes(m)
    planar = next(j for j in range(1, m.njoints) if m.joints[j].shortname() == "JointModelPlanar")
    r = robot.geometry.r
    children: dict[int, list[int]] = {}
    for j in range(1, m.njoints):
        children.setdefault(m.parents[j], []).append(j)
    solref = f'solref="{timeconst:.17g} 1" solimp="0.9 0.95 0.001"'
    supports: list[str] = []
    geoms_of: dict[int, list[str]] = {}
    inner: dict[int, list[str]] = {}  # bodies inside a joint's body (a mecanum wheel's rollers)
    # Each wheel on the floor: a tyre, or (a roller angle γ ≠ 0: a mecanum or omni wheel) its rollers
    g = robot.geometry
    tyres, tyre_wheel = [], []
    for k, (name, gamma) in enumerate(zip(robot.wheel_joints, g.roller_angles, strict=True)):
        j = m.getJointId(name)
        if gamma:
            geoms = _rollers(robot, k, planar, axes, o.rollers, ground_friction, solref, inner)
        else:
            geoms = [f"tyre_{g.wheel_labels[k]}"]
            shape = (
                f'type="sphere" size="{r:.17g}"'
                if tyre == "sphere"
                else f'type="cylinder" size="{r:.17g} {TYRE_WIDTH / 2:.17g}" quat="{_quat(_z_onto(axes[j]))}"'
            )
            geoms_of.setdefault(j, []).append(
                f'<geom name="{geoms[0]}" {shape} condim="3" '
                f'friction="{ground_friction:.17g} 0 0" {solref} contype="2" conaffinity="1" '
                'rgba="0.1 0.1 0.1 1"/>'
            )
        tyres += geoms
        tyre_wheel += [k] * len(geoms)
    for sphere in chassis_spheres(robot):
        if sphere.center[2] - sphere.radius <= _SUPPORT_HEIGHT:
            name = f"support_{len(supports)}_{sphere.name}"
            supports.append(name)
            geoms_of.setdefault(planar, []).append(
                f'<geom name={quoteattr(name)} type="sphere" size="{sphere.radius:.17g}" '
                f'pos="{_v(sphere.center)}" condim="1" friction="0 0 0" {solref} contype="2" '
                'conaffinity="1" rgba="0.3 0.3 0.3 1"/>'
            )

    # The arm against base, torso and head, and the robot against the world's obstacles: the
    # collision limit's hulls as MuJoCo meshes (it takes their convex hull; an obstacle's is the
    # polytope the limit sees, static in the world), colliding in exactly the limit's pairs.
    assets: list[str] = []
    pairs_of: dict[str, list[tuple[str, str]]] = {}
    from ..control.world_collision import collision_limit

    limit = collision_limit(robot, 0.0, tuple(obstacles))
    if limit is not None:
        names = [f"hull_{k}_{b.name}" for k, b in enumerate(limit.bodies)]
        for mesh, b in zip(names, limit.bodies, strict=True):
            assets.append(f"<mesh name={quoteattr(mesh)} vertex={quoteattr(_v(b.points))}/>")
            geoms_of.setdefault(b.joint, []).append(
                f'<geom name={quoteattr(mesh)} type="mesh" mesh={quoteattr(mesh)} contype="0" '
                f'conaffinity="0" group="3" {solref} rgba="0.8 0.4 0.1 0.3"/>'
            )
        for p, g in zip(limit.pairs, limit.pair_groups, strict=True):
            pairs_of.setdefault(limit.groups[g], []).append((names[p.arm], names[p.body]))
    self_pairs, world_pairs = pairs_of.get("min_self_distance", []), pairs_of.get("min_world_distance", [])
    lower, upper = robot.joint_ranges
    ranges = {
        m.getJointId(n): (lo, hi)
        for n, lo, hi in zip(robot.actuator_names, lower, upper, strict=True)
        if np.isfinite(lo) and np.isfinite(hi)
    }

    joints: list[str] = []
    lines: list[str] = []

    def body(j: int, depth: int) -> None:
        pad = "  " * depth
        name = m.names[j]
        if j == planar:
            lines.append(f'{pad}<body name="{name}" pos="0 0 0">')
            lines.append(f'{pad}  <freejoint name="{name}"/>')
        else:
            M = m.jointPlacements[j]
            lines.append(f'{pad}<body name="{name}" pos="{_v(M.translation)}" quat="{_quat(M.rotation)}">')
            limited = (
                f' limited="true" range="{ranges[j][0]:.17g} {ranges[j][1]:.17g}"' if j in ranges else ""
            )  # the URDF's range: a hard stop, as on the robot
            lines.append(
                f'{pad}  <joint name="{name}" type="hinge" axis="{_v(axes[j])}" damping="0" '
                f'armature="{m.armature[m.joints[j].idx_v]:.17g}"'
                f"{limited}/>"
            )
        inertia = m.inertias[j]
        if j in inner:  # the rollers carry part of the wheel
            hub = (1 - ROLLER_MASS_SHARE) * inertia.toDynamicParameters()
            inertia = pin.Inertia.FromDynamicParameters(hub)
        mass = max(float(inertia.mass), 1e-9)
        i3 = inertia.inertia
        full = [i3[0, 0], i3[1, 1], i3[2, 2], i3[0, 1], i3[0, 2], i3[1, 2]]
        lines.append(
            f'{pad}  <inertial pos="{_v(inertia.lever)}" mass="{mass:.17g}" fullinertia="{_v(full)}"/>'
        )
        lines.extend(f"{pad}  {g}" for g in geoms_of.get(j, []))
        lines.extend(f"{pad}  {g}" for g in inner.get(j, []))
        for c in children.get(j, []):
            body(c, depth + 1)
        lines.append(f"{pad}</body>")

    body(planar, 2)
    joints = tuple(robot.actuator_names)
    motors = "\n".join(f'    <motor name="{n}" joint="{n}" gear="1"/>' for n in joints)
    pairs = "\n".join(
        f'    <pair geom1={quoteattr(a)} geom2={quoteattr(b)} condim="1" {solref}/>'
        for a, b in (*self_pairs, *world_pairs)
    )
    asset = ("  <asset>\n" + "\n".join(f"    {a}" for a in assets) + "\n  </asset>\n") if assets else ""
    contact = f"  <contact>\n{pairs}\n  </contact>\n" if pairs else ""
    world = "".join(f"\n    {g}" for g in geoms_of.get(0, []))  # the obstacles
    xml = f"""<mujoco model={quoteattr(robot.name)}>
  <compiler angle="radian" inertiafromgeom="false" boundmass="0" boundinertia="0"/>
  <option timestep="{timestep:.17g}" integrator="{integrator}" gravity="0 0 -9.81" cone="{cone}">
    <flag energy="enable"/>
  </option>
{asset}  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" condim="1" friction="0 0 0" {solref}
          contype="1" conaffinity="1"/>{world}
{chr(10).join(lines)}
  </worldbody>
{contact}  <actuator>
{motors}
  </actuator>
</mujoco>
"""
    return MjcfModel(
        xml, m.names[planar], joints, tuple(tyres), tuple(supports), tuple(self_pairs), tuple(tyre_wheel),
        tuple(world_pairs),
    )  # fmt: skip


def _rollers(robot, k: int, root: int, axes, n: int, friction: float, solref: str, inner: dict) -> list[str]:
    """The ``n`` rollers of mecanum wheel ``k`` (module docstring) as bodies in ``inner``; the names
    of their geoms."""
    m = robot.model
    data = m.createData()
    pin.forwardKinematics(m, data, pin.neutral(m))
    name, wheel = robot.wheel_joints[k], robot.geometry.wheels[k]
    j = m.getJointId(name)
    R = data.oMi[root].actInv(data.oMi[j]).rotation  # wheel frame → platform frame
    u = axes[j]
    down = R.T @ np.array([0.0, 0.0, -1.0])
    g = wheel.roller_angle
    a = R.T @ np.array([-np.sin(g), np.cos(g), 0.0])  # the roller axis below the axle
    rho = 0.5 * wheel.r
    mass = ROLLER_MASS_SHARE * float(m.inertias[j].mass) / n
    inertia = max(0.4 * mass * rho * rho, 1e-9)
    geoms = []
    for i in range(n):
        turn = pin.exp3(u * (2.0 * np.pi * i / n))
        geom = f"roller_{k}_{i}"
        geoms.append(geom)
        inner.setdefault(j, []).extend(
            [
                f'<body name="{name}_roller_{i}" pos="{_v((wheel.r - rho) * (turn @ down))}">',
                f'  <joint name="{name}_roller_{i}" type="hinge" axis="{_v(turn @ a)}" damping="0" '
                f'armature="{ROLLER_ARMATURE:.17g}"/>',
                f'  <inertial pos="0 0 0" mass="{max(mass, 1e-9):.17g}" diaginertia="{_v([inertia] * 3)}"/>',
                f'  <geom name="{geom}" type="sphere" size="{rho:.17g}" condim="3" '
                f'friction="{friction:.17g} 0 0" {solref} contype="2" conaffinity="1" '
                'rgba="0.1 0.1 0.1 1"/>',
                "</body>",
            ]
        )
    return geoms

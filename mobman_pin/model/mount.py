"""An arm mounted on a base: :func:`mount` composes the two into one mobile manipulator.

The base is a :class:`DiffDriveBase` or a :class:`MecanumBase` given by its numbers, written as
URDF here: a planar root joint on the floor under the middle of the axle (the **base frame**:
x forward, z up), the chassis a box of the given size and mass (its inertia the box's unless
given), solid-disc wheels on driven continuous joints, and for a differential drive two
massless, frictionless caster spheres touching the floor, front and back (the chassis' passive
supports, :func:`~mobman_pin.model.ground.support_points`).

The arm is a URDF: an example-robot-data name (:data:`ARMS`) or a path. Its tree is hung from the
chassis by a fixed joint at ``at`` / ``rpy`` in the base frame; a root link without inertia that
only carries the arm through a fixed joint (``world`` in UR's, z1's and xArm's files) is dropped
and its joint's placement composed into the mount's; the arm's links and joints whose names the
base uses are renamed ``arm_<name>``; ``mimic`` tags are dropped (the joints they tie, grippers'
fingers, are locked), relative mesh paths made absolute. The arm's joints are the movable ones on
the path from its root to its end effector; every other joint (fingers) is locked at neutral.

The composed URDF (:func:`mounted_urdf`'s text: give it to MuJoCo or any other tool) is loaded
by :meth:`MobileManipulator.from_urdf` from a temporary file; the robot's
:class:`~mobman_pin.model.source.RobotSource` holds the description, not a file, so its results
reload in any process (:func:`~mobman_pin.model.registry.robot_from_source` mounts it again).
tests/test_mount.py checks the composition against Pinocchio's own ``appendModel`` of the two
models.
"""

from __future__ import annotations

import copy
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import InputError, ModelError
from .registry import add_source_kind, remember_robot
from .robot import MobileManipulator
from .source import RobotSource, SourceKind

__all__ = ["ARMS", "ArmSpec", "DiffDriveBase", "MecanumBase", "MountedURDF", "mount", "mounted_urdf"]


class ArmSpec(NamedTuple):
    """An arm of example-robot-data: its URDF (under ``robots/``) and its end-effector frame."""

    urdf: str
    ee_frame: str


#: The arms :func:`mount` knows by name (example-robot-data's 6- and 7-joint arms with inertias).
ARMS: dict[str, ArmSpec] = {
    "panda": ArmSpec("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "ur3": ArmSpec("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ArmSpec("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ArmSpec("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "kinova": ArmSpec("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "z1": ArmSpec("z1_description/urdf/z1.urdf", "link06"),
    "xarm7": ArmSpec("xarm_description/urdf/xarm7.urdf", "link_eef"),
}

_BASE_LINK = "base_link"


class MountedURDF(NamedTuple):
    """What :func:`mounted_urdf` composes: the URDF's text, the end effector, the arm's joints."""

    text: str
    ee_frame: str
    arm_joints: list[str]


def _positive(value: Any, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise InputError(f"{what} must be a positive number, got {value!r}")
    return x


def _triple(value: Any, what: str, positive: bool = False) -> tuple[float, float, float]:
    try:
        t = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        t = ()
    if len(t) != 3 or not all(math.isfinite(v) for v in t) or (positive and min(t) <= 0):
        kind = "positive " if positive else ""
        raise InputError(f"{what} must be three {kind}numbers, got {value!r}")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class _Base:
    """What both bases share: the chassis box, the wheels' mass and drive limits."""

    mass: float
    size: tuple[float, float, float]
    wheel_radius: float
    wheel_mass: float = 1.0
    wheel_width: float = 0.04
    inertia: tuple[float, float, float] | None = None
    clearance: float | None = None
    effort: float = 40.0
    velocity: float = 20.0

    def __post_init__(self) -> None:
        for f in ("mass", "wheel_radius", "wheel_mass", "wheel_width", "effort", "velocity"):
            object.__setattr__(self, f, _positive(getattr(self, f), f"{type(self).__name__}.{f}"))
        object.__setattr__(self, "size", _triple(self.size, f"{type(self).__name__}.size", True))
        if self.inertia is not None:
            inertia = _triple(self.inertia, f"{type(self).__name__}.inertia (ixx, iyy, izz)", True)
            object.__setattr__(self, "inertia", inertia)
        if self.clearance is not None:
            object.__setattr__(
                self, "clearance", _positive(self.clearance, f"{type(self).__name__}.clearance")
            )

    @property
    def bottom(self) -> float:
        """The chassis' underside above the floor [m] (default: half the wheel radius)."""
        return self.clearance if self.clearance is not None else 0.5 * self.wheel_radius

    @property
    def top(self) -> float:
        """The chassis' top above the floor [m]."""
        return self.bottom + self.size[2]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": type(self).__name__, **asdict(self)}

    def _chassis(self, r: float) -> str:
        sx, sy, sz = self.size
        ixx, iyy, izz = self.inertia or (
            self.mass * (sy**2 + sz**2) / 12,
            self.mass * (sx**2 + sz**2) / 12,
            self.mass * (sx**2 + sy**2) / 12,
        )
        z = self.bottom + sz / 2 - r  # the box's centre in base_link (at the axle's height)
        box = f'<geometry><box size="{sx!r} {sy!r} {sz!r}"/></geometry>'
        return f"""
  <link name="world"/>
  <joint name="platform_joint" type="planar">
    <parent link="world"/><child link="base_footprint"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <link name="base_footprint"/>
  <joint name="base_footprint_joint" type="fixed">
    <parent link="base_footprint"/><child link="{_BASE_LINK}"/>
    <origin xyz="0 0 {r!r}" rpy="0 0 0"/>
  </joint>
  <link name="{_BASE_LINK}">
    <inertial>
      <origin xyz="0 0 {z!r}" rpy="0 0 0"/><mass value="{self.mass!r}"/>
      <inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/>
    </inertial>
    <visual><origin xyz="0 0 {z!r}" rpy="0 0 0"/>{box}
      <material name="mount_chassis"><color rgba="0.55 0.57 0.60 1"/></material></visual>
    <collision name="chassis"><origin xyz="0 0 {z!r}" rpy="0 0 0"/>{box}</collision>
    {self._supports(r)}
  </link>"""

    def _supports(self, r: float) -> str:
        return ""

    def _wheel(self, name: str, x: float, y: float, r: float) -> str:
        m, w = self.wheel_mass, self.wheel_width
        i_axle, i_diam = m * r**2 / 2, m * (3 * r**2 + w**2) / 12
        cylinder = f'<geometry><cylinder radius="{r!r}" length="{w!r}"/></geometry>'
        return f"""
  <joint name="{name}_joint" type="continuous">
    <parent link="{_BASE_LINK}"/><child link="{name}_link"/>
    <origin xyz="{x!r} {y!r} 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit effort="{self.effort!r}" velocity="{self.velocity!r}"/>
  </joint>
  <link name="{name}_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{m!r}"/>
      <inertia ixx="{i_diam!r}" ixy="0" ixz="0" iyy="{i_axle!r}" iyz="0" izz="{i_diam!r}"/></inertial>
    <visual><origin xyz="0 0 0" rpy="{math.pi / 2!r} 0 0"/>{cylinder}
      <material name="mount_wheel"><color rgba="0.08 0.08 0.08 1"/></material></visual>
    <collision><origin xyz="0 0 0" rpy="{math.pi / 2!r} 0 0"/>{cylinder}</collision>
  </link>"""


@dataclass(frozen=True)
class DiffDriveBase(_Base):
    """A differential-drive base from its numbers [kg, m]: the chassis box ``size`` (l, w, h) of
    ``mass`` (its inertia the box's unless ``inertia = (ixx, iyy, izz)`` about its centre), two
    wheels of ``wheel_radius`` at ``±half_track`` on the axle, and two casters.

    The chassis' underside is ``clearance`` above the floor (default half the wheel radius); the
    wheels' drives have ``effort`` [N·m] and ``velocity`` [rad/s] limits.
    """

    half_track: float = 0.25

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "half_track", _positive(self.half_track, "DiffDriveBase.half_track"))
        if self.half_track <= self.wheel_width / 2:
            raise InputError(
                f"DiffDriveBase.half_track ({self.half_track:g} m) must exceed half the wheel width"
            )

    def urdf(self) -> str:
        r, b = self.wheel_radius, self.half_track
        wheels = self._wheel("wheel_right", 0.0, -b, r) + self._wheel("wheel_left", 0.0, b, r)
        return self._chassis(r) + wheels

    def _supports(self, r: float) -> str:
        rc = min(0.5 * r, 0.5 * self.bottom + 0.25 * r)  # under the chassis, touching the floor
        x = 0.5 * self.size[0] - rc
        return "".join(
            f'<collision name="caster_{side}"><origin xyz="{s * x!r} 0 {rc - r!r}" rpy="0 0 0"/>'
            f'<geometry><sphere radius="{rc!r}"/></geometry></collision>'
            for side, s in (("front", 1.0), ("rear", -1.0))
        )

    def loader_options(self) -> dict[str, Any]:
        return {"right_wheel": "wheel_right_joint", "left_wheel": "wheel_left_joint"}


@dataclass(frozen=True)
class MecanumBase(_Base):
    """A mecanum base from its numbers [kg, m]: the chassis box as :class:`DiffDriveBase`'s, four
    wheels at ``(±wheel_base/2, ±track/2)``, rollers at ``roller_angle`` in the "X" arrangement
    (front-left and rear-right at +γ, the others at −γ)."""

    wheel_base: float = 0.5
    track: float = 0.45
    roller_angle: float = math.pi / 4

    def __post_init__(self) -> None:
        super().__post_init__()
        for f in ("wheel_base", "track", "roller_angle"):
            object.__setattr__(self, f, _positive(getattr(self, f), f"MecanumBase.{f}"))

    def urdf(self) -> str:
        r, a, b = self.wheel_radius, self.wheel_base / 2, self.track / 2
        return self._chassis(r) + "".join(
            self._wheel(f"wheel_{name}", sx * a, sy * b, r) for name, (sx, sy) in _MECANUM_CORNERS.items()
        )

    def loader_options(self) -> dict[str, Any]:
        g = self.roller_angle
        return {"mecanum_wheels": {f"wheel_{n}_joint": s * g for n, s in _MECANUM_SIGNS.items()}}


_MECANUM_CORNERS = {
    "front_left": (1, 1),
    "front_right": (1, -1),
    "rear_left": (-1, 1),
    "rear_right": (-1, -1),
}
_MECANUM_SIGNS = {"front_left": 1.0, "front_right": -1.0, "rear_left": -1.0, "rear_right": 1.0}
_BASES = {"DiffDriveBase": DiffDriveBase, "MecanumBase": MecanumBase}


def base_from_dict(d: dict[str, Any]) -> DiffDriveBase | MecanumBase:
    """The base :meth:`_Base.to_dict` describes."""
    d = dict(d)
    cls = _BASES.get(d.pop("kind", ""))
    if cls is None:
        raise InputError(f"not a base record: kind must be one of {sorted(_BASES)}")
    known = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in d.items() if k in known})


# ----------------------------------------------------------------------------- the arm
def _arm_file(arm: str | os.PathLike) -> tuple[Path, str | None]:
    """The arm's URDF and its default end-effector frame (None for a file of the user's)."""
    from .robots import example_robot_data_share

    if isinstance(arm, str) and arm in ARMS:
        spec = ARMS[arm]
        return example_robot_data_share() / "example-robot-data" / "robots" / spec.urdf, spec.ee_frame
    path = Path(arm)
    if isinstance(arm, str) and path.suffix.lower() != ".urdf":
        raise InputError(f"unknown arm {arm!r}: expected one of {sorted(ARMS)} or the path of a .urdf")
    if not path.is_file():
        raise InputError(f"no arm URDF at {str(path)!r}")
    return path.absolute(), None


def _placement(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    import pinocchio as pin

    T = np.eye(4)
    T[:3, :3], T[:3, 3] = pin.rpy.rpyToMatrix(*map(float, rpy)), np.asarray(xyz, float)
    return T


def _origin_of(joint: ET.Element) -> np.ndarray:
    o = joint.find("origin")
    xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    return _placement(xyz, rpy)


def _origin_element(T: np.ndarray) -> ET.Element:
    import pinocchio as pin

    rpy = pin.rpy.matrixToRpy(T[:3, :3])
    return ET.Element(
        "origin", xyz=" ".join(repr(float(v)) for v in T[:3, 3]), rpy=" ".join(repr(float(v)) for v in rpy)
    )


def _arm_tree(path: Path, taken: set[str]) -> tuple[list[ET.Element], str, np.ndarray, dict[str, str]]:
    """The arm's elements (links, joints, materials) ready to join the base, its root link, the
    placement of that root in the arm file's root frame, and the renames."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise InputError(f"the arm URDF {str(path)!r} does not parse: {exc}") from None
    links = {lk.get("name"): lk for lk in root.findall("link")}
    joints = root.findall("joint")
    children = {j.find("child").get("link") for j in joints}
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise InputError(f"the arm URDF {str(path)!r} must be one tree, has roots {roots}")
    top, offset = roots[0], np.eye(4)
    out_of_top = [j for j in joints if j.find("parent").get("link") == top]
    if links[top].find("inertial") is None and len(out_of_top) == 1 and out_of_top[0].get("type") == "fixed":
        offset = _origin_of(out_of_top[0])  # a bare 'world' link: dropped, its joint's placement kept
        joints = [j for j in joints if j is not out_of_top[0]]
        del links[top]
        top = out_of_top[0].find("child").get("link")
    if not any(lk.find("inertial") is not None for lk in links.values()):
        raise InputError(f"the arm URDF {str(path)!r} has no <inertial>: its dynamics are unknown")
    renames = {n: f"arm_{n}" for n in (*links, *(j.get("name") for j in joints)) if n in taken}
    out: list[ET.Element] = [copy.deepcopy(m) for m in root.findall("material")]
    for lk in links.values():
        lk = copy.deepcopy(lk)
        lk.set("name", renames.get(lk.get("name"), lk.get("name")))
        for mesh in lk.iter("mesh"):
            f = mesh.get("filename", "")
            if f and "://" not in f and not os.path.isabs(f):
                mesh.set("filename", str((path.parent / f).resolve()))
        out.append(lk)
    for j in joints:
        j = copy.deepcopy(j)
        for mimic in j.findall("mimic"):
            j.remove(mimic)
        j.set("name", renames.get(j.get("name"), j.get("name")))
        for tag in ("parent", "child"):
            el = j.find(tag)
            el.set("link", renames.get(el.get("link"), el.get("link")))
        out.append(j)
    return out, renames.get(top, top), offset, renames


def _arm_joints(elements: list[ET.Element], top: str, ee: str) -> list[str]:
    """The movable joints on the path from the arm's root link to the link or joint ``ee``."""
    joints = [e for e in elements if e.tag == "joint"]
    parent_joint = {j.find("child").get("link"): j for j in joints}
    by_name = {j.get("name"): j for j in joints}
    link = by_name[ee].find("child").get("link") if ee in by_name else ee
    if link not in parent_joint and link != top:
        names = sorted(parent_joint)
        raise InputError(f"the arm has no link or joint {ee!r} for its end effector: its links are {names}")
    chain = []
    while link != top:
        j = parent_joint[link]
        if j.get("type") not in ("fixed", "floating", "planar"):
            chain.append(j.get("name"))
        link = j.find("parent").get("link")
    return chain[::-1]


def mounted_urdf(
    arm: str | os.PathLike,
    base: DiffDriveBase | MecanumBase,
    at: Sequence[float] = (0.0, 0.0, 0.0),
    rpy: Sequence[float] = (0.0, 0.0, 0.0),
    ee_frame: str | None = None,
) -> MountedURDF:
    """The composed URDF's text, its end-effector frame and the arm's joints (module docstring).

    Raises:
        InputError: An unknown arm, an arm URDF that does not parse or has no inertias, a mount
            pose inside the chassis, an end effector the arm does not have.
    """
    if not isinstance(base, (DiffDriveBase, MecanumBase)):
        raise InputError(f"unknown base {base!r}: expected mp.DiffDriveBase(...) or mp.MecanumBase(...)")
    at, rpy = _triple(at, "at (x, y, z) [m]"), _triple(rpy, "rpy (roll, pitch, yaw) [rad]")
    sx, sy, _ = base.size
    if abs(at[0]) < sx / 2 and abs(at[1]) < sy / 2 and base.bottom - 1e-9 < at[2] < base.top - 1e-9:
        raise InputError(
            f"the mount point at={at} is inside the chassis (x within ±{sx / 2:g}, y within "
            f"±{sy / 2:g}, z from {base.bottom:g} to {base.top:g} m): mount the arm on its top "
            f"(z = {base.top:g}) or outside"
        )
    path, default_ee = _arm_file(arm)
    ee = ee_frame or default_ee
    if ee is None:
        raise InputError(f"the arm {str(path)!r} is not one of mp.ARMS: give its ee_frame (a link name)")
    base_xml = f'<robot name="mounted">{base.urdf()}\n</robot>'
    robot = ET.fromstring(base_xml)
    taken = {e.get("name") for e in robot if e.get("name")}
    elements, top, offset, renames = _arm_tree(path, taken)
    ee = renames.get(ee, ee)
    arm_joints = _arm_joints(elements, top, ee)
    if not arm_joints:
        raise InputError(f"the arm {str(path)!r} has no movable joint between its root and {ee!r}")
    mount_joint = ET.SubElement(robot, "joint", name="mount_joint", type="fixed")
    ET.SubElement(mount_joint, "parent", link=_BASE_LINK)
    ET.SubElement(mount_joint, "child", link=top)
    T = _placement((at[0], at[1], at[2] - base.wheel_radius), rpy) @ offset  # base_link is at the axle
    mount_joint.append(_origin_element(T))
    robot.extend(elements)
    return MountedURDF(ET.tostring(robot, encoding="unicode"), ee, arm_joints)


def mount(
    arm: str | os.PathLike,
    base: DiffDriveBase | MecanumBase,
    at: Sequence[float] = (0.0, 0.0, 0.0),
    rpy: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    ee_frame: str | None = None,
    name: str | None = None,
    load_geometry: bool = True,
) -> MobileManipulator:
    """``arm`` mounted on ``base`` at ``at`` [m] / ``rpy`` [rad] in the base frame (module docstring).

    Args:
        arm: A name of :data:`ARMS` (``"panda"``, ``"ur5"``, …) or the path of an arm's URDF.
        base: A :class:`DiffDriveBase` or a :class:`MecanumBase`.
        at: Where the arm's root sits, in the base frame: on the floor under the middle of the
            axle, x forward, z up [m].
        rpy: The arm root's orientation in the base frame [rad].
        ee_frame: The end effector (a link of the arm; default: the arm's tool frame of
            :data:`ARMS`; required for a URDF path).
        name: A name for reports (default ``"<arm> on <base>"``).
        load_geometry: Also load the visual geometry.

    The robot is registered (:func:`~mobman_pin.model.registry.remember_robot`) under
    :func:`registry_name`: scenarios name it, and later processes on this machine know it.

    Raises:
        InputError: See :func:`mounted_urdf`.
    """
    composed = mounted_urdf(arm, base, at, rpy, ee_frame)
    arm_name = arm if isinstance(arm, str) and arm in ARMS else Path(arm).stem
    from .robots import example_robot_data_share

    try:
        with tempfile.TemporaryDirectory(prefix="mobman-mount-") as tmp:
            path = Path(tmp) / "mounted.urdf"
            path.write_text(composed.text, encoding="utf-8")
            robot = MobileManipulator.from_urdf(
                path,
                ee_frame=composed.ee_frame,
                arm_joints=composed.arm_joints,
                lock_other_joints=True,
                package_dirs=[example_robot_data_share()],
                load_geometry=load_geometry,
                name=name or f"{arm_name} on {type(base).__name__}",
                **base.loader_options(),
            )
    except ModelError as exc:
        raise ModelError(f"{arm_name} mounted on {type(base).__name__}: {exc}") from None
    options = {
        "arm": str(arm) if not (isinstance(arm, str) and arm in ARMS) else arm,
        "base": base.to_dict(),
        "at": list(map(float, at)),
        "rpy": list(map(float, rpy)),
        "ee_frame": ee_frame,
        "name": name,
    }
    robot.source = RobotSource(SourceKind.MOUNT, arm_name, json.dumps(options, sort_keys=True))
    remember_robot(registry_name(robot), robot.source, f"{robot.name} (mp.mount)")
    return robot


def registry_name(robot: MobileManipulator) -> str:
    """The name a mounted robot is remembered by (:func:`~mobman_pin.model.registry.remember_robot`):
    its ``name`` made a word, or ``<arm>_on_<base>_<hash>`` of its description."""
    import hashlib
    import re

    given = robot.source.kwargs.get("name")
    if given:
        return re.sub(r"[^A-Za-z0-9_-]+", "_", given).strip("_") or "mounted"
    base = {"DiffDriveBase": "diffdrive", "MecanumBase": "mecanum"}[robot.source.kwargs["base"]["kind"]]
    digest = hashlib.sha256(robot.source.options.encode()).hexdigest()[:8]
    return f"{re.sub(r'[^A-Za-z0-9_-]+', '_', robot.source.name)}_on_{base}_{digest}"


def mount_from_source(source: RobotSource, load_geometry: bool) -> MobileManipulator:
    """The robot a mount's :class:`RobotSource` describes (:func:`mount` again)."""
    o = source.kwargs
    return mount(
        o["arm"], base_from_dict(o["base"]), o["at"], o["rpy"], ee_frame=o.get("ee_frame"),
        name=o.get("name"), load_geometry=load_geometry,
    )  # fmt: skip


add_source_kind(SourceKind.MOUNT, mount_from_source)

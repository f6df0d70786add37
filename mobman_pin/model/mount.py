"""An arm mounted on a base: :func:`mount` composes the two into one mobile manipulator.

The base is a :class:`~mobman_pin.model.base_urdf.DiffDriveBase` or a
:class:`~mobman_pin.model.base_urdf.MecanumBase` given by its numbers
(:mod:`~mobman_pin.model.base_urdf`; the **base frame**: on the floor under the middle of the
axle, x forward, z up).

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
import hashlib
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import InputError, ModelError
from .base_urdf import DiffDriveBase, MecanumBase, base_from_dict, checked_triple, placement
from .registry import add_source_kind, registry_word, remember_robot
from .robot import MobileManipulator
from .robot_base import ROBOT_BASES, RobotBase
from .source import RobotSource, SourceKind

__all__ = [
    "ARMS",
    "ArmSpec",
    "DiffDriveBase",
    "MecanumBase",
    "MountedURDF",
    "RobotBase",
    "mount",
    "mounted_urdf",
]


class ArmSpec(NamedTuple):
    """An arm of example-robot-data: its URDF (under ``robots/``), its end-effector frame, and
    how fast its drives can change their torques where its maker says (URDFs do not) [N·m/s]."""

    urdf: str
    ee_frame: str
    torque_rate: float | None = None


#: The arms :func:`mount` knows by name (example-robot-data's 6- and 7-joint arms with inertias).
ARMS: dict[str, ArmSpec] = {
    # libfranka's rate_limiting.h: kMaxTorqueRate = 1000 N·m/s on every joint
    "panda": ArmSpec("panda_description/urdf/panda.urdf", "panda_hand_tcp", 1000.0),
    "ur3": ArmSpec("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ArmSpec("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ArmSpec("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "kinova": ArmSpec("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "z1": ArmSpec("z1_description/urdf/z1.urdf", "link06"),
    "xarm7": ArmSpec("xarm_description/urdf/xarm7.urdf", "link_eef"),
}


class MountedURDF(NamedTuple):
    """What :func:`mounted_urdf` composes: the URDF's text, the end effector, the arm's joints."""

    text: str
    ee_frame: str
    arm_joints: list[str]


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


def _origin_of(joint: ET.Element) -> np.ndarray:
    o = joint.find("origin")
    xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    return placement(xyz, rpy)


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


def _base(base: Any) -> DiffDriveBase | MecanumBase | RobotBase:
    """``base`` itself, or the known robot's base it names (``"paper"``, ``"tiago"``, ``"tiago_pro"``)."""
    if isinstance(base, str):
        return RobotBase(base)
    if not isinstance(base, (DiffDriveBase, MecanumBase, RobotBase)):
        raise InputError(
            f"unknown base {base!r}: expected one of {sorted(ROBOT_BASES)}, mp.DiffDriveBase(...) or "
            "mp.MecanumBase(...)"
        )
    return base


def _label(base: DiffDriveBase | MecanumBase | RobotBase) -> str:
    return f"{base.name}'s base" if isinstance(base, RobotBase) else type(base).__name__


def _base_from_dict(d: dict[str, Any]) -> DiffDriveBase | MecanumBase | RobotBase:
    return RobotBase(d["name"]) if d.get("kind") == "RobotBase" else base_from_dict(d)


def mounted_urdf(
    arm: str | os.PathLike,
    base: str | DiffDriveBase | MecanumBase | RobotBase,
    at: Sequence[float] = (0.0, 0.0, 0.0),
    rpy: Sequence[float] = (0.0, 0.0, 0.0),
    ee_frame: str | None = None,
) -> MountedURDF:
    """The composed URDF's text, its end-effector frame and the arm's joints (module docstring).

    Raises:
        InputError: An unknown arm, an arm URDF that does not parse or has no inertias, a mount
            pose inside the chassis, an end effector the arm does not have.
    """
    base = _base(base)
    at, rpy = checked_triple(at, "at (x, y, z) [m]"), checked_triple(rpy, "rpy (roll, pitch, yaw) [rad]")
    parent, T_mount = base.mount_placement(at, rpy)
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
    ET.SubElement(mount_joint, "parent", link=parent)
    ET.SubElement(mount_joint, "child", link=top)
    mount_joint.append(_origin_element(T_mount @ offset))
    robot.extend(elements)
    return MountedURDF(ET.tostring(robot, encoding="unicode"), ee, arm_joints)


def mount(
    arm: str | os.PathLike,
    base: str | DiffDriveBase | MecanumBase | RobotBase,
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
        base: A known robot's base by name (``"paper"``, ``"tiago"``, ``"tiago_pro"``:
            :class:`~mobman_pin.model.robot_base.RobotBase`), a :class:`DiffDriveBase` or a
            :class:`MecanumBase`.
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
    base = _base(base)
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
                name=name or f"{arm_name} on {_label(base)}",
                torque_rate_limits=_torque_rates(arm, base, len(composed.arm_joints)),
                **base.loader_options(),
            )
    except ModelError as exc:
        raise ModelError(f"{arm_name} mounted on {_label(base)}: {exc}") from None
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


def _torque_rates(arm: str | os.PathLike, base, n_arm: int) -> list[float] | None:
    """The drives' torque rate limits of a mounted arm (:attr:`ArmSpec.torque_rate`; the wheels:
    none), or ``None`` where the arm's maker gives none."""
    spec = ARMS.get(arm) if isinstance(arm, str) else None
    if spec is None or spec.torque_rate is None:
        return None
    return [math.inf] * base.n_wheels + [spec.torque_rate] * n_arm


def registry_name(robot: MobileManipulator) -> str:
    """The name a mounted robot is remembered by (:func:`~mobman_pin.model.registry.remember_robot`):
    its ``name`` made a word, or ``<arm>_on_<base>_<hash>`` of its description."""
    given = robot.source.kwargs.get("name")
    if given:
        return registry_word(given) or "mounted"
    record = robot.source.kwargs["base"]
    base = {"DiffDriveBase": "diffdrive", "MecanumBase": "mecanum"}.get(record["kind"]) or record["name"]
    digest = hashlib.sha256(robot.source.options.encode()).hexdigest()[:8]
    return f"{registry_word(robot.source.name)}_on_{base}_{digest}"


def mount_from_source(source: RobotSource, load_geometry: bool) -> MobileManipulator:
    """The robot a mount's :class:`RobotSource` describes (:func:`mount` again)."""
    o = source.kwargs
    return mount(
        o["arm"], _base_from_dict(o["base"]), o["at"], o["rpy"], ee_frame=o.get("ee_frame"),
        name=o.get("name"), load_geometry=load_geometry,
    )  # fmt: skip


add_source_kind(SourceKind.MOUNT, mount_from_source)

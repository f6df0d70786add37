"""The base of a robot the package knows, its arm taken off: :class:`RobotBase` (``"paper"``,
``"tiago"``, ``"tiago_pro"``), what :func:`~mobman_pin.model.mount.mount` puts another arm on.

The base is its robot's own URDF without the subtree of the joints that carry the arm
(:data:`ROBOT_BASES`: the paper's first arm joint; TIAGo's and TIAGo Pro's fixed torso and its
column, so that the lift, the arms and the head go with them): the maker's links, inertias,
meshes, wheels and casters, unchanged. ``at`` is in the base frame of every base (on the floor
under the middle of the driven wheels' axle — TIAGo Pro: of its four wheels —, x forward, z up),
computed from the URDF's own kinematics, and the arm hangs from ``base_link``.
"""

from __future__ import annotations

import copy
import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import InputError
from .base_urdf import placement

__all__ = ["ROBOT_BASES", "BaseSpec", "RobotBase"]


class BaseSpec(NamedTuple):
    """A known robot's base: its URDF, the joints whose subtrees are the arm (cut off), and the
    loader's options for its wheels."""

    urdf: Any  #: () -> Path
    cut: tuple[str, ...]
    wheels: Any  #: () -> the loader's wheel options
    planar_root: bool  #: whether the URDF has its own planar root joint


def _paper() -> Path:
    from .robots import paper_urdf_path

    return paper_urdf_path()


def _erd(path: str):
    def where() -> Path:
        from .robots import example_robot_data_share

        return example_robot_data_share() / "example-robot-data" / "robots" / path

    return where


def _tiago_pro_wheels() -> dict[str, Any]:
    from .robots import TIAGO_PRO_WHEELS

    return {"mecanum_wheels": dict(TIAGO_PRO_WHEELS)}


#: The bases :class:`RobotBase` knows, by robot name.
ROBOT_BASES: dict[str, BaseSpec] = {
    "paper": BaseSpec(
        _paper,
        ("arm_joint_1",),
        lambda: {"right_wheel": "right_wheel_joint", "left_wheel": "left_wheel_joint"},
        True,
    ),
    "tiago": BaseSpec(
        _erd("tiago_description/robots/tiago.urdf"),
        ("torso_fixed_joint", "torso_fixed_column_joint"),
        lambda: {"right_wheel": "wheel_right_joint", "left_wheel": "wheel_left_joint"},
        False,
    ),
    "tiago_pro": BaseSpec(
        _erd("tiago_pro_description/robots/tiago_pro.urdf"),
        ("torso_fixed_joint", "torso_fixed_column_joint"),
        _tiago_pro_wheels,
        False,
    ),
}

#: The link of every known base that the arm is mounted on.
MOUNT_LINK = "base_link"


@dataclass(frozen=True)
class RobotBase:
    """A known robot's base without its arm (module docstring).

    Args:
        name: One of :data:`ROBOT_BASES`.
    """

    name: str

    def __post_init__(self) -> None:
        if self.name not in ROBOT_BASES:
            raise InputError(
                f"unknown base {self.name!r}: expected one of {sorted(ROBOT_BASES)}, "
                "mp.DiffDriveBase(...) or mp.MecanumBase(...)"
            )

    @property
    def spec(self) -> BaseSpec:
        return ROBOT_BASES[self.name]

    def urdf(self) -> str:
        """The base's links, joints and materials, as URDF text (without the ``<robot>`` tag)."""
        return _base_text(self.name)

    def loader_options(self) -> dict[str, Any]:
        return {**self.spec.wheels(), **({} if self.spec.planar_root else {"add_planar_root": True})}

    @property
    def n_wheels(self) -> int:
        """The driven wheels."""
        return len(self.loader_options().get("mecanum_wheels") or (0, 0))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "RobotBase", "name": self.name}

    def mount_placement(self, at: tuple[float, float, float], rpy: tuple[float, float, float]):
        """``(link, T)``: the arm's root at ``at``/``rpy`` in the base frame, as a placement ``T``
        (4 × 4) in ``base_link``."""
        base_in_root, floor_in_root = _frames(self.name)
        return MOUNT_LINK, np.linalg.inv(base_in_root) @ floor_in_root @ placement(at, rpy)


@functools.cache
def _base_text(name: str) -> str:
    spec = ROBOT_BASES[name]
    path = spec.urdf()
    root = ET.parse(path).getroot()
    joints = root.findall("joint")
    below: dict[str, list[ET.Element]] = {}
    for j in joints:
        below.setdefault(j.find("parent").get("link"), []).append(j)
    gone_links, gone_joints = set(), set()
    todo = [j for j in joints if j.get("name") in spec.cut]
    if len(todo) != len(spec.cut):
        raise InputError(f"{path} has no joint {sorted(set(spec.cut) - {j.get('name') for j in todo})}")
    while todo:
        j = todo.pop()
        gone_joints.add(j.get("name"))
        child = j.find("child").get("link")
        gone_links.add(child)
        todo.extend(below.get(child, ()))
    keep = []
    for el in root:
        if el.tag == "link" and el.get("name") in gone_links:
            continue
        if el.tag == "joint" and el.get("name") in gone_joints:
            continue
        if el.tag in ("link", "joint", "material"):
            keep.append(copy.deepcopy(el))
    return "\n".join(ET.tostring(el, encoding="unicode") for el in keep)


@functools.cache
def _frames(name: str) -> tuple[np.ndarray, np.ndarray]:
    """``base_link``'s placement and the base frame's in the URDF's root frame (the floor)."""
    import pinocchio as pin

    base = RobotBase(name)
    text = f'<robot name="{name}_base">{base.urdf()}</robot>'
    model = (
        pin.buildModelFromXML(text)
        if base.spec.planar_root
        else pin.buildModelFromXML(text, pin.JointModelPlanar())
    )
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    opts = base.loader_options()
    wheels = list(opts.get("mecanum_wheels") or (opts["right_wheel"], opts["left_wheel"]))
    centre = np.mean([data.oMi[model.getJointId(w)].translation for w in wheels], axis=0)
    floor = np.eye(4)
    floor[:2, 3] = centre[:2]  # (the root frame is on the floor: z = 0)
    return data.oMf[model.getFrameId(MOUNT_LINK)].homogeneous, floor

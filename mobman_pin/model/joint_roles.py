"""Which joints of a model are what: its planar root, the driven wheels (a differential drive's
right and left, or mecanum wheels), the arm, and its end-effector frame — resolved by name and
checked, each failure one line naming the joint and what was expected."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import pinocchio as pin

from ..errors import ModelError

__all__ = ["JointRoles", "resolve_joints"]


class JointRoles(NamedTuple):
    """The joints of a mobile manipulator's model, by role.

    Attributes:
        planar: The planar root joint's id.
        wheel_names: The driven wheels' joint names, in the order of their angles in ``q``.
        wheels: Their ids.
        arm_names: The arm's joint names, in order.
        arm: Their ids.
    """

    planar: int
    wheel_names: tuple[str, ...]
    wheels: tuple[int, ...]
    arm_names: tuple[str, ...]
    arm: tuple[int, ...]


def _joint_id(m: pin.Model, name: str, role: str) -> int:
    if not isinstance(name, str) or not m.existJointName(name):
        raise ModelError(f"no {role} joint named {name!r}; joints of the model: {list(m.names)[1:]}")
    return m.getJointId(name)


def resolve_joints(
    m: pin.Model,
    right_wheel: str | None,
    left_wheel: str | None,
    mecanum_wheels: dict[str, float] | None,
    arm_joints: Sequence[str] | None,
    ee_frame: str,
) -> JointRoles:
    """The joints of ``m`` by role (:class:`~mobman_pin.model.robot.MobileManipulator`'s arguments).

    Raises:
        ModelError: If the root is not one planar joint, a named joint or frame does not exist,
            the wheels are given both ways or repeated, a joint is neither wheel nor arm, or an arm
            joint has more than one degree of freedom.
    """
    roots = [j for j in range(1, m.njoints) if m.parents[j] == 0]
    if len(roots) != 1 or m.joints[roots[0]].shortname() != "JointModelPlanar":
        found = ", ".join(f"{m.names[j]!r} ({m.joints[j].shortname()})" for j in roots) or "none"
        raise ModelError(
            "the model must have exactly one root joint, of type JointModelPlanar "
            f"(a URDF 'planar' joint, or root_joint=pin.JointModelPlanar()); found: {found}"
        )
    planar = roots[0]

    names = list(m.names)[1:]
    differential = mecanum_wheels is None  # then both wheels are named, else neither
    if (right_wheel is not None, left_wheel is not None) != (differential, differential):
        raise ModelError(
            "give either right_wheel and left_wheel (a differential drive) or mecanum_wheels "
            f"(a holonomic base), got right_wheel={right_wheel!r}, left_wheel={left_wheel!r}, "
            f"mecanum_wheels={mecanum_wheels!r}"
        )
    if mecanum_wheels is None:
        wheel_names: tuple[str, ...] = (right_wheel, left_wheel)
        roles = ("right wheel", "left wheel")
    else:
        wheel_names = tuple(dict(mecanum_wheels))
        roles = ("mecanum wheel",) * len(wheel_names)
    wheel_ids = [_joint_id(m, n, role) for n, role in zip(wheel_names, roles, strict=True)]
    if len(set(wheel_ids)) != len(wheel_ids):
        raise ModelError(f"the wheel joints must differ, got {list(wheel_names)}")
    others = [n for n in names if m.getJointId(n) not in (planar, *wheel_ids)]
    if arm_joints is None:
        arm_joints = others
    else:
        arm_joints = list(arm_joints)
        for n in arm_joints:
            _joint_id(m, n, "arm")
        extra = [n for n in others if n not in arm_joints]
        if extra:
            raise ModelError(
                f"joints {extra} are neither wheels nor in arm_joints; lock them "
                "(MobileManipulator.from_urdf(..., locked_joints=...)) or list them in arm_joints"
            )
        if len(set(arm_joints)) != len(arm_joints):
            raise ModelError(f"arm_joints has repeated names: {arm_joints}")
    arm_ids = [m.getJointId(n) for n in arm_joints]
    for n, j in zip(arm_joints, arm_ids, strict=True):
        if m.joints[j].nv != 1:
            raise ModelError(
                f"arm joint {n!r} must have one degree of freedom, it is a "
                f"{m.joints[j].shortname()} with {m.joints[j].nv}"
            )
    if not m.existFrame(ee_frame):
        frames = [f.name for f in m.frames if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)]
        raise ModelError(f"no frame named {ee_frame!r}; body frames of the model: {frames}")

    return JointRoles(planar, tuple(wheel_names), tuple(wheel_ids), tuple(arm_joints), tuple(arm_ids))

"""URDF handling: parse a robot description into a Pinocchio model with a planar root, locking
the joints that are not wheels or arm joints."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ModelError

__all__ = ["load_urdf_model"]


def _planar_joints(model: pin.Model) -> list[str]:
    return [
        model.names[j] for j in range(1, model.njoints) if model.joints[j].shortname() == "JointModelPlanar"
    ]


def load_urdf_model(
    urdf_path: str | os.PathLike,
    *,
    keep: Iterable[str] = (),
    locked_joints: dict[str, float] | Sequence[str] = (),
    lock_other_joints: bool = False,
    arm_joints_given: bool = True,
    package_dirs: Sequence[str | os.PathLike] | None = None,
    add_planar_root: bool = False,
    load_geometry: bool = True,
) -> tuple[pin.Model, pin.GeometryModel | None, pin.GeometryModel | None]:
    """``(model, visual, collision)`` of a URDF, reduced to the joints a mobile manipulator keeps.

    Args:
        urdf_path: Path of the URDF.
        keep: Joints that must not be locked (the wheels and the arm joints).
        locked_joints: Joints to remove, as names (locked at neutral) or name → value [rad or m].
        lock_other_joints: Also lock, at neutral, every moving joint that is not the root or in ``keep``.
        arm_joints_given: Whether ``keep`` lists the arm joints (``lock_other_joints`` needs them).
        package_dirs: Folders that ``package://`` mesh paths resolve against.
        add_planar_root: Add a ``JointModelPlanar`` root (for a URDF without a ``planar`` joint).
        load_geometry: Also load the visual geometry (the collision geometry, the ground contacts,
            is always loaded).

    Raises:
        ModelError: If the file does not exist or cannot be parsed, a locked joint does not exist
            or is a kept one, or ``add_planar_root`` is given for a URDF that has a planar root.
    """
    path = Path(urdf_path)
    if not path.is_file():
        raise ModelError(f"URDF file not found: {str(path)!r}")
    dirs = [str(p) for p in (package_dirs or [])]
    root = [pin.JointModelPlanar()] if add_planar_root else []
    try:
        if load_geometry:
            model, collision, visual = pin.buildModelsFromUrdf(str(path), dirs, *root)
        else:  # the collision shapes only (the ground contacts): milliseconds, no visual meshes
            model = pin.buildModelFromUrdf(str(path), *root)
            collision = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=dirs)
            visual = None
    except (RuntimeError, ValueError, OSError) as exc:
        raise ModelError(f"cannot parse URDF {str(path)!r}: {exc}") from exc
    if add_planar_root:
        own = [n for n in _planar_joints(model) if n != model.names[1]]
        if own:
            raise ModelError(
                f"URDF {str(path)!r} already has a planar root joint ({own[0]!r}): "
                "load it without add_planar_root=True"
            )

    locked = dict(locked_joints) if isinstance(locked_joints, dict) else {n: None for n in locked_joints}
    kept = set(keep)
    clash = sorted(kept & set(locked))
    if clash:
        raise ModelError(f"cannot lock {clash}: they are wheel or arm joints of the robot")
    if lock_other_joints:
        if not arm_joints_given:
            raise ModelError("lock_other_joints=True needs the arm_joints to keep")
        roots = {model.names[j] for j in range(1, model.njoints) if model.parents[j] == 0}
        for jname in list(model.names)[1:]:
            if jname not in kept and jname not in roots and model.joints[model.getJointId(jname)].nv > 0:
                locked.setdefault(jname, None)
    if not locked:
        return model, visual, collision
    q_ref = pin.neutral(model)
    ids = []
    for jname, value in locked.items():
        if not model.existJointName(jname):
            raise ModelError(f"cannot lock joint {jname!r}: no such joint; joints: {list(model.names)[1:]}")
        jid = model.getJointId(jname)
        ids.append(jid)
        if value is not None:
            jm = model.joints[jid]
            if jm.nq == 1:
                q_ref[jm.idx_q] = float(value)
            elif jm.nq == 2:
                q_ref[jm.idx_q : jm.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                raise ModelError(f"cannot lock joint {jname!r} at a value: it has {jm.nq} coordinates")
    if load_geometry:
        model, (visual, collision) = pin.buildReducedModel(model, [visual, collision], ids, q_ref)
    else:
        model, (collision,) = pin.buildReducedModel(model, [collision], ids, q_ref)
    return model, visual, collision

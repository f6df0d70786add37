"""URDF handling: parse a robot description into a Pinocchio model with a planar root, locking
the joints that are not wheels or arm joints."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ModelError

__all__ = ["check_inertias", "load_urdf_model"]

#: Inertias may break positive semi-definiteness or the triangle inequality by this much of the
#: robot's largest principal moment (rounding in real URDFs: TIAGo's antenna links are 1e-7 off).
INERTIA_TOLERANCE = 1e-6


def _inertia_of(link: ET.Element) -> tuple[float, np.ndarray] | None:
    inertial = link.find("inertial")
    if inertial is None:
        return None
    mass = inertial.find("mass")
    inertia = inertial.find("inertia")
    m = float(mass.get("value", "nan")) if mass is not None else 0.0
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ixx, ixy, ixz, iyy, iyz, izz = (float(inertia.get(k, "0")) if inertia is not None else 0.0 for k in names)
    return m, np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def check_inertias(urdf_path: str | os.PathLike) -> None:
    """ModelError naming the first link whose mass or inertia cannot be physical.

    Each ``<inertial>`` must have a finite mass > 0 — or 0 with a zero inertia (a massless frame) —
    and a rotational inertia about its centre of mass that is positive semi-definite (0 for a point
    mass) and whose principal moments satisfy the triangle inequality ``I₁ + I₂ ≥ I₃``, both to
    :data:`INERTIA_TOLERANCE` of the robot's largest principal moment.
    """
    path = Path(urdf_path)
    try:
        root = ET.parse(path).getroot()
        links = [(link.get("name", "?"), _inertia_of(link)) for link in root.iter("link")]
    except (ET.ParseError, ValueError, TypeError) as exc:
        raise ModelError(f"cannot parse URDF {str(path)!r}: {exc}") from None
    found = [(name, mi) for name, mi in links if mi is not None]
    for name, (m, inertia) in found:
        if not (np.isfinite(m) and np.all(np.isfinite(inertia))):
            raise ModelError(f"URDF {str(path)!r}: link {name!r} has a non-finite mass or inertia")
        if m < 0 or (m == 0 and np.any(inertia != 0)):
            raise ModelError(
                f"URDF {str(path)!r}: link {name!r} has mass {m:g} kg; a link's mass must be > 0 "
                "(or 0 with a zero inertia, a massless frame)"
            )
    moments = {name: np.linalg.eigvalsh(inertia) for name, (_, inertia) in found}
    scale = max((float(abs(ev).max()) for ev in moments.values()), default=0.0)
    tol = INERTIA_TOLERANCE * scale
    for name, ev in moments.items():
        if ev[0] < -tol:
            raise ModelError(
                f"URDF {str(path)!r}: link {name!r} has an inertia with a negative principal moment "
                f"({ev[0]:.3g} kg·m²); an inertia must be positive semi-definite"
            )
        if ev[0] + ev[1] < ev[2] - tol:
            raise ModelError(
                f"URDF {str(path)!r}: link {name!r} has principal moments {ev[0]:.3g}, {ev[1]:.3g}, "
                f"{ev[2]:.3g} kg·m² that break the triangle inequality I₁ + I₂ ≥ I₃ (no body has them)"
            )


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Standard error of C/C++ code (urdfdom's parser messages) captured instead of printed."""
    said: list[str] = []
    try:
        sys.stderr.flush()
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real file behind sys.stderr
        yield said
        return
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield said
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            said.extend(tmp.read().decode(errors="replace").splitlines())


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

    The links' inertias are checked first (:func:`check_inertias`); urdfdom's own messages on a
    malformed file are not printed but joined to the error.

    Raises:
        ModelError: If the file does not exist or cannot be parsed, a link's inertia cannot be
            physical, a locked joint does not exist
            or is a kept one, or ``add_planar_root`` is given for a URDF that has a planar root.
    """
    path = Path(urdf_path)
    if not path.is_file():
        raise ModelError(f"URDF file not found: {str(path)!r}")
    check_inertias(path)
    dirs = [str(p) for p in (package_dirs or [])]
    root = [pin.JointModelPlanar()] if add_planar_root else []
    try:
        with _captured_stderr() as said:
            if load_geometry:
                model, collision, visual = pin.buildModelsFromUrdf(str(path), dirs, *root)
            else:  # the collision shapes only (the ground contacts): milliseconds, no visual meshes
                model = pin.buildModelFromUrdf(str(path), *root)
                collision = pin.buildGeomFromUrdf(
                    model, str(path), pin.GeometryType.COLLISION, package_dirs=dirs
                )
                visual = None
    except (RuntimeError, ValueError, OSError) as exc:
        detail = f" ({said[0].strip()})" if said else ""
        raise ModelError(f"cannot parse URDF {str(path)!r}: {exc}{detail}") from exc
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

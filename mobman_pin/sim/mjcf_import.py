"""Someone else's MJCF of the robot as the plant: :func:`imported_spec` maps it to the package's
robot for :meth:`MujocoPlant.from_mjcf <mobman_pin.sim.mujoco_plant.MujocoPlant.from_mjcf>`.

The model may have anything a real robot's has — a free-floating base, passive casters, a
suspension, extra joints held by their own actuators, inertias of its own. What the plant needs
of it, found or added here, in a copy of the document (the file is not touched):

- **the base**: the one body with a free joint (``<freejoint/>`` or ``type="free"``); the joint
  is named as its body if it is not;
- **the robot's joints** (wheels, then arm, in the robot's order), matched by name, or through
  ``joints`` (the robot's name → the MJCF's) where names differ; a joint that cannot be matched
  is an error naming it and listing the MJCF's hinges;
- **the motors**: a ``<motor>`` acting on each joint with gear 1 is used as it is; a joint
  without one gets one (``mobman_motor_<joint>``, no control range: the controller's limits
  hold). A joint driven by another kind of actuator (a position servo) is refused: the plant
  drives it by torque;
- **the floor**: the plane geom of the world body (named ``floor`` if it has no name), or one
  added;
- **the tyres**: the geoms of each wheel's body (their contact forces and slip are reported);
- relative asset folders (``meshdir``, ``texturedir``, ``assetdir``) made absolute.

The rest of the model (other joints, actuators, options, timestep) is kept as it is.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

from ..errors import InputError
from ..model.robot import MobileManipulator
from .mjcf import MjcfModel

__all__ = ["imported_spec"]

_ACTUATOR_TAGS = ("motor", "position", "velocity", "general", "intvelocity", "damper", "cylinder", "muscle")


def _document(mjcf: str | os.PathLike) -> tuple[ET.Element, Path | None]:
    text, folder = str(mjcf), None
    if not text.lstrip().startswith("<"):
        path = Path(mjcf)
        if not path.is_file():
            raise InputError(f"no MJCF file at {str(path)!r}")
        text, folder = path.read_text(encoding="utf-8"), path.absolute().parent
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(f"the MJCF does not parse: {exc}") from None
    if root.tag != "mujoco":
        raise InputError(f"not an MJCF document: its root element is <{root.tag}>, expected <mujoco>")
    return root, folder


def _absolute_assets(root: ET.Element, folder: Path | None) -> None:
    if folder is None:
        return
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    for attr in ("meshdir", "texturedir", "assetdir"):
        compiler.set(attr, str((folder / compiler.get(attr, "")).resolve()))


def _free_body(root: ET.Element, parents: dict[ET.Element, ET.Element]) -> tuple[ET.Element, ET.Element]:
    frees = [e for e in root.iter() if e.tag == "freejoint" or (e.tag == "joint" and e.get("type") == "free")]
    if len(frees) != 1:
        raise InputError(f"the MJCF must have one free-floating base (a free joint), has {len(frees)}")
    return parents[frees[0]], frees[0]


def imported_spec(
    mjcf: str | os.PathLike, robot: MobileManipulator, joints: Mapping[str, str] | None = None
) -> MjcfModel:
    """The plant's view of someone else's MJCF of ``robot`` (module docstring): a path or the text.

    Raises:
        InputError: No such file, not MJCF, not one free base, a joint that cannot be matched
            (named, with the MJCF's hinges), or one driven by an actuator other than a motor.
    """
    root, folder = _document(mjcf)
    _absolute_assets(root, folder)
    parents = {c: p for p in root.iter() for c in p}
    body, free = _free_body(root, parents)
    if not body.get("name"):
        raise InputError("the MJCF's free-floating body needs a name")
    named = {e.get("name"): e for e in root.iter("joint") if e.get("name")}
    if free.get("name") != body.get("name"):
        if body.get("name") in named and named[body.get("name")] is not free:
            raise InputError(f"the MJCF has a joint named as its base body {body.get('name')!r}: rename one")
        free.set("name", body.get("name"))
    joints = dict(joints or {})
    unknown = sorted(set(joints) - set(robot.actuator_names))
    if unknown:
        raise InputError(
            f"joints= maps {unknown}, which are not the robot's joints {list(robot.actuator_names)}"
        )
    wanted = [joints.get(n, n) for n in robot.actuator_names]
    hinges = sorted(n for n, e in named.items() if e.get("type", "hinge") == "hinge")
    pairs = zip(robot.actuator_names, wanted, strict=True)
    missing = [(ours, theirs) for ours, theirs in pairs if theirs not in named]
    if missing:
        said = ", ".join(f"{o!r}" + (f" (as {t!r})" if o != t else "") for o, t in missing)
        raise InputError(
            f"the MJCF has no joint for {said}; its hinges are {hinges}: map them with "
            "joints={robot name: MJCF name}"
        )
    actuators = root.find("actuator")
    if actuators is None:
        actuators = ET.SubElement(root, "actuator")
    motors = []
    for name in wanted:
        acting = [a for a in actuators if a.tag in _ACTUATOR_TAGS and a.get("joint") == name]
        found = [a for a in acting if a.tag == "motor" and float(a.get("gear", "1").split()[0]) == 1.0]
        other = [a for a in acting if a not in found]
        if other:
            a = other[0]
            raise InputError(
                f"the MJCF's joint {name!r} is driven by a <{a.tag}> actuator "
                f"{a.get('name', '(unnamed)')!r}: the plant drives it by torque; remove that actuator"
            )
        if found:
            motor = found[0]
            if not motor.get("name"):
                motor.set("name", f"mobman_motor_{name}")
        else:
            motor = ET.SubElement(actuators, "motor", name=f"mobman_motor_{name}", joint=name, gear="1")
        motors.append(motor.get("name"))
    world = root.find("worldbody")
    planes = [g for g in world.findall("geom") if g.get("type") == "plane"] if world is not None else []
    if planes:
        floor = planes[0].get("name") or "floor"
        planes[0].set("name", floor)
    else:
        floor = "floor"
        ET.SubElement(world, "geom", name=floor, type="plane", size="0 0 1")
    tyres, tyre_wheel = [], []
    for k, name in enumerate(wanted[: robot.n_wheels]):
        wheel_body = parents[named[name]]
        for j, g in enumerate(wheel_body.findall("geom")):
            if not g.get("name"):
                g.set("name", f"mobman_tyre_{name}_{j}")
            tyres.append(g.get("name"))
            tyre_wheel.append(k)
    return MjcfModel(
        ET.tostring(root, encoding="unicode"), body.get("name"), tuple(wanted), tuple(tyres), (),
        tyre_wheel=tuple(tyre_wheel), actuators=tuple(motors), floor=floor,
    )  # fmt: skip

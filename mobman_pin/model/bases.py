"""The base kinds, and what each brings to the model layer.

A base kind is a geometry type — :class:`~mobman_pin.model.constraints.DiffDriveGeometry` (two
driven wheels), :class:`~mobman_pin.model.mecanum.MecanumGeometry` (mecanum or omni wheels). Its
methods own what differs between kinds in the model: the constraint matrix and the wheel-rate map,
``ż``'s base entries, the rolling constraints' residual, the coordinates' layout. The floor's model
of each kind is here (:func:`ground_model`), and the control layer's parts of each kind — its
platform controller and its traction rows — are in :mod:`mobman_pin.control.bases`. Nothing else
asks which kind a base is: a new kind is a geometry class and one entry in each of the two tables
(:func:`register_ground_model`, :func:`mobman_pin.control.bases.register_base_control`).
"""

from __future__ import annotations

from ..errors import ModelError
from .constraints import DiffDriveGeometry
from .ground import FloorWrench, GroundModel
from .mecanum import MecanumGeometry
from .mecanum_ground import MecanumGroundModel
from .robot import MobileManipulator

__all__ = ["ground_model", "kind_entry", "register_ground_model"]

#: Each base kind's floor model: ``(robot) → FloorWrench``.
_GROUND_MODELS: dict[type, type[FloorWrench]] = {
    DiffDriveGeometry: GroundModel,
    MecanumGeometry: MecanumGroundModel,
}


def register_ground_model(geometry: type, model: type[FloorWrench]) -> None:
    """Give a new base kind (its geometry type) its floor model (a ``FloorWrench`` subclass taking
    the robot)."""
    _GROUND_MODELS[geometry] = model


def kind_entry(table: dict[type, object], robot: MobileManipulator, what: str):
    """``table``'s entry for ``robot``'s base kind (its geometry type, or a base class of it).

    Raises:
        ModelError: If there is none (``what`` names what the table holds).
    """
    for kind in type(robot.geometry).__mro__:
        if kind in table:
            return table[kind]
    raise ModelError(
        f"no {what} is registered for a base of kind {type(robot.geometry).__name__} "
        f"(robot {robot.name!r}); known kinds: {sorted(k.__name__ for k in table)}"
    )


def ground_model(robot: MobileManipulator) -> FloorWrench:
    """The floor model of ``robot``'s base kind: its ideal ground forces, the traction rows' input.

    Raises:
        ModelError: If the robot's base kind has none registered.
    """
    return kind_entry(_GROUND_MODELS, robot, "floor model")(robot)

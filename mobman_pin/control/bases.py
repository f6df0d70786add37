"""What each base kind brings to the control layer: its platform controller and its traction rows.

The kinds and their model-layer parts are described in :mod:`mobman_pin.model.bases`; this table
is the only place in the control layer that tells them apart. A new kind registers its parts with
:func:`register_base_control`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..model.bases import ground_model, kind_entry
from ..model.constraints import DiffDriveGeometry
from ..model.mecanum import MecanumGeometry
from .backstepping import BacksteppingController, BacksteppingGains
from .holonomic import HolonomicController, HolonomicGains
from .traction import MecanumTractionConstraint, TractionConstraint

__all__ = [
    "BaseControl",
    "base_control",
    "platform_controller",
    "register_base_control",
    "traction_constraint",
]


@dataclass(frozen=True)
class BaseControl:
    """A base kind's control parts.

    Attributes:
        platform_controller: ``(robot, platform, holonomic) →`` its default platform controller,
            given the scenario's two gain sets (each kind takes its own).
        traction: ``(ground, mu, min_load) →`` its traction rows (a limit of the constraint stack),
            on the floor model :func:`~mobman_pin.model.bases.ground_model` gives.
    """

    platform_controller: Callable
    traction: Callable


_BASE_CONTROL: dict[type, BaseControl] = {
    DiffDriveGeometry: BaseControl(
        lambda robot, platform, holonomic: BacksteppingController(robot.geometry, platform),
        TractionConstraint,
    ),
    MecanumGeometry: BaseControl(
        lambda robot, platform, holonomic: HolonomicController(holonomic),
        MecanumTractionConstraint,
    ),
}


def register_base_control(geometry: type, parts: BaseControl) -> None:
    """Give a new base kind (its geometry type) its control parts."""
    _BASE_CONTROL[geometry] = parts


def base_control(robot) -> BaseControl:
    """The control parts of ``robot``'s base kind.

    Raises:
        ModelError: If its kind has none registered.
    """
    return kind_entry(_BASE_CONTROL, robot, "control parts")


def platform_controller(
    robot, platform: BacksteppingGains | None = None, holonomic: HolonomicGains | None = None
):
    """The default platform controller of ``robot``'s base: backstepping on a differential drive
    (``platform``'s gains), the holonomic tracker on a mecanum base (``holonomic``'s)."""
    return base_control(robot).platform_controller(robot, platform, holonomic)


def traction_constraint(robot, mu: float, min_load_share: float):
    """The floor's limits of ``robot`` with friction ``mu`` and the lift-off margin ``N_min`` =
    ``min_load_share`` × the robot's weight / its number of supports (wheels and casters)."""
    ground = ground_model(robot)
    n_supports = ground.n_wheels + len(ground.supports)
    return base_control(robot).traction(ground, mu, min_load_share * ground.mass * 9.81 / n_supports)

"""A base from its numbers, written as URDF: :class:`DiffDriveBase` and :class:`MecanumBase`
(what :func:`~mobman_pin.model.mount.mount` puts an arm on).

The URDF: a planar root joint on the floor under the middle of the axle (the **base frame**: x
forward, z up), ``base_link`` at the axle's height carrying the chassis, a box of the given size
and mass (its inertia the box's unless given; its collision the same box), solid-disc wheels on
driven continuous joints, and for a differential drive two massless, frictionless caster spheres
touching the floor, front and back (the chassis' passive supports,
:func:`~mobman_pin.model.ground.support_points`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = [
    "BASE_LINK",
    "DiffDriveBase",
    "MecanumBase",
    "base_from_dict",
    "checked_positive",
    "checked_triple",
    "placement",
]

#: The link that carries the chassis, at the axle's height (the arm is mounted on it).
BASE_LINK = "base_link"


def placement(xyz, rpy) -> np.ndarray:
    """The 4 × 4 placement of a translation ``xyz`` [m] and roll-pitch-yaw ``rpy`` [rad]."""
    import pinocchio as pin

    T = np.eye(4)
    T[:3, :3], T[:3, 3] = pin.rpy.rpyToMatrix(*map(float, rpy)), np.asarray(xyz, float)
    return T


def checked_positive(value: Any, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise InputError(f"{what} must be a positive number, got {value!r}")
    return x


def checked_triple(value: Any, what: str, positive: bool = False) -> tuple[float, float, float]:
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
            object.__setattr__(self, f, checked_positive(getattr(self, f), f"{type(self).__name__}.{f}"))
        object.__setattr__(self, "size", checked_triple(self.size, f"{type(self).__name__}.size", True))
        if self.inertia is not None:
            inertia = checked_triple(self.inertia, f"{type(self).__name__}.inertia (ixx, iyy, izz)", True)
            object.__setattr__(self, "inertia", inertia)
        if self.clearance is not None:
            object.__setattr__(
                self, "clearance", checked_positive(self.clearance, f"{type(self).__name__}.clearance")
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

    def mount_placement(self, at: tuple[float, float, float], rpy: tuple[float, float, float]):
        """``(link, T)``: the arm's root at ``at``/``rpy`` in the base frame, as a placement ``T``
        (4 × 4) in :data:`BASE_LINK` (at the axle's height); InputError inside the chassis."""
        sx, sy, _ = self.size
        if abs(at[0]) < sx / 2 and abs(at[1]) < sy / 2 and self.bottom - 1e-9 < at[2] < self.top - 1e-9:
            raise InputError(
                f"the mount point at={at} is inside the chassis (x within ±{sx / 2:g}, y within "
                f"±{sy / 2:g}, z from {self.bottom:g} to {self.top:g} m): mount the arm on its top "
                f"(z = {self.top:g}) or outside"
            )
        return BASE_LINK, placement((at[0], at[1], at[2] - self.wheel_radius), rpy)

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
    <parent link="base_footprint"/><child link="{BASE_LINK}"/>
    <origin xyz="0 0 {r!r}" rpy="0 0 0"/>
  </joint>
  <link name="{BASE_LINK}">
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
    <parent link="{BASE_LINK}"/><child link="{name}_link"/>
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
        object.__setattr__(self, "half_track", checked_positive(self.half_track, "DiffDriveBase.half_track"))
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

    @property
    def n_wheels(self) -> int:
        """The driven wheels."""
        return 2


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
            object.__setattr__(self, f, checked_positive(getattr(self, f), f"MecanumBase.{f}"))

    def urdf(self) -> str:
        r, a, b = self.wheel_radius, self.wheel_base / 2, self.track / 2
        return self._chassis(r) + "".join(
            self._wheel(f"wheel_{name}", sx * a, sy * b, r) for name, (sx, sy) in _MECANUM_CORNERS.items()
        )

    @property
    def n_wheels(self) -> int:
        """The driven wheels."""
        return len(_MECANUM_SIGNS)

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

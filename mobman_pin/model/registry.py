"""The robot registry: one place that maps a robot's name to its loader and its default arm pose.

Scenarios name their robot (``"paper"``, ``"tiago"``, ``"planar_chain"``) so that they stay small
and picklable; every layer above turns the name into a robot here and nowhere else. A user adds
a robot with :func:`register_robot`::

    register_robot("my_robot", lambda **kw: MobileManipulator.from_urdf(...), default_arm=(0.0, 0.5))
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import ConfigError, InputError
from ..files import atomic_write, cache_root
from ..validation import non_negative
from .robot import MobileManipulator
from .robots import load_paper_robot, load_tiago, load_tiago_pro, planar_chain_robot
from .source import RobotSource, SourceKind

__all__ = [
    "RobotEntry",
    "add_source_kind",
    "default_arm",
    "load_robot",
    "register_robot",
    "registry_word",
    "remember_robot",
    "robot_entry",
    "robot_from_source",
    "robot_names",
]

#: The paper's initial arm angles (θ_1, θ_2) [rad] (Sec. 4).
PAPER_INITIAL_ARM = (math.pi / 4, -math.pi / 2)
#: TIAGo's default arm configuration [rad]: the hand 0.55 m ahead of the base, 0.15 m to its
#: right, at table height (0.72 m), the torso down (tests/test_tiago.py checks it), every arm link
#: clear of PAL's self-collision padding (the default before, (0.2, −1.3, −0.2, 1.9, −1.57, 1.2,
#: 0), had the fourth link 5.7 mm from the torso, inside PAL's 25 mm: a ``qp`` run from it is
#: refused at the start).
TIAGO_INITIAL_ARM = (0.595, -0.766, -2.145, 1.919, -1.124, 0.948, 0.0)
#: TIAGo Pro's default right-arm configuration [rad]: the hand 0.6 m ahead of the base, 0.3 m to
#: its right, at table height (0.75 m), the tool pointing forward (tests/test_mecanum.py checks it).
TIAGO_PRO_TABLE_ARM = (-1.866, -1.275, 0.377, -2.215, -0.273, 0.717, -1.245)


class RobotEntry(NamedTuple):
    """One robot of the registry.

    Attributes:
        name: Registry name.
        loader: ``loader(load_geometry=..., **options) -> MobileManipulator``.
        default_arm: Arm angles at t = 0 [rad] when a scenario gives none: a tuple, or a function of
            the loaded robot (for robots whose arm length is an option).
        description: One line for ``mobman-pin info`` and error messages.
    """

    name: str
    loader: Callable[..., MobileManipulator]
    default_arm: tuple[float, ...] | Callable[[MobileManipulator], tuple[float, ...]]
    description: str = ""


_REGISTRY: dict[str, RobotEntry] = {}
#: How a robot of a description kind other than the registry's and a URDF's is built (a module
#: that defines the kind adds itself: :mod:`~mobman_pin.model.mount`).
_BUILDERS: dict[SourceKind, Callable[[RobotSource, bool], MobileManipulator]] = {}
#: The robots registered from a description (:func:`remember_robot`), by name.
_REMEMBERED: dict[str, RobotSource] = {}
#: What a remembered robot's name is made of (it names a file in the cache).
_NAME = re.compile(r"[A-Za-z0-9_-]+")


def registry_word(text: str) -> str:
    """``text`` made a name :func:`remember_robot` takes: each run of other characters one ``_``."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_")


def register_robot(
    name: str,
    loader: Callable[..., MobileManipulator],
    *,
    default_arm: tuple[float, ...] | Callable[[MobileManipulator], tuple[float, ...]],
    description: str = "",
    replace: bool = False,
) -> RobotEntry:
    """Add a robot to the registry; scenarios can then name it, and results record the name.

    Args:
        name: The name scenarios use.
        loader: Called as ``loader(load_geometry=bool, **options)``; returns the robot.
        default_arm: Arm angles at t = 0 [rad], or a function of the robot giving them.
        description: One line for reports.
        replace: Replace a robot of the same name (otherwise that is an error).

    Raises:
        ConfigError: If the name is not a non-empty string, or is taken and ``replace`` is false.
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a robot's registry name must be a non-empty string, got {name!r}")
    if name in _REGISTRY and not replace:
        raise ConfigError(f"a robot named {name!r} is registered already; pass replace=True to replace it")
    entry = RobotEntry(name, loader, default_arm, description)
    _REGISTRY[name] = entry
    _cached.cache_clear()
    return entry


def add_source_kind(kind: SourceKind, build: Callable[[RobotSource, bool], MobileManipulator]) -> None:
    """Let :func:`robot_from_source` build the robots of ``kind`` with ``build(source, load_geometry)``."""
    _BUILDERS[kind] = build


def _remembered(name: str) -> Path:
    return cache_root() / "robots" / f"{name}.json"


def _built_from(source: RobotSource) -> Callable[..., MobileManipulator]:
    def loader(load_geometry: bool = False, **options: Any) -> MobileManipulator:
        return robot_from_source(source, load_geometry=load_geometry)

    return loader


def _mid_range(robot: MobileManipulator) -> tuple[float, ...]:
    """Each arm joint at 0, or the middle of its range where 0 is outside it."""
    lo, hi = robot.arm_ranges()
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    return tuple(float(v) for v in np.where((lo <= 0) & (0 <= hi), 0.0, mid))


def remember_robot(name: str, source: RobotSource, description: str = "") -> RobotEntry:
    """Register a robot built from a description (a :class:`RobotSource` of data, no code: an arm
    on a base, a URDF) under ``name``, and keep it in the cache (``<cache>/robots/<name>.json``):
    every later process on this machine knows the name too. The same name again replaces it.

    Raises:
        ConfigError: If the name is not made of letters, digits, ``_`` and ``-``.
    """
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ConfigError(f"a remembered robot's name must be letters, digits, '_' or '-', got {name!r}")
    if name in _REMEMBERED and _REMEMBERED[name] == source and name in _REGISTRY:
        return _REGISTRY[name]  # as it is (registering again would empty the loaded robots' cache)
    entry = register_robot(
        name, _built_from(source), default_arm=_mid_range, description=description, replace=True
    )
    _REMEMBERED[name] = source
    path = _remembered(name)
    text = json.dumps({"source": source.to_json(), "description": description}, sort_keys=True)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return entry


def robot_names() -> tuple[str, ...]:
    """Names of the registered robots."""
    return tuple(_REGISTRY)


def robot_entry(name: str) -> RobotEntry:
    """The registry entry of ``name`` (registered in this process, or remembered on this machine by
    :func:`remember_robot`); :class:`ConfigError` listing the registered names otherwise."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        pass
    if isinstance(name, str) and _NAME.fullmatch(name) and _remembered(name).is_file():
        try:
            record = json.loads(_remembered(name).read_text(encoding="utf-8"))
            source = RobotSource.from_json(record["source"])
        except (OSError, ValueError, KeyError, TypeError, InputError) as exc:
            raise ConfigError(
                f"the remembered robot {name!r} ({_remembered(name)}) does not read: {exc}"
            ) from None
        _REMEMBERED[name] = source
        return register_robot(
            name, _built_from(source), default_arm=_mid_range, description=record.get("description", "")
        )
    raise ConfigError(f"unknown robot {name!r}; valid choices: {', '.join(map(repr, _REGISTRY))}")


def _load(
    name: str, payload: float, armature: float, load_geometry: bool, options: dict[str, Any]
) -> MobileManipulator:
    """The robot of a registry entry, recording its registry name, options, payload and wheel
    armature."""
    robot = robot_entry(name).loader(load_geometry=load_geometry, **options)
    if not isinstance(robot, MobileManipulator):
        raise ConfigError(
            f"the loader of robot {name!r} returned {type(robot).__name__}, not a MobileManipulator"
        )
    kept = robot.source if robot.source is not None and robot.source.kind is SourceKind.MOUNT else None
    robot = robot.with_payload(payload) if payload else robot
    robot = robot.with_wheel_armature(armature) if armature else robot
    if kept is not None:  # described by data: its results rebuild it on any machine
        robot.source = replace(kept, payload=float(payload), wheel_armature=float(armature))
    else:
        robot.source = RobotSource.registry(name, options, payload).with_wheel_armature(armature)
    return robot


@functools.lru_cache(maxsize=16)
def _cached(name: str, payload: float, armature: float, options: str) -> MobileManipulator:
    return _load(name, payload, armature, False, json.loads(options))


def load_robot(
    name: str,
    *,
    payload: float = 0.0,
    wheel_armature: float = 0.0,
    load_geometry: bool = False,
    **options: Any,
) -> MobileManipulator:
    """The registered robot ``name`` with ``payload`` [kg] at its end effector and
    ``wheel_armature`` [kg·m²] on its wheels (:meth:`MobileManipulator.with_wheel_armature`).

    Without geometry the robot is loaded once per process and shared (it is never modified by
    the package; treat it as read-only). With ``load_geometry`` (for animations) it is loaded anew.

    Raises:
        ConfigError: For an unknown name.
    """
    robot_entry(name)
    payload = non_negative(payload, "payload", "kg")
    wheel_armature = non_negative(wheel_armature, "wheel_armature", "kg·m²")
    if load_geometry:
        return _load(name, payload, wheel_armature, True, options)
    return _cached(name, payload, wheel_armature, json.dumps(options, sort_keys=True))


def default_arm(name: str, robot: MobileManipulator | None = None) -> tuple[float, ...]:
    """The default arm angles [rad] of a registered robot (loaded if the entry needs it)."""
    entry = robot_entry(name)
    if callable(entry.default_arm):
        return tuple(entry.default_arm(robot if robot is not None else load_robot(name)))
    return tuple(entry.default_arm)


register_robot(
    "paper",
    load_paper_robot,
    default_arm=PAPER_INITIAL_ARM,
    description="the paper's robot (Table 2): differential drive and a 2-link planar arm",
)
register_robot(
    "tiago",
    load_tiago,
    default_arm=TIAGO_INITIAL_ARM,
    description="TIAGo (example-robot-data): differential drive and a 7-joint arm",
)
register_robot(
    "tiago_pro",
    load_tiago_pro,
    default_arm=lambda robot: TIAGO_PRO_TABLE_ARM if "right" in robot.arm_joints[0] else (0.0,) * 7,
    description="TIAGo Pro (example-robot-data): a holonomic base on 4 mecanum wheels and a 7-joint arm",
)
register_robot(
    "planar_chain",
    lambda load_geometry=False, n=4, **kw: planar_chain_robot(n, **kw),
    default_arm=lambda robot: tuple(0.5 * (-1) ** k for k in range(robot.n_arm)),
    description="the paper's platform with an n-link planar arm (option n, default 4), no URDF",
)


def robot_from_source(source: RobotSource, *, load_geometry: bool = False) -> MobileManipulator:
    """Build the robot a :class:`~mobman_pin.model.source.RobotSource` names (with its visuals when
    ``load_geometry``).

    Raises:
        ModelError: If the registry has no such robot or the URDF cannot be loaded.
    """
    if source.kind is SourceKind.REGISTRY:
        return load_robot(
            source.name,
            payload=source.payload,
            wheel_armature=source.wheel_armature,
            load_geometry=load_geometry,
            **source.kwargs,
        )
    if source.kind in _BUILDERS:
        robot = _BUILDERS[source.kind](source, load_geometry)
    else:
        robot = MobileManipulator.from_urdf(source.name, load_geometry=load_geometry, **source.kwargs)
    if source.payload:
        robot = robot.with_payload(source.payload)
    if source.wheel_armature:
        robot = robot.with_wheel_armature(source.wheel_armature)
    return robot

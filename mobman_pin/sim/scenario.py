"""Scenarios: every parameter of one simulation, as nested, typed, frozen configs.

A :class:`Scenario` is made of one config per concern, each validated once where it is defined:

=================  =========================================  =========================================
field              config                                     what
=================  =========================================  =========================================
``robot``          :class:`RobotConfig`                       registry name, payload, initial state
``trajectory``     :class:`~mobman_pin.control.trajectory.PaperTrajectory`   the reference of eq. 23
``platform``       :class:`~mobman_pin.control.backstepping.BacksteppingGains`  gains of eqs. 20, 22
``holonomic``      :class:`~mobman_pin.control.holonomic.HolonomicGains`  a mecanum base's gains
``fuzzy``          :class:`FuzzyConfig`                       scalings and table resolution (Sec. 3.1)
``control``        :class:`ControlConfig`                     weighting (eq. 13), law, null space
``limits``         :class:`LimitsConfig`                      torque limits and the hard mechanism
``plant``          :class:`PlantConfig`                       what is simulated, and how
``world``          :class:`WorldConfig`                       obstacles around the robot
``duration, dt``   numbers                                    simulated time and control period [s]
=================  =========================================  =========================================

Every parameter also has a *flat* name (``weighting``, ``k1``, ``fuzzy_u_max``, ``tau_limits``,
…, :data:`FLAT_FIELDS`): :func:`paper_scenario` and :meth:`Scenario.replace` take them, sweep
tables use them as columns and :meth:`Scenario.to_json` writes them. :func:`paper_scenario`
(:mod:`mobman_pin.sim.presets`) gives the simulation of the paper's Sec. 4 and
:func:`~mobman_pin.sim.presets.tiago_scenario` TIAGo's 3D one. The paper states the trajectory
(eq. 23), the initial pose, the duration and the robot; it does not state the controller gains,
the fuzzy scalings, the control period or the integrator — those are this package's documented
choices (``docs/reproduction.md``).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

from ..control.backstepping import BacksteppingGains
from ..control.holonomic import HolonomicGains
from ..control.redundancy import Weighting
from ..control.trajectory import PaperTrajectory
from ..control.waypoints import Waypoints, load_waypoints
from ..errors import ConfigError
from ..settings import Positive, Setting, Settings, default_text, setting, settings_of
from .configs import (
    ControlConfig,
    FuzzyConfig,
    LimitsConfig,
    PlantConfig,
    PlantKind,
    RobotConfig,
    WorldConfig,
)

__all__ = [
    "FLAT_FIELDS",
    "MAX_STEPS",
    "SETTINGS",
    "Scenario",
    "check_names",
    "field_names",
    "settings_table",
]

#: Most control steps one run may have (the recorded arrays grow with it: ~0.5 kB per step).
MAX_STEPS = 5_000_000


#: The config type of each group field (a group can also be replaced whole), in the order of the
#: sweep tables' columns.
_GROUPS: dict[str, type] = {
    "robot": RobotConfig,
    "control": ControlConfig,
    "limits": LimitsConfig,
    "trajectory": PaperTrajectory,
    "platform": BacksteppingGains,
    "holonomic": HolonomicGains,
    "fuzzy": FuzzyConfig,
    "plant": PlantConfig,
    "world": WorldConfig,
}


#: The other types a group field takes (a trajectory of the user's waypoints).
_ALSO: dict[str, tuple[type, ...]] = {"trajectory": (PaperTrajectory, Waypoints)}


def _trajectory_of(value: Any) -> Any:
    """A ``trajectory`` value: Waypoints from their dict or file, else the value itself."""
    if isinstance(value, (str, Path)):
        return load_waypoints(value)
    if isinstance(value, dict):
        return Waypoints.from_dict(value)
    return value


def _plain(value: Any) -> Any:
    """A flat value as JSON-friendly data: enum members by their value, objects with a
    ``to_dict`` (an obstacle) as their dict, tuples of them as lists."""
    if isinstance(value, Enum):
        return value.value
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if isinstance(value, tuple) and any(hasattr(v, "to_dict") for v in value):
        return [_plain(v) for v in value]
    return value


@dataclass(frozen=True)
class Scenario(Settings):
    """All the parameters of one closed-loop simulation (module docstring).

    Attributes:
        robot: :class:`RobotConfig`.
        trajectory: :class:`~mobman_pin.control.trajectory.PaperTrajectory` (eq. 23).
        platform: :class:`~mobman_pin.control.backstepping.BacksteppingGains` (eqs. 20, 22).
        holonomic: :class:`~mobman_pin.control.holonomic.HolonomicGains` (a holonomic base's
            platform controller).
        fuzzy: :class:`FuzzyConfig`.
        control: :class:`ControlConfig`.
        limits: :class:`LimitsConfig`.
        plant: :class:`PlantConfig`.
        world: :class:`WorldConfig` (obstacles).
        duration: Simulated time [s] (paper: 20); a whole number of control periods.
        dt: Control period [s]; the controller runs at ``1/dt`` with zero-order hold (1 kHz).
    """

    robot: RobotConfig = field(default_factory=RobotConfig)
    trajectory: PaperTrajectory | Waypoints = field(default_factory=PaperTrajectory)
    platform: BacksteppingGains = field(default_factory=BacksteppingGains)
    holonomic: HolonomicGains = field(default_factory=HolonomicGains)
    fuzzy: FuzzyConfig = field(default_factory=FuzzyConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    duration: float = setting(20.0, "duration", Positive("s"), "simulated time", flag="--duration")
    dt: float = setting(1e-3, "dt", Positive("s"), "control period (zero-order hold)", flag="--dt")

    def __post_init__(self) -> None:
        for name, kind in _GROUPS.items():
            value = getattr(self, name)
            kinds = _ALSO.get(name, (kind,))
            if not isinstance(value, kinds):
                allowed = " or ".join(k.__name__ for k in kinds)
                raise ConfigError(f"Scenario.{name} must be a {allowed}, got {type(value).__name__}")
        super().__post_init__()

    def check(self) -> None:
        duration, dt = self.duration, self.dt
        if dt > duration:
            raise ConfigError(f"dt ({dt} s) must not exceed duration ({duration} s)")
        ratio = duration / dt
        n = round(ratio)
        if abs(ratio - n) > 1e-9 * max(1.0, ratio):
            raise ConfigError(
                f"duration ({duration} s) must be a whole number of control periods dt ({dt} s): "
                f"it is {ratio:.6g} periods; use dt = duration / N, e.g. dt = {duration / max(n, 1):.6g} s"
            )
        if n > MAX_STEPS:
            raise ConfigError(
                f"duration {duration} s with dt {dt} s needs {n:.3g} control steps, more than the "
                f"{MAX_STEPS:.3g} a run may record (about {n * 512 / 2**30:.3g} GiB); use a larger dt"
            )
        if self.plant.kind is PlantKind.MUJOCO:
            k = dt / self.plant.timestep
            if round(k) < 1 or abs(k - round(k)) > 1e-9 * k:
                raise ConfigError(
                    f"mujoco_timestep ({self.plant.timestep} s) must divide the control period dt ({dt} s)"
                )

    # ---------------------------------------------------------------- shortcuts
    @property
    def n_steps(self) -> int:
        """Number of control periods, ``duration / dt`` (a whole number)."""
        return round(self.duration / self.dt)

    @property
    def weighting(self) -> Weighting:
        """``control.weighting``."""
        return self.control.weighting

    @property
    def label(self) -> str:
        """``robot/weighting/law[/limits[+traction μ]][/plant μ]``, for progress bars and reports."""
        lc, pc = self.limits, self.plant
        lim = f"/{lc.mechanism.value}" if lc.mechanism else ""
        if lc.traction_limit is not None:
            lim += f"+traction{lc.traction_limit:g}"
        plant = "" if pc.kind is PlantKind.IDEAL else f"/{pc.kind.value}-mu{pc.ground_friction:g}"
        return f"{self.robot.name}/{self.control.weighting.value}/{self.control.law.value}{lim}{plant}"

    # ---------------------------------------------------------------- flat names
    def get(self, name: str) -> Any:
        """The value of a flat parameter name (:data:`FLAT_FIELDS`), enum members as members."""
        if name not in FLAT_FIELDS:
            check_names({name: None})
        group, attr = FLAT_FIELDS[name]
        # (a trajectory of waypoints has none of the paper trajectory's numbers: None)
        return getattr(self if group is None else getattr(self, group), attr, None)

    def to_dict(self) -> dict[str, Any]:
        """Every parameter under its flat name, JSON-serializable (enums by their values); a
        trajectory of waypoints as ``trajectory``."""
        out = {name: _plain(self.get(name)) for name in FLAT_FIELDS}
        if isinstance(self.trajectory, Waypoints):
            out["trajectory"] = self.trajectory.to_dict()
        return out

    def to_json(self) -> str:
        """The flat parameters as JSON (the inverse of :meth:`from_json`)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        """A scenario from :meth:`to_json`'s output (missing names keep their defaults).

        Raises:
            ConfigError: If the text is not JSON of an object of known names and valid values.
        """
        try:
            d = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"scenario JSON cannot be parsed: {exc}") from None
        if not isinstance(d, dict):
            raise ConfigError(f"scenario JSON must be an object of parameters, got {type(d).__name__}")
        return cls().replace(**d)

    def replace(self, **overrides: Any) -> Scenario:
        """A copy with parameters replaced, by flat name (``weighting="torque"``, ``k1=2.0``) or by
        group (``limits=LimitsConfig(...)``, ``trajectory=PaperTrajectory(...)``).

        Raises:
            ConfigError: For an unknown name or an invalid value (each config validates its own).
        """
        groups: dict[str, Any] = {}
        flat: dict[str, dict[str, Any]] = {}
        top: dict[str, Any] = {}
        if "trajectory" in overrides:
            overrides = dict(overrides, trajectory=_trajectory_of(overrides["trajectory"]))
        waypoints = isinstance(overrides.get("trajectory", self.trajectory), Waypoints)
        for name, value in overrides.items():
            kind = _GROUPS.get(name)
            if kind is not None and (isinstance(value, kind) or name not in FLAT_FIELDS):
                groups[name] = value
                continue
            if name not in FLAT_FIELDS:
                check_names({name: value})
            group, attr = FLAT_FIELDS[name]
            if group == "trajectory" and waypoints:
                if value is None:  # (what to_dict writes for a trajectory of waypoints)
                    continue
                raise ConfigError(f"{name} is a number of the paper's trajectory; this one is Waypoints")
            if group is None:
                top[attr] = value
            else:
                flat.setdefault(group, {})[attr] = value
        new = {**groups, **top}
        for group, changes in flat.items():
            base = new.get(group, getattr(self, group))
            try:
                new[group] = dataclasses.replace(base, **changes)
            except TypeError as exc:  # a value of a type the config cannot even compare
                raise ConfigError(f"invalid value for {group}: {exc}") from None
        return dataclasses.replace(self, **new)


def field_names() -> tuple[str, ...]:
    """The flat parameter names of :class:`Scenario`, in the order of the sweep tables' columns."""
    return tuple(FLAT_FIELDS)


def check_names(overrides: dict) -> None:
    """ConfigError listing the valid names if ``overrides`` has a name that is not a parameter."""
    unknown = sorted(set(overrides) - set(FLAT_FIELDS) - set(_GROUPS))
    if unknown:
        raise ConfigError(f"unknown scenario option(s) {unknown}; valid names: {', '.join(FLAT_FIELDS)}")


def _declared() -> tuple[dict[str, tuple[str | None, str]], dict[str, Setting]]:
    """Every setting of :class:`Scenario`, from the declarations of its configs' fields."""
    flat: dict[str, tuple[str | None, str]] = {}
    decl: dict[str, Setting] = {}
    groups: list[tuple[str | None, type]] = [*_GROUPS.items(), (None, Scenario)]
    for group, config in groups:
        for attr, s in settings_of(config):
            if s.name in flat:
                raise AssertionError(f"flat name {s.name!r} is declared twice")  # a developer's slip
            flat[s.name], decl[s.name] = (group, attr), s
    return flat, decl


#: Flat parameter name → (config field of :class:`Scenario`, attribute of that config), in the
#: order of the sweep tables' columns; ``None`` for a field of the scenario itself. Derived from
#: the configs' declarations (:mod:`mobman_pin.settings`).
FLAT_FIELDS: dict[str, tuple[str | None, str]]
#: Flat parameter name → its :class:`~mobman_pin.settings.Setting` (check, description, flag).
SETTINGS: dict[str, Setting]
FLAT_FIELDS, SETTINGS = _declared()


def settings_table(defaults: Scenario | None = None) -> str:
    """Every setting as a Markdown table: flat name, what it is, what it accepts, unit, default."""
    defaults = defaults or Scenario()
    rows = ["| name | what | accepts | unit | default |", "|---|---|---|---|---|"]
    for name, s in SETTINGS.items():
        flag = f" (`{s.flag}`)" if s.flag else ""
        rows.append(
            f"| `{name}`{flag} | {s.doc} | {s.check.what} | {s.unit} | {default_text(defaults.get(name))} |"
        )
    return "\n".join(rows)

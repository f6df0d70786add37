"""Scenarios: every parameter of one simulation, as nested, typed, frozen configs.

A :class:`Scenario` is made of one config per concern, each validated once where it is defined:

=================  =========================================  =========================================
field              config                                     what
=================  =========================================  =========================================
``robot``          :class:`RobotConfig`                       registry name, payload, initial state
``trajectory``     :class:`~mobman_pin.control.trajectory.PaperTrajectory`   the reference of eq. 23
``platform``       :class:`~mobman_pin.control.backstepping.BacksteppingGains`  gains of eqs. 20, 22
``fuzzy``          :class:`FuzzyConfig`                       scalings and table resolution (Sec. 3.1)
``control``        :class:`ControlConfig`                     weighting (eq. 13), law, null space
``limits``         :class:`LimitsConfig`                      torque limits and the hard mechanism
``plant``          :class:`PlantConfig`                       what is simulated, and how
``duration, dt``   numbers                                    simulated time and control period [s]
=================  =========================================  =========================================

Every parameter also has a *flat* name (``weighting``, ``k1``, ``fuzzy_u_max``, ``tau_limits``,
…, :data:`FLAT_FIELDS`): :func:`paper_scenario` and :meth:`Scenario.replace` take them, sweep
tables use them as columns and :meth:`Scenario.to_json` writes them. :func:`paper_scenario`
gives the simulation of the paper's Sec. 4. The paper states the trajectory (eq. 23), the
initial pose, the duration and the robot; it does not state the controller gains, the fuzzy
scalings, the control period or the integrator — those are this package's documented choices
(``docs/reproduction.md``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from ..control.backstepping import BacksteppingGains
from ..control.fuzzy import DEFAULT_RESOLUTION, FuzzyScaling
from ..control.limits import Fallback, LimitMechanism, QPSolver
from ..control.redundancy import DEFAULT_DAMPING_THRESHOLD, Weighting
from ..control.task_space import ControlLaw
from ..control.trajectory import PaperTrajectory
from ..errors import ConfigError
from ..model.registry import robot_entry
from ..validation import as_bool, finite, integer, non_negative, parse_enum, positive

__all__ = [
    "FLAT_FIELDS",
    "MAX_STEPS",
    "ControlConfig",
    "FuzzyConfig",
    "LimitsConfig",
    "MujocoIntegrator",
    "PlantConfig",
    "PlantKind",
    "RobotConfig",
    "Scenario",
    "field_names",
    "paper_scenario",
    "tiago_scenario",
]

#: Fuzzy scalings of the paper scenario: chosen so that the paper's claim (b) — initial torques of
#: about 32 and 15 N·m on joints 1 and 2 with the inertia weighting — holds approximately
#: (measured 32.6 and 13.5 N·m; docs/reproduction.md). e_max [m], de_max [m/s], u_max [m/s²].
PAPER_FUZZY_SCALING = FuzzyScaling(e_max=0.4, de_max=1.0, u_max=72.5)

#: Most control steps one run may have (the recorded arrays grow with it: ~0.5 kB per step).
MAX_STEPS = 5_000_000


class PlantKind(str, Enum):
    """What :func:`mobman_pin.simulate` integrates when no plant object is given."""

    IDEAL = "ideal"  #: the reduced dynamics of eq. 6, RK4, wheels that never slip
    MUJOCO = "mujoco"  #: MuJoCo: a free-floating chassis on a plane, tyres with friction (pip extra)


class MujocoIntegrator(str, Enum):
    """MuJoCo's integrators (``mjtIntegrator``)."""

    IMPLICITFAST = "implicitfast"
    IMPLICIT = "implicit"
    EULER = "Euler"
    RK4 = "RK4"


def _angles(value, name: str, n: int | None, what: str) -> tuple[float, ...]:
    try:
        items = tuple(value)
    except TypeError:
        raise ConfigError(f"{name} must be {what}, got {value!r}") from None
    if isinstance(value, (str, bytes)) or (n is not None and len(items) != n):
        raise ConfigError(f"{name} must be {what}, got {value!r}")
    return tuple(finite(v, name, "rad" if n is None else "") for v in items)


@dataclass(frozen=True)
class RobotConfig:
    """The robot and its state at t = 0.

    Attributes:
        name: A name of the robot registry (:func:`mobman_pin.model.registry.robot_names`).
        payload: Mass added at the end effector [kg] (a point mass on the last link).
        initial_pose: Platform ``(x, y, φ)`` at t = 0 [m, m, rad] (paper: (0, 0, π/2)).
        initial_arm: Arm angles at t = 0 [rad]; ``None``: the robot's default from the registry
            (the paper's (π/4, −π/2) for ``"paper"``).
    """

    name: str = "paper"
    payload: float = 0.0
    initial_pose: tuple[float, float, float] = (0.0, 0.0, math.pi / 2)
    initial_arm: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        robot_entry(self.name)
        object.__setattr__(self, "payload", non_negative(self.payload, "payload", "kg"))
        pose = _angles(self.initial_pose, "initial_pose", 3, "3 finite numbers (x [m], y [m], φ [rad])")
        object.__setattr__(self, "initial_pose", pose)
        if self.initial_arm is not None:
            arm = _angles(self.initial_arm, "initial_arm", None, "a sequence of finite angles [rad]")
            object.__setattr__(self, "initial_arm", arm)


@dataclass(frozen=True)
class FuzzyConfig:
    """The fuzzy task controller's scalings (Sec. 3.1) and lookup-table resolution.

    Attributes:
        e_max: Position-error scaling [m].
        de_max: Velocity-error scaling [m/s].
        u_max: Output scaling [m/s²].
        resolution: Nodes per axis of the compiled lookup table.
    """

    e_max: float = PAPER_FUZZY_SCALING.e_max
    de_max: float = PAPER_FUZZY_SCALING.de_max
    u_max: float = PAPER_FUZZY_SCALING.u_max
    resolution: int = DEFAULT_RESOLUTION

    def __post_init__(self) -> None:
        s = self.scaling
        object.__setattr__(self, "e_max", s.e_max)
        object.__setattr__(self, "de_max", s.de_max)
        object.__setattr__(self, "u_max", s.u_max)
        object.__setattr__(self, "resolution", integer(self.resolution, "fuzzy_resolution", 2, 4001))

    @property
    def scaling(self) -> FuzzyScaling:
        """The :class:`~mobman_pin.control.fuzzy.FuzzyScaling` (validated)."""
        return FuzzyScaling(self.e_max, self.de_max, self.u_max)


@dataclass(frozen=True)
class ControlConfig:
    """Redundancy resolution, control law and null-space command (Secs. 3.2-3.3).

    Attributes:
        weighting: Pseudo-inverse weighting of eq. 13 (:class:`~mobman_pin.control.redundancy.Weighting`).
        law: ``eq17`` (the paper's eq. 17) or ``acceleration`` (τ = M z̈* + C + G).
        jbar_dot: Include the ``J̄̇ Ẋ`` term of eq. 17's null-space part (computed exactly).
        arm_damping: ``u_N,arm = −arm_damping · θ̇_arm`` [1/s]; the paper: 0.
        damping_threshold: Relative singular-value threshold of the damped pseudo-inverse.
    """

    weighting: Weighting = Weighting.INERTIA
    law: ControlLaw = ControlLaw.EQ17
    jbar_dot: bool = True
    arm_damping: float = 0.0
    damping_threshold: float = DEFAULT_DAMPING_THRESHOLD

    def __post_init__(self) -> None:
        object.__setattr__(self, "weighting", parse_enum(Weighting, self.weighting, "weighting"))
        object.__setattr__(self, "law", parse_enum(ControlLaw, self.law, "control_law"))
        object.__setattr__(self, "jbar_dot", as_bool(self.jbar_dot, "jbar_dot"))
        object.__setattr__(self, "arm_damping", non_negative(self.arm_damping, "arm_damping", "1/s"))
        object.__setattr__(self, "damping_threshold", positive(self.damping_threshold, "damping_threshold"))


@dataclass(frozen=True)
class LimitsConfig:
    """Torque limits and the hard mechanism that enforces them.

    Attributes:
        mechanism: ``None`` (the paper: unbounded), ``qp`` or ``scale``
            (:class:`~mobman_pin.control.limits.LimitMechanism`; ``"none"`` is read as ``None``).
        tau_limits: ``None`` (the URDF's), one number for every joint, or one per joint [N·m].
            They are also ``L`` of eq. 10.
        fallback: What ``scale`` does when the bias forces alone exceed a limit: ``raise`` or ``clip``.
        qp_solver: Solver of the ``qp`` mechanism: ``quadprog`` or ``proxsuite``.
        traction_limit: The friction coefficient the controller may ask of the floor (``None``:
            unlimited, the paper). Enforced by the ``qp`` mechanism on the ideal model's ground
            forces (:class:`~mobman_pin.control.limits.TractionConstraint`).
        traction_min_load: Lift-off margin of the traction limits: every support keeps a normal
            force of at least this fraction of the robot's weight shared by its supports.
    """

    mechanism: LimitMechanism | None = None
    tau_limits: float | tuple[float, ...] | None = None
    fallback: Fallback = Fallback.RAISE
    qp_solver: QPSolver = QPSolver.QUADPROG
    traction_limit: float | None = None
    traction_min_load: float = 0.1

    def __post_init__(self) -> None:
        if self.mechanism in (None, "none"):
            mech = None
        elif isinstance(self.mechanism, LimitMechanism) or self.mechanism in tuple(
            m.value for m in LimitMechanism
        ):
            mech = LimitMechanism(self.mechanism)
        else:
            valid = ", ".join(["None", *(repr(m.value) for m in LimitMechanism)])
            raise ConfigError(f"unknown limits {self.mechanism!r}; valid choices: {valid}")
        object.__setattr__(self, "mechanism", mech)
        object.__setattr__(self, "fallback", parse_enum(Fallback, self.fallback, "limits_fallback"))
        object.__setattr__(self, "qp_solver", parse_enum(QPSolver, self.qp_solver, "qp_solver"))
        lim = self.tau_limits
        if lim is not None:
            if isinstance(lim, (str, bytes)) or not hasattr(lim, "__iter__") or getattr(lim, "ndim", 1) == 0:
                lim = positive(lim, "tau_limits", "N·m")
            else:
                lim = tuple(positive(v, "tau_limits", "N·m") for v in lim)
                if not lim:
                    raise ConfigError("tau_limits must be one positive number or one per joint [N·m], got ()")
            object.__setattr__(self, "tau_limits", lim)
        if self.traction_limit is not None:
            object.__setattr__(self, "traction_limit", positive(self.traction_limit, "traction_limit"))
            if mech is not LimitMechanism.QP:
                raise ConfigError(
                    f"traction_limit is enforced by limits='qp' only, got limits={mech and mech.value!r}: "
                    "use limits='qp'"
                )
        load = non_negative(self.traction_min_load, "traction_min_load")
        if load >= 1.0:
            raise ConfigError(
                f"traction_min_load must be a fraction in [0, 1), got {self.traction_min_load!r}"
            )
        object.__setattr__(self, "traction_min_load", load)


@dataclass(frozen=True)
class PlantConfig:
    """What is simulated when :func:`mobman_pin.simulate` is given no plant object.

    Attributes:
        kind: :class:`PlantKind`: ``ideal`` or ``mujoco``.
        substeps: RK4 steps of the ideal plant per control period.
        ground_friction: μ of the tyre-floor contact (MuJoCo plant).
        timestep: MuJoCo's timestep [s] (a whole fraction of the control period).
        integrator: MuJoCo's integrator (:class:`MujocoIntegrator`).
    """

    kind: PlantKind = PlantKind.IDEAL
    substeps: int = 1
    ground_friction: float = 1.0
    timestep: float = 1e-3
    integrator: MujocoIntegrator = MujocoIntegrator.IMPLICITFAST

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", parse_enum(PlantKind, self.kind, "plant"))
        object.__setattr__(self, "substeps", integer(self.substeps, "plant_substeps", 1, 1000))
        object.__setattr__(self, "ground_friction", positive(self.ground_friction, "ground_friction"))
        object.__setattr__(self, "timestep", positive(self.timestep, "mujoco_timestep", "s"))
        object.__setattr__(
            self, "integrator", parse_enum(MujocoIntegrator, self.integrator, "mujoco_integrator")
        )


#: Flat parameter name → (config field of :class:`Scenario`, attribute of that config), in the
#: order of the sweep tables' columns. ``None`` for a field of the scenario itself.
FLAT_FIELDS: dict[str, tuple[str | None, str]] = {
    "robot": ("robot", "name"),
    "weighting": ("control", "weighting"),
    "control_law": ("control", "law"),
    "jbar_dot": ("control", "jbar_dot"),
    "duration": (None, "duration"),
    "dt": (None, "dt"),
    "plant_substeps": ("plant", "substeps"),
    "tau_limits": ("limits", "tau_limits"),
    "limits": ("limits", "mechanism"),
    "limits_fallback": ("limits", "fallback"),
    "k1": ("platform", "k1"),
    "k2": ("platform", "k2"),
    "k3": ("platform", "k3"),
    "K_pv": ("platform", "K_pv"),
    "K_pw": ("platform", "K_pw"),
    "fuzzy_e_max": ("fuzzy", "e_max"),
    "fuzzy_de_max": ("fuzzy", "de_max"),
    "fuzzy_u_max": ("fuzzy", "u_max"),
    "fuzzy_resolution": ("fuzzy", "resolution"),
    "arm_damping": ("control", "arm_damping"),
    "damping_threshold": ("control", "damping_threshold"),
    "ee_x0": ("trajectory", "ee_x0"),
    "ee_speed": ("trajectory", "ee_speed"),
    "ee_y0": ("trajectory", "ee_y0"),
    "ee_amplitude": ("trajectory", "ee_amplitude"),
    "ee_omega": ("trajectory", "ee_omega"),
    "platform_speed": ("trajectory", "platform_speed"),
    "platform_y": ("trajectory", "platform_y"),
    "ee_z0": ("trajectory", "ee_z0"),
    "ee_z_amplitude": ("trajectory", "ee_z_amplitude"),
    "ee_z_omega": ("trajectory", "ee_z_omega"),
    "ee_orientation": ("trajectory", "ee_orientation"),
    "initial_pose": ("robot", "initial_pose"),
    "initial_arm": ("robot", "initial_arm"),
    "payload": ("robot", "payload"),
    "qp_solver": ("limits", "qp_solver"),
    "plant": ("plant", "kind"),
    "ground_friction": ("plant", "ground_friction"),
    "mujoco_timestep": ("plant", "timestep"),
    "mujoco_integrator": ("plant", "integrator"),
    "traction_limit": ("limits", "traction_limit"),
    "traction_min_load": ("limits", "traction_min_load"),
}

#: The config type of each group field (a group can also be replaced whole).
_GROUPS: dict[str, type] = {
    "robot": RobotConfig,
    "trajectory": PaperTrajectory,
    "platform": BacksteppingGains,
    "fuzzy": FuzzyConfig,
    "control": ControlConfig,
    "limits": LimitsConfig,
    "plant": PlantConfig,
}


def _plain(value: Any) -> Any:
    """A flat value as JSON-friendly data: enum members by their value, tuples as they are."""
    return value.value if isinstance(value, Enum) else value


@dataclass(frozen=True)
class Scenario:
    """All the parameters of one closed-loop simulation (module docstring).

    Attributes:
        robot: :class:`RobotConfig`.
        trajectory: :class:`~mobman_pin.control.trajectory.PaperTrajectory` (eq. 23).
        platform: :class:`~mobman_pin.control.backstepping.BacksteppingGains` (eqs. 20, 22).
        fuzzy: :class:`FuzzyConfig`.
        control: :class:`ControlConfig`.
        limits: :class:`LimitsConfig`.
        plant: :class:`PlantConfig`.
        duration: Simulated time [s] (paper: 20); a whole number of control periods.
        dt: Control period [s]; the controller runs at ``1/dt`` with zero-order hold (1 kHz).
    """

    robot: RobotConfig = field(default_factory=RobotConfig)
    trajectory: PaperTrajectory = field(default_factory=PaperTrajectory)
    platform: BacksteppingGains = field(default_factory=BacksteppingGains)
    fuzzy: FuzzyConfig = field(default_factory=FuzzyConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    duration: float = 20.0
    dt: float = 1e-3

    def __post_init__(self) -> None:
        for name, kind in _GROUPS.items():
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise ConfigError(f"Scenario.{name} must be a {kind.__name__}, got {type(value).__name__}")
        duration = positive(self.duration, "duration", "s")
        dt = positive(self.dt, "dt", "s")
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
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "dt", dt)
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
            _check_names({name: None})
        group, attr = FLAT_FIELDS[name]
        return getattr(self if group is None else getattr(self, group), attr)

    def to_dict(self) -> dict[str, Any]:
        """Every parameter under its flat name, JSON-serializable (enums by their values)."""
        return {name: _plain(self.get(name)) for name in FLAT_FIELDS}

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
        for k in ("initial_pose", "initial_arm", "tau_limits", "ee_orientation"):
            if isinstance(d.get(k), list):
                d[k] = tuple(d[k])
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
        for name, value in overrides.items():
            kind = _GROUPS.get(name)
            if kind is not None and (isinstance(value, kind) or name not in FLAT_FIELDS):
                groups[name] = value
                continue
            if name not in FLAT_FIELDS:
                _check_names({name: value})
            group, attr = FLAT_FIELDS[name]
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


def _check_names(overrides: dict) -> None:
    unknown = sorted(set(overrides) - set(FLAT_FIELDS) - set(_GROUPS))
    if unknown:
        raise ConfigError(f"unknown scenario option(s) {unknown}; valid names: {', '.join(FLAT_FIELDS)}")


def paper_scenario(weighting: Weighting | str = "inertia", **overrides: Any) -> Scenario:
    """The simulation of the paper's Sec. 4, with any parameter overridden by its flat name.

    Trajectory of eq. 23 for 20 s; platform starts at (0, 0, π/2), arm at (π/4, −π/2), at
    rest; controller at 1 kHz with zero-order hold, plant integrated with RK4 at the same
    period. The gains and fuzzy scalings are this package's choices (the paper gives none).

    Args:
        weighting: ``"identity"``, ``"inertia"``, ``"paper"`` or ``"torque"``.
        **overrides: Any flat name (:data:`FLAT_FIELDS`), e.g. ``duration=5.0``, ``tau_limits=8.0``,
            ``limits="qp"``, or a whole config group (``fuzzy=FuzzyConfig(...)``).

    Raises:
        ConfigError: For an unknown option name or an invalid value.
    """
    _check_names(overrides)
    return Scenario().replace(weighting=weighting, **overrides)


#: TIAGo's arm at the start of :func:`tiago_scenario` [rad]: the hand 0.55 m ahead of the base,
#: 0.15 m to its right, at table height (0.72 m), the torso down (tests/test_tiago.py checks it).
TIAGO_TABLE_ARM = (0.595, -0.766, -2.145, 1.919, -1.124, 0.948, 0.0)
#: The hand's start position in the base frame [m] with :data:`TIAGO_TABLE_ARM`.
TIAGO_HAND_START = (0.55, -0.15, 0.72)
#: The orientation of TIAGo's hand with :data:`TIAGO_TABLE_ARM`, heading 0 (a rotation vector [rad]).
TIAGO_HAND_ORIENTATION = (1.0608, -0.9327, 1.5682)

#: TIAGo's fuzzy scalings (this package's choice for its 39-3 N·m joints): e_max [m], de_max [m/s],
#: u_max [m/s²]; small-signal gains k_p = 90 1/s², k_d = 22.5 1/s.
TIAGO_FUZZY_SCALING = FuzzyScaling(e_max=0.05, de_max=0.2, u_max=3.0)

TIAGO_SCENARIO: dict[str, Any] = {
    "robot": "tiago",
    "initial_pose": (0.0, 0.0, 0.0),
    "initial_arm": TIAGO_TABLE_ARM,
    "platform_speed": 0.1,
    "platform_y": 0.0,
    "ee_x0": TIAGO_HAND_START[0],
    "ee_speed": 0.1,
    "ee_y0": TIAGO_HAND_START[1],
    "ee_amplitude": 0.1,
    "ee_omega": 2.0 * math.pi / 8.0,
    "ee_z0": TIAGO_HAND_START[2],
    "ee_z_amplitude": 0.1,
    "ee_z_omega": 2.0 * math.pi / 5.0,
    "fuzzy_e_max": TIAGO_FUZZY_SCALING.e_max,
    "fuzzy_de_max": TIAGO_FUZZY_SCALING.de_max,
    "fuzzy_u_max": TIAGO_FUZZY_SCALING.u_max,
    "arm_damping": 2.0,
}
"""Every parameter of :func:`tiago_scenario` that differs from the paper scenario's, by flat name."""


def tiago_scenario(
    weighting: Weighting | str = "inertia", *, orientation: bool = False, **overrides: Any
) -> Scenario:
    """TIAGo's hand following a 3D path with gravity acting on its 7-joint arm.

    The base drives along the world's x axis at 0.1 m/s; the hand, starting at table height
    (0.72 m) 0.55 m ahead of the base, moves along with it, sweeps ±0.1 m sideways (period 8 s)
    and ±0.1 m up and down (period 5 s): ``x_d = 0.55 + 0.1 t``, ``y_d = −0.15 + 0.1 sin(2π t/8)``,
    ``z_d = 0.72 + 0.1 sin(2π t/5)`` [m]. TIAGo's torque limits are its URDF's
    (6 N·m on the wheels, 39 … 3 N·m on the arm); the law compensates gravity (``G ≠ 0``). The
    fuzzy scalings are :data:`TIAGO_FUZZY_SCALING`; ``arm_damping = 2`` 1/s damps the arm's
    4-dimensional self-motion (the paper's 0 would leave it free). All choices of this package.

    Args:
        weighting: The weighting of eq. 13.
        orientation: Also hold the hand's start orientation (a 6D pose task, m = 6).
        **overrides: Any flat name (:data:`FLAT_FIELDS`), as for :func:`paper_scenario`.
    """
    _check_names(overrides)
    base = dict(TIAGO_SCENARIO)
    if orientation:
        base["ee_orientation"] = TIAGO_HAND_ORIENTATION
    return Scenario().replace(weighting=weighting, **{**base, **overrides})

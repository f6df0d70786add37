"""The configs a :class:`~mobman_pin.sim.scenario.Scenario` is made of, one per concern, each
frozen, typed and validated once where it is defined: the robot and its start, the fuzzy
controller, the redundancy resolution and law, the limits, the plant."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from ..control.fuzzy import DEFAULT_RESOLUTION, FuzzyScaling
from ..control.limits import Fallback, LimitMechanism, QPSolver
from ..control.redundancy import DEFAULT_DAMPING_THRESHOLD, Weighting
from ..control.task_space import ControlLaw
from ..errors import ConfigError
from ..model.registry import robot_entry
from ..validation import as_bool, finite, integer, non_negative, parse_enum, positive

__all__ = [
    "PAPER_FUZZY_SCALING",
    "ControlConfig",
    "FuzzyConfig",
    "LimitsConfig",
    "MujocoIntegrator",
    "PlantConfig",
    "PlantKind",
    "RobotConfig",
]

#: Fuzzy scalings of the paper scenario: chosen so that the paper's claim (b) — initial torques of
#: about 32 and 15 N·m on joints 1 and 2 with the inertia weighting — holds approximately
#: (measured 32.6 and 13.5 N·m; docs/reproduction.md). e_max [m], de_max [m/s], u_max [m/s²].
PAPER_FUZZY_SCALING = FuzzyScaling(e_max=0.4, de_max=1.0, u_max=72.5)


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
                    f"traction_limit needs the qp mechanism (limits='qp'; on the command line --limits qp), "
                    f"got limits={mech and mech.value!r}"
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

"""The configs a :class:`~mobman_pin.sim.scenario.Scenario` is made of, one per concern, each
frozen, typed and validated once where it is defined: the robot and its start, the fuzzy
controller, the redundancy resolution and law, the limits, the plant."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from ..control.fuzzy import DEFAULT_RESOLUTION, FuzzyScaling
from ..control.limits import Fallback, LimitMechanism, QPSolver, require_qp
from ..control.redundancy import DEFAULT_DAMPING_THRESHOLD, Weighting
from ..control.task_space import ControlLaw
from ..errors import ConfigError
from ..model.registry import robot_entry, robot_names
from ..model.world import Obstacle, obstacles_of
from ..settings import (
    Angles,
    Boolean,
    Check,
    Choice,
    Fraction,
    Integer,
    Limits,
    NonNegative,
    Optional,
    Positive,
    Settings,
    Text,
    setting,
)

__all__ = [
    "CONTACT_TIMECONST",
    "PAPER_FUZZY_SCALING",
    "ControlConfig",
    "FrictionCone",
    "FuzzyConfig",
    "LimitsConfig",
    "MujocoIntegrator",
    "PlantConfig",
    "PlantKind",
    "RobotConfig",
    "TyreShape",
    "WorldConfig",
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


class TyreShape(str, Enum):
    """The contact geometry of a driven wheel's tyre in the MuJoCo plant."""

    SPHERE = "sphere"  #: a sphere of the wheel's radius: one contact point below the axle
    CYLINDER = "cylinder"  #: the wheel's own shape, 25 mm wide: two rim contacts that scrub


class FrictionCone(str, Enum):
    """MuJoCo's friction cones."""

    ELLIPTIC = "elliptic"
    PYRAMIDAL = "pyramidal"


#: Time constant of the MuJoCo plant's contacts [s] (``solref[0]``; MuJoCo's default is 20 ms).
CONTACT_TIMECONST = 0.005


@dataclass(frozen=True)
class RobotConfig(Settings):
    """The robot and its state at t = 0.

    Attributes:
        name: A name of the robot registry (:func:`mobman_pin.model.registry.robot_names`).
        payload: Mass added at the end effector [kg] (a point mass on the last link).
        wheel_armature: Reflected inertia of each wheel's drive (motor and gearbox, ``J_rotor N²``)
            [kg·m²], in the controller's model and the plant's; 0: the URDF's bare wheels.
        initial_pose: Platform ``(x, y, φ)`` at t = 0 [m, m, rad] (paper: (0, 0, π/2)).
        initial_arm: Arm angles at t = 0 [rad]; ``None``: the robot's default from the registry
            (the paper's (π/4, −π/2) for ``"paper"``).
    """

    name: str = setting(
        "paper",
        "robot",
        Text(robot_entry, robot_names),
        "robot model (a name of the registry)",
        flag="--robot",
    )
    payload: float = setting(0.0, "payload", NonNegative("kg"), "mass added at the end effector")
    wheel_armature: float = setting(
        0.0, "wheel_armature", NonNegative("kg·m²"), "reflected inertia of each wheel's drive"
    )
    initial_pose: tuple[float, float, float] = setting(
        (0.0, 0.0, math.pi / 2),
        "initial_pose",
        Angles(3, "3 finite numbers (x [m], y [m], φ [rad])"),
        "platform pose (x, y, φ) at t = 0",
    )
    initial_arm: tuple[float, ...] | None = setting(
        None,
        "initial_arm",
        Optional(Angles(None, "a sequence of finite angles", "rad")),
        "arm angles at t = 0 (none: the robot's default)",
    )


@dataclass(frozen=True)
class FuzzyConfig(Settings):
    """The fuzzy task controller's scalings (Sec. 3.1) and lookup-table resolution.

    Attributes:
        e_max: Position-error scaling [m].
        de_max: Velocity-error scaling [m/s].
        u_max: Output scaling [m/s²].
        resolution: Nodes per axis of the compiled lookup table.
    """

    e_max: float = setting(PAPER_FUZZY_SCALING.e_max, "fuzzy_e_max", Positive("m"), "position-error scaling")
    de_max: float = setting(
        PAPER_FUZZY_SCALING.de_max, "fuzzy_de_max", Positive("m/s"), "velocity-error scaling"
    )
    u_max: float = setting(PAPER_FUZZY_SCALING.u_max, "fuzzy_u_max", Positive("m/s²"), "output scaling")
    resolution: int = setting(
        DEFAULT_RESOLUTION, "fuzzy_resolution", Integer(2, 4001), "nodes per axis of the lookup table"
    )

    @property
    def scaling(self) -> FuzzyScaling:
        """The :class:`~mobman_pin.control.fuzzy.FuzzyScaling`."""
        return FuzzyScaling(self.e_max, self.de_max, self.u_max)


@dataclass(frozen=True)
class ControlConfig(Settings):
    """Redundancy resolution, control law and null-space command (Secs. 3.2-3.3).

    Attributes:
        weighting: Pseudo-inverse weighting of eq. 13 (:class:`~mobman_pin.control.redundancy.Weighting`).
        law: ``eq17`` (the paper's eq. 17) or ``acceleration`` (τ = M z̈* + C + G).
        jbar_dot: Include the ``J̄̇ Ẋ`` term of eq. 17's null-space part (computed exactly).
        arm_damping: ``u_N,arm = −arm_damping · θ̇_arm`` [1/s]; the paper: 0.
        damping_threshold: Relative singular-value threshold of the damped pseudo-inverse.
        disturbance_observer: Bandwidth ``K_O`` [1/s] of the disturbance observer
            (:class:`~mobman_pin.control.observer.DisturbanceObserver`); ``None``: off (the paper).
        friction_observer: ``K_C`` [1/s]: the observer also learns each joint's Coulomb
            friction online (:class:`~mobman_pin.control.observer.FrictionObserver`); ``None``: off.
        friction_velocity: ``v_ε`` [rad/s] of that observer's smooth sign.
    """

    weighting: Weighting = setting(
        Weighting.INERTIA,
        "weighting",
        Choice(Weighting),
        "pseudo-inverse weighting of eq. 13: identity (J#), inertia (Q = M), paper (Q = ML⁻²), "
        "torque (Q = ML⁻²M)",
        flag="--weighting",
    )
    law: ControlLaw = setting(
        ControlLaw.EQ17,
        "control_law",
        Choice(ControlLaw),
        "control law: the paper's eq. 17, or τ = M[J̄(u_T − J̇ż) + N̄u_N] + C + G",
        flag="--law",
    )
    jbar_dot: bool = setting(True, "jbar_dot", Boolean(), "include J̄̇Ẋ in eq. 17's null-space part")
    arm_damping: float = setting(0.0, "arm_damping", NonNegative("1/s"), "null-space damping of the arm")
    damping_threshold: float = setting(
        DEFAULT_DAMPING_THRESHOLD,
        "damping_threshold",
        Positive(),
        "relative singular-value threshold of the damped pseudo-inverse",
    )
    disturbance_observer: float | None = setting(
        None,
        "disturbance_observer",
        Optional(Positive("1/s")),
        "bandwidth of the disturbance observer that compensates unknown loads (none: off)",
    )
    friction_observer: float | None = setting(
        None,
        "friction_observer",
        Optional(Positive("1/s")),
        "rate at which the disturbance observer learns each joint's Coulomb friction (none: off)",
    )
    friction_velocity: float = setting(
        1e-3, "friction_velocity", Positive("rad/s"), "the friction observer's sign: ż / max(|ż|, this)"
    )

    def check(self) -> None:
        if self.friction_observer is not None and self.disturbance_observer is None:
            raise ConfigError(
                "friction_observer needs the disturbance observer (set disturbance_observer, e.g. 50 [1/s])"
            )


@dataclass(frozen=True)
class LimitsConfig(Settings):
    """Torque limits and the hard mechanism that enforces them.

    Attributes:
        mechanism: ``None`` (the paper: unbounded), ``qp`` or ``scale``
            (:class:`~mobman_pin.control.limits.LimitMechanism`; ``"none"`` is read as ``None``).
        tau_limits: ``None`` (the URDF's), one number for every joint, or one per joint [N·m].
            They are also ``L`` of eq. 10.
        fallback: When no torque meets every limit (:class:`~mobman_pin.control.limits.Fallback`):
            ``relax``, ``raise`` or ``clip``; ``None``: ``relax`` under ``qp``, ``raise`` under
            ``scale``.
        position_limits: Hold the URDF's joint ranges (``qp``; viability bounds).
        velocity_limits: Hold the URDF's joint velocity limits (``qp``).
        self_collision: Keep the arm off base, torso and head (``qp``; ``None``: where the robot
            has the collision geometry and pairs for it).
        collision_margin: Distance the arm keeps from base, torso and head beyond PAL's padding [m].
        qp_solver: Solver of the ``qp`` mechanism: ``quadprog`` or ``proxsuite``.
        traction_limit: The friction coefficient the controller may ask of the floor (``None``:
            unlimited, the paper). Enforced by the ``qp`` mechanism on the ideal model's ground
            forces (:class:`~mobman_pin.control.limits.TractionConstraint`).
        traction_min_load: Lift-off margin of the traction limits: every support keeps a normal
            force of at least this fraction of the robot's weight shared by its supports.
        torque_rate_limit: How fast each drive may change its torque [N·m/s], one number for
            every actuated joint or one per joint (``inf``: none); ``None``: the robot's own
            (:attr:`~mobman_pin.model.robot.MobileManipulator.torque_rate_limits`: Franka's
            1000 N·m/s on a mounted Panda, none on the others). Held by the ``qp`` mechanism
            (:class:`~mobman_pin.control.constraint_stack.TorqueRateLimit`).
    """

    mechanism: LimitMechanism | None = setting(
        None,
        "limits",
        Optional(Choice(LimitMechanism)),
        "hard torque-limit mechanism (none: the paper's, torques unbounded)",
        flag="--limits",
    )
    tau_limits: float | tuple[float, ...] | None = setting(
        None,
        "tau_limits",
        Optional(Limits("N·m")),
        "torque limits: one for every joint, or one per joint (none: the URDF's)",
        flag="--tau-limit",
    )
    fallback: Fallback | None = setting(
        None,
        "limits_fallback",
        Optional(Choice(Fallback)),
        "when no torque meets every limit: relax (qp: the lowest priorities give way), raise or clip "
        "(none: relax under qp, raise under scale)",
    )
    qp_solver: QPSolver = setting(QPSolver.QUADPROG, "qp_solver", Choice(QPSolver), "solver of limits='qp'")
    traction_limit: float | None = setting(
        None,
        "traction_limit",
        Optional(Positive()),
        "friction coefficient the controller may ask of the floor (needs limits='qp'; none: unlimited)",
        flag="--traction-limit",
    )
    traction_min_load: float = setting(
        0.1,
        "traction_min_load",
        Fraction(),
        "lift-off margin: each support keeps this fraction of its share of the weight",
    )

    torque_rate_limit: float | tuple[float, ...] | None = setting(
        None,
        "torque_rate_limit",
        Optional(Limits("N·m/s", unbounded=True)),
        "how fast each drive may change its torque (qp; inf: no limit; none: the robot's own)",
    )
    position_limits: bool = setting(True, "position_limits", Boolean(), "hold the URDF's joint ranges (qp)")
    velocity_limits: bool = setting(
        True, "velocity_limits", Boolean(), "hold the URDF's velocity limits (qp)"
    )
    self_collision: bool | None = setting(
        None,
        "self_collision",
        Optional(Boolean()),
        "keep the arm off base, torso and head (qp; none: where the robot has the geometry for it)",
    )
    collision_margin: float = setting(
        0.01, "collision_margin", NonNegative("m"), "distance kept beyond the links' padding (self_collision)"
    )

    def check(self) -> None:
        if self.traction_limit is not None:
            require_qp("traction_limit", self.mechanism)
        if self.fallback is Fallback.RELAX:
            require_qp("limits_fallback='relax'", self.mechanism)
        rate = self.torque_rate_limit
        if rate is not None and any(math.isfinite(r) for r in (rate if isinstance(rate, tuple) else (rate,))):
            require_qp("torque_rate_limit", self.mechanism)


_MUJOCO = ("plant", PlantKind.MUJOCO)


@dataclass(frozen=True)
class PlantConfig(Settings):
    """What is simulated when :func:`mobman_pin.simulate` is given no plant object, and how the
    MuJoCo model is made (:mod:`mobman_pin.sim.mjcf`).

    Attributes:
        kind: :class:`PlantKind`: ``ideal`` or ``mujoco``.
        substeps: RK4 steps of the ideal plant per control period.
        ground_friction: μ of the tyre-floor contact (MuJoCo plant).
        timestep: MuJoCo's timestep [s] (a whole fraction of the control period).
        integrator: MuJoCo's integrator (:class:`MujocoIntegrator`).
        tyre: The tyres' contact geometry (:class:`TyreShape`).
        cone: MuJoCo's friction cone (:class:`FrictionCone`; pyramidal cones tip the robot over
            within 1 ms at μ = 100).
        timeconst: Time constant of the contacts [s] (:data:`CONTACT_TIMECONST`).
        rollers: Rollers on each mecanum wheel of the MuJoCo model (:mod:`mobman_pin.sim.mjcf`).
        payload: What the plant carries at the end effector [kg]; ``None``: the robot's
            ``payload`` (what the controller is told).
        mass_scale: Factor on every link's mass and inertia of the plant's model (the payload
            is not a link).
        viscous_friction, coulomb_friction: Joint friction in the plant, ``τ_f = −b ż − c
            sgn(ż)`` on every joint (wheels and arm) [N·m·s/rad, N·m].
        noise_q, noise_dz: Standard deviations of Gaussian noise on the measured joint angles
            and rates (the platform pose is measured exactly) [rad, rad/s].
        delay: The measurement the controller gets is this many control periods old.
        noise_seed: Seed of the noise.

    The friction, noise and delay are the plant's perturbations (:mod:`mobman_pin.sim.perturbations`);
    ``payload`` and ``mass_scale`` a model that is off (:func:`~mobman_pin.sim.assembly.plant_robot`).
    """

    @property
    def perturbed(self) -> bool:
        """Whether friction, noise or delay act between the controller and the plant."""
        return bool(
            self.viscous_friction or self.coulomb_friction or self.noise_q or self.noise_dz or self.delay
        )

    kind: PlantKind = setting(
        PlantKind.IDEAL,
        "plant",
        Choice(PlantKind),
        "what the torques act on: the ideal model (wheels never slip) or MuJoCo (real ground)",
        flag="--plant",
    )
    substeps: int = setting(1, "plant_substeps", Integer(1, 1000), "RK4 steps of the ideal plant per period")
    payload: float | None = setting(
        None,
        "plant_payload",
        Optional(NonNegative("kg")),
        "mass the plant carries at the end effector (none: the payload the controller is told)",
    )
    mass_scale: float = setting(
        1.0, "plant_mass_scale", Positive(), "factor on every link's mass and inertia in the plant"
    )
    viscous_friction: float = setting(
        0.0,
        "plant_viscous_friction",
        NonNegative("N·m·s/rad"),
        "viscous friction of every joint in the plant",
    )
    coulomb_friction: float = setting(
        0.0, "plant_coulomb_friction", NonNegative("N·m"), "Coulomb friction of every joint in the plant"
    )
    noise_q: float = setting(
        0.0, "encoder_noise_q", NonNegative("rad"), "standard deviation of the measured joint angles' noise"
    )
    noise_dz: float = setting(
        0.0, "encoder_noise_dz", NonNegative("rad/s"), "standard deviation of the measured joint rates' noise"
    )
    delay: int = setting(
        0, "measurement_delay", Integer(0, 100), "control periods between a measurement and its use"
    )
    noise_seed: int = setting(0, "noise_seed", Integer(0), "seed of the measurement noise")
    ground_friction: float = setting(
        1.0,
        "ground_friction",
        Positive(),
        "friction coefficient of the tyre-floor contact (MuJoCo plant)",
        flag="--ground-friction",
        only=_MUJOCO,
    )
    timestep: float = setting(1e-3, "mujoco_timestep", Positive("s"), "MuJoCo's timestep", only=_MUJOCO)
    integrator: MujocoIntegrator = setting(
        MujocoIntegrator.IMPLICITFAST, "mujoco_integrator", Choice(MujocoIntegrator), "MuJoCo's integrator",
        only=_MUJOCO,
    )  # fmt: skip
    tyre: TyreShape = setting(
        TyreShape.SPHERE, "mujoco_tyre", Choice(TyreShape), "the tyres' contact geometry", only=_MUJOCO
    )
    cone: FrictionCone = setting(
        FrictionCone.ELLIPTIC, "mujoco_cone", Choice(FrictionCone), "MuJoCo's friction cone", only=_MUJOCO
    )
    timeconst: float = setting(
        CONTACT_TIMECONST, "mujoco_timeconst", Positive("s"), "time constant of the contacts", only=_MUJOCO
    )
    rollers: int = setting(
        16, "mujoco_rollers", Integer(4, 64), "rollers on each mecanum wheel (MuJoCo plant)", only=_MUJOCO
    )


@dataclass(frozen=True)
class ObstacleList(Check):
    """Obstacles: a list of :class:`~mobman_pin.model.world.Box`, ``Cylinder``, ``Sphere`` (or
    their dicts), or a scene file's path (:func:`~mobman_pin.model.world.load_scene`)."""

    what = "a list of Box, Cylinder and Sphere, or a scene file (.json, .yaml)"

    def __call__(self, value, name):
        return obstacles_of(value, name)


@dataclass(frozen=True)
class WorldConfig(Settings):
    """The world around the robot.

    Attributes:
        obstacles: Static obstacles (:mod:`mobman_pin.model.world`) the robot keeps clear of
            under ``qp`` (world collision, ``collision_margin``), drawn in the figures and the
            animation, and added to the MuJoCo plant.
    """

    obstacles: tuple[Obstacle, ...] = setting(
        (), "obstacles", ObstacleList(), "static obstacles: a scene file (.json, .yaml)", flag="--scene"
    )

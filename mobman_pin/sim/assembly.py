"""The composition root: a scenario becomes a robot, its torque limits, its initial state and a
controller assembled from parts — here, and nowhere else.

The control layer never sees a :class:`~mobman_pin.sim.scenario.Scenario`: each part is built
from the config it needs and passed to :class:`~mobman_pin.control.controller.Controller`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..control.bases import platform_controller
from ..control.bases import traction_constraint as _traction
from ..control.constraint_stack import JointPositionLimit, JointVelocityLimit, TorqueRateLimit
from ..control.controller import Controller
from ..control.fuzzy import FuzzyTaskController
from ..control.limits import LimitMechanism, make_limiter
from ..control.observer import DisturbanceObserver, FrictionObserver
from ..control.task_space import PrioritizedLaw
from ..control.traction import MecanumTractionConstraint, TractionConstraint
from ..control.world_collision import collision_limit, start_clearance
from ..errors import ConfigError
from ..model.registry import default_arm, load_robot
from ..model.robot import MobileManipulator
from ..model.source import SourceKind
from ..validation import require_methods
from .scenario import Scenario

__all__ = [
    "PARTS",
    "build_controller",
    "constraint_stack",
    "initial_state",
    "per_actuator",
    "plant_robot",
    "scenario_robot",
    "torque_limits",
    "torque_rate_limits",
    "traction_constraint",
]

#: Names of the parts :func:`build_controller` accepts as keyword arguments.
PARTS: tuple[str, ...] = ("reference", "task_controller", "platform_controller", "law", "limiter", "observer")
#: Each part's protocol (:mod:`mobman_pin.control.parts`): its methods, and a signature for messages.
_PROTOCOLS: dict[str, tuple[tuple[str, ...], str]] = {
    "reference": (
        ("task_at", "task", "platform", "platform_path"),
        "task_at(t), task(t), platform(t), platform_path(t)",
    ),
    "task_controller": (("feedback",), "feedback(e, de)"),
    "platform_controller": (("command",), "command(pose, wheel_rates, ref)"),
    "law": (("terms",), "terms(robot, q, dz, ct, Minv)"),
    "limiter": (("limit",), "limit(step) (or None: no limits)"),
    "observer": (
        ("initial_state", "update", "compensate", "remember"),
        "initial_state(h), update(state, step), compensate(step, d), remember(state, tau) (or None)",
    ),
}


def _check_scenario(scenario: Any, who: str) -> Scenario:
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            f"{who}() takes a Scenario (see mobman_pin.paper_scenario), got {type(scenario).__name__}"
        )
    return scenario


def scenario_robot(scenario: Scenario, robot: MobileManipulator | None = None) -> MobileManipulator:
    """The robot of a run: ``robot`` if given (used as it is), else the registry's robot the
    scenario names, with the scenario's payload and wheel armature (loaded once per process)."""
    _check_scenario(scenario, "scenario_robot")
    if robot is not None:
        if not isinstance(robot, MobileManipulator):
            raise ConfigError(f"robot must be a MobileManipulator, got {type(robot).__name__}")
        return robot
    rc = scenario.robot
    return load_robot(rc.name, payload=rc.payload, wheel_armature=rc.wheel_armature)


def plant_robot(scenario: Scenario, robot: MobileManipulator | None = None) -> MobileManipulator:
    """The robot the plant simulates: the controller's (:func:`scenario_robot`) unless the scenario
    puts a model error in (``plant_payload``, ``plant_mass_scale``): then the same robot with every
    link's mass and inertia × ``plant_mass_scale`` and ``plant_payload`` [kg] at the end effector.

    Raises:
        ConfigError: For a robot given in code whose plant would carry less than the controller
            is told (its payload cannot be taken out of its inertias).
    """
    pc, told = scenario.plant, scenario.robot.payload
    carried = told if pc.payload is None else pc.payload
    own = scenario_robot(scenario, robot)
    if carried == told and pc.mass_scale == 1.0:
        return own
    if robot is None:
        rc = scenario.robot
        bare = load_robot(rc.name, wheel_armature=rc.wheel_armature)
        out = bare.with_mass_scale(pc.mass_scale)
        return out.with_payload(carried) if carried else out
    if carried < told:
        raise ConfigError(
            f"plant_payload={carried:g} kg is less than the payload the controller is told ({told:g} kg): "
            "with a robot given in code, the plant can only carry more"
        )
    out = own.with_mass_scale(pc.mass_scale)
    return out.with_payload(carried - told) if carried > told else out


def torque_limits(scenario: Scenario, robot: MobileManipulator | None = None) -> np.ndarray:
    """The torque limits (n_act,) [N·m] of a run: the scenario's (one number or one per actuated
    joint), or the URDF's.

    Raises:
        ConfigError: If the scenario gives a number of limits other than one or h, or the URDF's
            limits are missing (zero or infinite).
    """
    robot = scenario_robot(_check_scenario(scenario, "torque_limits"), robot)
    given = scenario.limits.tau_limits
    if given is None:
        lim = robot.tau_limits
        if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise ConfigError(
                f"the URDF of {robot.name!r} gives no usable effort limits ({lim.tolist()} N·m); "
                "set tau_limits"
            )
        return lim
    return per_actuator(given, robot, "tau_limits")


def per_actuator(given: float | tuple[float, ...], robot: MobileManipulator, name: str) -> np.ndarray:
    """A scenario's setting of one number or one per actuated joint, as (n_act,); ConfigError for
    another count (the message names the setting ``name`` and the joints)."""
    if isinstance(given, float):
        return np.full(robot.n_act, given)
    if len(given) != robot.n_act:
        raise ConfigError(
            f"{name} must be one number or {robot.n_act} numbers (one per joint "
            f"{list(robot.actuator_names)}), got {len(given)}"
        )
    return np.array(given, dtype=float)


#: The largest Coulomb friction the friction observer may find, as a share of each joint's
#: torque limit (TIAGo's wrists: 1 N·m of 2.5-3 N·m in issue 33's model).
MAX_FRICTION_SHARE = 0.5


def _observer(c, robot: MobileManipulator, lim: np.ndarray) -> DisturbanceObserver | None:
    """The scenario's disturbance observer: none, the plain one, or with its friction learnt."""
    if c.disturbance_observer is None:
        return None
    if c.friction_observer is None:
        return DisturbanceObserver(c.disturbance_observer)
    joints = robot.q_index >= 0  # (a holonomic base's twist is no joint's rate)
    c_max = MAX_FRICTION_SHARE * robot.generalized_limits(lim)
    return FrictionObserver(c.disturbance_observer, c.friction_observer, c.friction_velocity, joints, c_max)


def torque_rate_limits(scenario: Scenario, robot: MobileManipulator | None = None) -> np.ndarray:
    """How fast each drive may change its torque in a run (n_act,) [N·m/s] (``inf``: no limit):
    the scenario's ``torque_rate_limit`` (one number or one per actuated joint), or the robot's own.

    Raises:
        ConfigError: If the scenario gives a number of limits other than one or n_act.
    """
    robot = scenario_robot(_check_scenario(scenario, "torque_rate_limits"), robot)
    given = scenario.limits.torque_rate_limit
    if given is None:
        return robot.torque_rate_limits.copy()
    return per_actuator(given, robot, "torque_rate_limit")


def initial_state(
    scenario: Scenario, robot: MobileManipulator | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(q, ż)`` at t = 0: the scenario's pose and arm angles (or the robot's default), wheels at 0, at rest.

    Raises:
        ConfigError: If the number of arm angles does not fit the robot.
    """
    robot = scenario_robot(_check_scenario(scenario, "initial_state"), robot)
    arm = scenario.robot.initial_arm
    if arm is None:
        src = robot.source
        name = src.name if src is not None and src.kind is SourceKind.REGISTRY else scenario.robot.name
        arm = default_arm(name, robot)
    if len(arm) != robot.n_arm:
        raise ConfigError(
            f"initial_arm must have {robot.n_arm} angles for the robot {robot.name!r} "
            f"(joints {list(robot.arm_joints)}), got {len(arm)}"
        )
    q = np.concatenate([scenario.robot.initial_pose, np.zeros(robot.n_wheels), arm])
    return q, np.zeros(robot.h)


def traction_constraint(
    scenario: Scenario, robot: MobileManipulator | None = None
) -> TractionConstraint | MecanumTractionConstraint | None:
    """The traction limits of a scenario on its robot (``None`` without ``traction_limit``).

    The lift-off margin ``N_min`` is ``traction_min_load`` × the robot's weight / its number of
    supports (wheels and casters).
    """
    lc = scenario.limits
    if lc.traction_limit is None:
        return None
    return _traction(scenario_robot(scenario, robot), lc.traction_limit, lc.traction_min_load)


def constraint_stack(scenario: Scenario, robot: MobileManipulator | None = None) -> tuple:
    """The limits of the ``qp`` mechanism beyond the torque box and traction, as the scenario
    asks for them: the drives' torque rates (``torque_rate_limit``), the URDF's joint ranges
    (``position_limits``), its velocity limits (``velocity_limits``) and self-collision
    (``self_collision``, ``collision_margin``); ``()`` under another mechanism."""
    lc = scenario.limits
    if lc.mechanism is not LimitMechanism.QP:
        return ()
    robot = scenario_robot(scenario, robot)
    out: list = []
    rates = torque_rate_limits(scenario, robot)
    if np.isfinite(rates).any():
        out.append(TorqueRateLimit(rates, torque_limits(scenario, robot), scenario.dt, robot.actuator_names))
    if lc.position_limits:
        lower, upper = robot.position_limits
        if np.isfinite(lower).any() or np.isfinite(upper).any():
            glim = robot.generalized_limits(torque_limits(scenario, robot))
            out.append(
                JointPositionLimit(lower, upper, glim, scenario.dt, robot.velocity_names, robot.q_index)
            )
    if lc.velocity_limits and np.isfinite(robot.velocity_limits).any():
        out.append(JointVelocityLimit(robot.velocity_limits, scenario.dt, robot.joint_rate_map))
    obstacles = scenario.world.obstacles
    own = lc.self_collision is not False
    limit = collision_limit(robot, lc.collision_margin, obstacles, self_collision=own)
    if lc.self_collision and (limit is None or "min_self_distance" not in limit.groups):
        raise ConfigError(
            f"self_collision=True needs collision geometry and pairs for {robot.name!r} "
            "(TIAGo: PAL's pairs and padding; a robot of the user's: derived from its collision "
            "geometry; the paper's: none, its arm is planar); set self_collision=False"
        )
    if limit is not None:
        out.append(limit)
    _check_limits_hold_at_start(scenario, robot, limit)
    return tuple(out)


def _check_limits_hold_at_start(scenario: Scenario, robot: MobileManipulator, limit) -> None:
    """ConfigError if a limit of the ``qp`` mechanism is already broken at t = 0 (a joint outside
    its range, two bodies closer than the distance kept): no torque could hold it, and its
    relaxation would break the limits below it (issue 33: a self-collision margin broken at the
    start drove the joints to 34× their velocity limits)."""
    lc = scenario.limits
    q, _ = initial_state(scenario, robot)
    if lc.position_limits:
        lower, upper = robot.position_limits
        pos = q[robot.q_index]
        bad = np.flatnonzero((pos < lower - 1e-12) | (pos > upper + 1e-12))
        if bad.size:
            k = int(bad[0])
            raise ConfigError(
                f"{robot.velocity_names[k]} starts at {pos[k]:.6g}, outside its range "
                f"[{lower[k]:.6g}, {upper[k]:.6g}]: move the start pose (initial_arm) or set "
                "position_limits=False"
            )
    if limit is None:
        return
    d = limit.distances(q)
    _, _, dmin = limit.pair_table
    for k in np.flatnonzero(d < dmin - 1e-9):
        pair = limit.pairs[int(k)]
        if limit.groups[limit.pair_groups[k]] != "min_self_distance":
            continue  # inside an obstacle: start_clearance says so
        a, b = limit.bodies[pair.arm].name, limit.bodies[pair.body].name
        raise ConfigError(
            f"self-collision is broken at the start: {a} is {d[k] * 1e3:.3g} mm from {b}, the distance "
            f"kept is {dmin[k] * 1e3:.3g} mm (padding + collision_margin); lower collision_margin, "
            "move the start pose or set self_collision=False"
        )


def _check_task(scenario: Scenario, robot: MobileManipulator) -> None:
    """ConfigError unless the robot's end effector can move in every task direction at the start."""
    m = scenario.trajectory.task_dim
    q, dz = initial_state(scenario, robot)
    J = robot.dynamics(q, dz, m).J
    rank = np.linalg.matrix_rank(J, tol=1e-9 * max(1.0, float(np.abs(J).max())))
    if rank < m:
        raise ConfigError(
            f"the task has {m} dimensions but {robot.name!r} can move its end effector in {rank} of them "
            "at the start (the task Jacobian's rank); a planar arm cannot follow ee_z0 or ee_orientation"
        )


def _check_start_clear(scenario: Scenario, robot: MobileManipulator) -> None:
    """ConfigError if the robot starts inside one of the scenario's obstacles."""
    obstacles = scenario.world.obstacles
    if obstacles:
        limit = collision_limit(robot, 0.0, obstacles, self_collision=False)
        start_clearance(limit, initial_state(scenario, robot)[0], obstacles)


def _check_heading(scenario: Scenario, robot: MobileManipulator, parts: dict) -> None:
    """ConfigError if the scenario asks a differential drive to hold a heading off its line."""
    tr = scenario.trajectory
    heading = getattr(tr, "platform_heading", None)  # (waypoints head along their path)
    if robot.geometry.any_heading or heading is None or "platform_controller" in parts:
        return
    if abs(math.remainder(tr.platform_heading - tr.path_direction, 2 * math.pi)) > 1e-12:
        raise ConfigError(
            f"platform_heading={tr.platform_heading:g} rad differs from path_direction="
            f"{tr.path_direction:g} rad: {robot.name!r} is a differential drive and cannot drive "
            "sideways (leave platform_heading unset)"
        )


def build_controller(scenario: Scenario, robot: MobileManipulator | None = None, **parts: Any) -> Controller:
    """The controller of a scenario, assembled from its parts; any part can be given instead.

    Default parts: ``reference`` = the scenario's trajectory (eq. 23); ``task_controller`` = the
    fuzzy controller per axis (Sec. 3.1); ``platform_controller`` = backstepping (eqs. 20-22);
    ``law`` = :class:`~mobman_pin.control.task_space.PrioritizedLaw` with the scenario's weighting
    and law; ``limiter`` = the scenario's hard-limit mechanism, or ``None``. The protocols are in
    :mod:`mobman_pin.control.parts`.

    Args:
        scenario: The scenario (:func:`mobman_pin.paper_scenario`).
        robot: The robot (default: the one the scenario names).
        **parts: Parts to use instead of the scenario's, by name (:data:`PARTS`), e.g.
            ``task_controller=MyPD()``. ``limiter=None`` switches the limits off.

    Raises:
        ConfigError: For an unknown part name or a scenario that does not fit the robot.
    """
    scenario = _check_scenario(scenario, "build_controller")
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise ConfigError(f"unknown controller part(s) {unknown}; valid names: {', '.join(PARTS)}")
    robot = scenario_robot(scenario, robot)
    lim = torque_limits(scenario, robot)
    _check_task(scenario, robot)
    _check_heading(scenario, robot, parts)
    _check_start_clear(scenario, robot)
    c, lc = scenario.control, scenario.limits
    defaults = {
        "reference": lambda: scenario.trajectory,
        "task_controller": lambda: FuzzyTaskController(
            scenario.fuzzy.scaling, m=scenario.trajectory.task_dim, resolution=scenario.fuzzy.resolution
        ),
        "platform_controller": lambda: platform_controller(robot, scenario.platform, scenario.holonomic),
        "law": lambda: PrioritizedLaw(
            c.law,
            c.weighting,
            robot.generalized_limits(lim),
            jbar_dot=c.jbar_dot,
            damping_threshold=c.damping_threshold,
        ),
        "limiter": lambda: make_limiter(
            lc.mechanism,
            lim,
            weighting=c.weighting,
            fallback=lc.fallback,
            qp_solver=lc.qp_solver,
            joint_names=robot.actuator_names,
            traction=traction_constraint(scenario, robot),
            limits=constraint_stack(scenario, robot),
            actuation=robot.over_actuation,
        ),
        "observer": lambda: _observer(c, robot, lim),
    }
    built = {name: parts[name] if name in parts else make() for name, make in defaults.items()}
    for name, part in built.items():
        if not (name in ("limiter", "observer") and part is None):
            methods, signature = _PROTOCOLS[name]
            require_methods(part, methods, name, signature)
    return Controller(robot, arm_damping=c.arm_damping, task_dim=scenario.trajectory.task_dim, **built)

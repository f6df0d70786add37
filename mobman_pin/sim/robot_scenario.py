"""A task for any robot: :func:`robot_scenario` gives a robot of the user's TIAGo's 3D task, scaled
to its arm, from a start pose the package finds.

The rule (every number TIAGo's, :data:`~mobman_pin.sim.presets.TIAGO_SCENARIO`, times
``ρ = reach / TIAGo's reach``, so that TIAGo gets its own task back):

- **reach**: the length of the arm's chain at zero, the sum of the distances from each arm
  joint's origin to the next and from the last to the hand (:func:`arm_reach`; TIAGo 0.81 m,
  Panda 1.09 m, UR5 1.24 m);
- **start**: the hand :data:`AHEAD` × reach ahead of the arm's first joint, at its height and on
  its side line, the base at the origin heading along x; the arm's angles by inverse kinematics
  (:func:`start_pose`) from :data:`IK_STARTS` seeded starts within the joint ranges, keeping,
  among the solutions within 1e-9 m of the target that keep the self-collision distances, the
  one with the largest smallest singular value of the hand's position Jacobian (the best
  conditioned);
- **path**: the base drives along x at TIAGo's 0.1 m/s, the hand moves along with it and sweeps
  sideways and up and down with TIAGo's periods (8 s, 5 s) and amplitudes × ρ;
- **gains**: the fuzzy task controller's scalings ``e_max``, ``de_max``, ``u_max`` × ρ (lengths,
  at the same time scale); TIAGo's arm damping and disturbance observer.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.redundancy import Weighting
from ..control.world_collision import collision_limit
from ..errors import ConfigError, InfeasibleError
from ..model.robot import MobileManipulator
from ..model.source import SourceKind
from .presets import TIAGO_FUZZY_SCALING, TIAGO_SCENARIO, with_overrides
from .scenario import Scenario, check_names

__all__ = ["AHEAD", "IK_STARTS", "arm_reach", "robot_scenario", "start_pose"]

#: The hand's start ahead of the arm's first joint, in reaches (TIAGo: 0.46 m of 0.81).
AHEAD = 0.55
#: Starts of the inverse kinematics of the start pose.
IK_STARTS = 32
#: The start pose's hand within this of its target [m].
_IK_TOLERANCE = 1e-9


class _ArmKinematics:
    """The hand's position and Jacobian as functions of the arm's angles, the base at the origin
    (one Pinocchio ``Data`` for every evaluation)."""

    def __init__(self, robot: MobileManipulator) -> None:
        self.robot, self.model = robot, robot.model
        self.data = self.model.createData()
        self.joints = [self.model.getJointId(n) for n in robot.arm_joints]
        self.ee = self.model.getFrameId(robot.ee_frame)
        self._idx_v = [self.model.joints[j].idx_v for j in self.joints]
        self._base = np.zeros(3 + robot.n_wheels)

    def _q(self, arm: np.ndarray) -> np.ndarray:
        return self.robot.to_pinocchio(np.concatenate([self._base, arm]))

    def place(self, arm: np.ndarray) -> Any:
        """Every joint's and frame's placement at ``arm`` (the ``Data``)."""
        pin.framesForwardKinematics(self.model, self.data, self._q(arm))
        return self.data

    def jacobian(self, arm: np.ndarray) -> np.ndarray:
        """The hand's position Jacobian (3, n_arm) in world axes."""
        J = pin.computeFrameJacobian(
            self.model, self.data, self._q(arm), self.ee, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return J[:3, self._idx_v]


def arm_reach(robot: MobileManipulator) -> tuple[float, np.ndarray]:
    """The arm's reach [m] (module docstring) and its first joint's position (3,) in the base frame."""
    kin = _ArmKinematics(robot)
    d = kin.place(np.zeros(robot.n_arm))
    pts = [d.oMi[j].translation.copy() for j in kin.joints] + [d.oMf[kin.ee].translation.copy()]
    return float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(pts))), pts[0]


@functools.lru_cache(maxsize=1)
def _tiago_reach() -> float:
    from ..model.registry import load_robot

    return arm_reach(load_robot("tiago"))[0]


def start_pose(
    robot: MobileManipulator, target: np.ndarray, clear: Callable[[np.ndarray], bool] | None = None
) -> tuple[float, ...]:
    """Arm angles putting the hand at ``target`` (3,) [m] with the base at the origin heading
    along x: the best conditioned of the inverse kinematics' solutions (module docstring) for
    which ``clear(arm)`` holds (the self-collision distances kept).

    Raises:
        InfeasibleError: If no start reaches the target within the joint ranges, clear.
    """
    from scipy.optimize import least_squares

    lo, hi = robot.arm_ranges(unbounded=math.pi)
    inner_lo, inner_hi = lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)  # off the stops

    kin = _ArmKinematics(robot)

    def position(theta):
        return kin.place(theta).oMf[kin.ee].translation - target

    jacobian = kin.jacobian

    rng = np.random.default_rng(0)
    best, best_sigma, closest, blocked = None, -1.0, math.inf, 0
    for _ in range(IK_STARTS):
        x0 = rng.uniform(inner_lo, inner_hi)
        sol = least_squares(
            position, x0, jac=jacobian, bounds=(inner_lo, inner_hi), xtol=1e-15, ftol=1e-15, gtol=1e-15
        )
        err = float(np.linalg.norm(sol.fun))
        closest = min(closest, err)
        if err <= _IK_TOLERANCE and clear is not None and not clear(sol.x):
            blocked += 1
        elif err <= _IK_TOLERANCE:
            sigma = float(np.linalg.svd(jacobian(sol.x), compute_uv=False)[-1])
            if sigma > best_sigma:
                best, best_sigma = sol.x, sigma
    if best is None:
        raise InfeasibleError(
            f"no start pose of {robot.name!r} puts the hand at {np.round(target, 3).tolist()} m: "
            f"{IK_STARTS} inverse-kinematics starts within 5 % of the joint ranges' ends, the closest "
            f"{closest:.3g} m away, {blocked} reaching it but not clear of self-collision; give "
            "ee_x0/ee_y0/ee_z0 and initial_arm"
            + (" or a smaller collision_margin (z1 tracks at 0.002 m)" if blocked else "")
        )
    return tuple(float(v) for v in best)


def _clear_of_itself(robot: MobileManipulator, overrides: dict) -> Callable[[np.ndarray], bool] | None:
    """Whether an arm pose keeps the self-collision distances a ``qp`` run would hold (``None``:
    no self-collision for the robot, or ``self_collision=False``)."""
    if overrides.get("self_collision") is False:
        return None
    margin = overrides.get("collision_margin", Scenario().limits.collision_margin)
    limit = collision_limit(robot, float(margin))
    if limit is None:
        return None
    d_min = limit.pair_table[2]
    base = np.zeros(3 + robot.n_wheels)
    return lambda arm: bool((limit.distances(np.concatenate([base, arm])) >= d_min).all())


def _registry_name(robot: MobileManipulator) -> str:
    src = robot.source
    if src is not None and src.kind is SourceKind.REGISTRY:
        return src.name
    if src is not None and src.kind is SourceKind.MOUNT:
        from ..model.mount import registry_name

        return registry_name(robot)
    raise ConfigError(
        f"the robot {robot.name!r} has no registry name: build it with mp.mount or register it "
        "(mp.register_robot), then ask robot_scenario for it"
    )


def robot_scenario(
    robot: MobileManipulator, weighting: Weighting | str = "inertia", **overrides: Any
) -> Scenario:
    """TIAGo's 3D task for ``robot``, scaled to its arm, from a start pose found for it (module
    docstring).

    Args:
        robot: A robot of the registry (``mp.load_robot``) or mounted (``mp.mount``).
        weighting: The weighting of eq. 13.
        **overrides: Any flat name (:data:`~mobman_pin.sim.scenario.FLAT_FIELDS`); the start
            pose is searched for the overridden ``ee_x0`` / ``ee_y0`` / ``ee_z0`` unless
            ``initial_arm`` is given too.

    Raises:
        ConfigError: If the robot has no registry name, or an override is not a flat name.
        InfeasibleError: If no start pose reaches the hand's start.
    """
    if not isinstance(robot, MobileManipulator):
        raise ConfigError(f"robot_scenario takes a MobileManipulator, got {type(robot).__name__}")
    check_names(overrides)
    name = _registry_name(robot)
    reach, root = arm_reach(robot)
    rho = reach / _tiago_reach()
    start = np.array([
        overrides.get("ee_x0", root[0] + AHEAD * reach),
        overrides.get("ee_y0", root[1]),
        overrides.get("ee_z0", root[2]),
    ], dtype=float)  # fmt: skip
    arm = overrides.get("initial_arm") or start_pose(robot, start, _clear_of_itself(robot, overrides))
    preset = {
        **TIAGO_SCENARIO,
        "robot": name,
        "initial_arm": arm,
        "ee_x0": float(start[0]),
        "ee_y0": float(start[1]),
        "ee_z0": float(start[2]),
        "ee_amplitude": TIAGO_SCENARIO["ee_amplitude"] * rho,
        "ee_z_amplitude": TIAGO_SCENARIO["ee_z_amplitude"] * rho,
        "fuzzy_e_max": TIAGO_FUZZY_SCALING.e_max * rho,
        "fuzzy_de_max": TIAGO_FUZZY_SCALING.de_max * rho,
        "fuzzy_u_max": TIAGO_FUZZY_SCALING.u_max * rho,
    }
    return Scenario().replace(weighting=weighting, **with_overrides(preset, overrides))

"""Ready-made scenarios: the paper's Sec. 4 (:func:`paper_scenario`) and TIAGo's 3D hand path
(:func:`tiago_scenario`), each a :class:`~mobman_pin.sim.scenario.Scenario` with any parameter
overridden by its flat name."""

from __future__ import annotations

import math
from typing import Any

from ..control.fuzzy import FuzzyScaling
from ..control.redundancy import Weighting
from ..model.registry import TIAGO_INITIAL_ARM, TIAGO_PRO_TABLE_ARM
from ..validation import as_bool
from .configs import PAPER_FUZZY_SCALING
from .scenario import FLAT_FIELDS, Scenario, check_names

__all__ = [
    "PAPER_FUZZY_SCALING",
    "ROBOT_SCENARIOS",
    "TIAGO_FUZZY_SCALING",
    "TIAGO_HAND_ORIENTATION",
    "TIAGO_HAND_START",
    "TIAGO_PRO_HAND_START",
    "TIAGO_PRO_SCENARIO",
    "TIAGO_SCENARIO",
    "TIAGO_TABLE_ARM",
    "paper_scenario",
    "tiago_pro_scenario",
    "tiago_scenario",
]


def with_overrides(preset: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A preset's settings under the user's; with a ``trajectory`` of the user's, without the
    preset's numbers of its own trajectory."""
    if "trajectory" in overrides:
        preset = {k: v for k, v in preset.items() if FLAT_FIELDS.get(k, (None,))[0] != "trajectory"}
    return {**preset, **overrides}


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
    check_names(overrides)
    return Scenario().replace(weighting=weighting, **overrides)


#: TIAGo's arm at the start of :func:`tiago_scenario` [rad]: its registry default
#: (:data:`~mobman_pin.model.registry.TIAGO_INITIAL_ARM`, the hand at table height ahead of the base).
TIAGO_TABLE_ARM = TIAGO_INITIAL_ARM
#: The hand's start position in the base frame [m] with :data:`TIAGO_TABLE_ARM`.
TIAGO_HAND_START = (0.55, -0.15, 0.72)
#: The orientation of TIAGo's hand with :data:`TIAGO_TABLE_ARM`, heading 0 (a rotation vector [rad]).
TIAGO_HAND_ORIENTATION = (1.0608, -0.9327, 1.5682)

#: TIAGo's fuzzy scalings (this package's choice for its 39-3 N·m joints): e_max [m], de_max [m/s],
#: u_max [m/s²]; small-signal gains k_p = 90 1/s², k_d = 22.5 1/s.
TIAGO_FUZZY_SCALING = FuzzyScaling(e_max=0.05, de_max=0.2, u_max=3.0)

#: ``K_O`` of TIAGo's disturbance observer [1/s] (a 20 ms time constant; docs/robustness.md).
TIAGO_OBSERVER_BANDWIDTH = 50.0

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
    "disturbance_observer": TIAGO_OBSERVER_BANDWIDTH,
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
    4-dimensional self-motion (the paper's 0 would leave it free); a disturbance observer
    (``disturbance_observer`` = :data:`TIAGO_OBSERVER_BANDWIDTH`) finds and compensates what the
    model does not know, e.g. an object in the hand (``plant_payload``). All choices of this package.

    Args:
        weighting: The weighting of eq. 13.
        orientation: Also hold the hand's start orientation (a 6D pose task, m = 6).
        **overrides: Any flat name (:data:`FLAT_FIELDS`), as for :func:`paper_scenario`.
    """
    check_names(overrides)
    base = dict(TIAGO_SCENARIO)
    if as_bool(orientation, "orientation"):
        base["ee_orientation"] = TIAGO_HAND_ORIENTATION
    return Scenario().replace(weighting=weighting, **with_overrides(base, overrides))


#: TIAGo Pro's hand at the start of :func:`tiago_pro_scenario`, in the base frame [m]: with
#: :data:`~mobman_pin.model.registry.TIAGO_PRO_TABLE_ARM` and the torso at 0.15 m (tests/test_mecanum.py).
TIAGO_PRO_HAND_START = (0.6, -0.3, 0.75)

TIAGO_PRO_SCENARIO: dict[str, Any] = {
    **TIAGO_SCENARIO,  # TIAGo's speeds, sweeps, fuzzy scalings, damping and observer
    "robot": "tiago_pro",
    "duration": 10.0,
    "initial_arm": TIAGO_PRO_TABLE_ARM,
    "path_direction": math.pi / 2,
    "platform_heading": 0.0,
    "ee_x0": TIAGO_PRO_HAND_START[0],
    "ee_y0": TIAGO_PRO_HAND_START[1],
    "ee_z0": TIAGO_PRO_HAND_START[2],
}
"""Every parameter of :func:`tiago_pro_scenario` that differs from the paper scenario's, by flat name."""


def tiago_pro_scenario(weighting: Weighting | str = "inertia", **overrides: Any) -> Scenario:
    """TIAGo Pro driving **sideways**: its mecanum base moves 1 m along its own y axis in 10 s
    (0.1 m/s, heading held at 0), while the hand, at table height 0.6 m ahead of the base and
    0.3 m to its right, moves along with it, sweeps ±0.1 m towards and away from the base (period
    8 s) and ±0.1 m up and down (period 5 s): ``x_d = 0.6 − 0.1 sin(2π t/8)``,
    ``y_d = −0.3 + 0.1 t``, ``z_d = 0.75 + 0.1 sin(2π t/5)`` [m].

    The platform controller is the holonomic one (:class:`~mobman_pin.control.holonomic.
    HolonomicController`); the torque limits are the URDF's (6 N·m on each wheel, 43 … 26 N·m on
    the arm); the fuzzy scalings, the arm's damping and the disturbance observer are TIAGo's
    (:func:`tiago_scenario`). All choices of this package.

    Args:
        weighting: The weighting of eq. 13.
        **overrides: Any flat name (:data:`FLAT_FIELDS`), as for :func:`paper_scenario`.
    """
    check_names(overrides)
    return Scenario().replace(weighting=weighting, **with_overrides(TIAGO_PRO_SCENARIO, overrides))


#: A registered robot's own scenario (the CLI's ``--robot`` starts from it; other robots: the paper's).
ROBOT_SCENARIOS = {"tiago": tiago_scenario, "tiago_pro": tiago_pro_scenario}

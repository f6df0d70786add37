"""Scenarios: every parameter of one simulation, as a frozen, picklable dataclass.

:func:`paper_scenario` gives the simulation of the paper's Sec. 4; any field can be
overridden by name. The paper states the trajectory (eq. 23), the initial pose, the
duration and the robot; it does not state the controller gains, the fuzzy scalings, the
control period or the integrator — those are this package's documented choices
(``docs/reproduction.md``), exposed here.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any

from ._validation import choice, positive
from .control.backstepping import BacksteppingGains
from .control.fuzzy import DEFAULT_RESOLUTION, FuzzyScaling
from .control.task_space import CONTROL_LAWS
from .errors import ConfigError
from .redundancy import DEFAULT_DAMPING_THRESHOLD, WEIGHTINGS
from .trajectory import PaperTrajectory

__all__ = ["LIMIT_MECHANISMS", "ROBOTS", "Scenario", "paper_scenario"]

#: Fuzzy scalings of the paper scenario: chosen so that the paper's claim (b) — initial torques of
#: about 32 and 15 N·m on joints 1 and 2 with the inertia weighting — holds approximately
#: (measured 32.6 and 13.5 N·m; docs/reproduction.md). e_max [m], de_max [m/s], u_max [m/s²].
PAPER_FUZZY_SCALING = FuzzyScaling(e_max=0.4, de_max=1.0, u_max=72.5)

#: The paper's initial arm angles (θ_1, θ_2) [rad] (Sec. 4).
PAPER_INITIAL_ARM = (math.pi / 4, -math.pi / 2)

#: Robots a scenario can name (they are loaded by name in each process, so scenarios pickle).
ROBOTS: tuple[str, ...] = ("paper", "tiago")
#: Torque-limit mechanisms: ``None`` (the paper: none), ``"qp"`` or ``"scale"``.
LIMIT_MECHANISMS: tuple[str | None, ...] = (None, "qp", "scale")


@dataclass(frozen=True)
class Scenario:
    """All the parameters of one closed-loop simulation.

    Attributes:
        robot: ``"paper"`` (Table 2) or ``"tiago"``.
        weighting: Pseudo-inverse weighting of eq. 13: ``identity``, ``inertia``, ``paper``, ``torque``.
        control_law: ``"eq17"`` (the paper's eq. 17) or ``"acceleration"`` (τ = M z̈* + C + G).
        jbar_dot: Include the ``J̄̇ Ẋ`` term of eq. 17's null-space part (computed exactly).
        duration: Simulated time [s] (paper: 20).
        dt: Control period [s]; the controller runs at ``1/dt`` with zero-order hold (1 kHz).
        plant_substeps: RK4 steps of the plant per control period.
        tau_limits: Torque limits [N·m]: ``None`` (the URDF's, 10 N·m), a number for all
            joints, or one per joint (h,). They define ``L`` of eq. 10.
        limits: Torque-limit mechanism: ``None``, ``"qp"`` or ``"scale"`` (hard limits,
            :mod:`mobman_pin.limits`).
        limits_fallback: What ``scale`` does when the bias forces alone exceed a limit:
            ``"raise"`` (stop with InfeasibleError) or ``"clip"`` (saturate).
        k1, k2, k3, K_pv, K_pw: Backstepping gains of eqs. 20 and 22 [1/s, 1/m², 1/m, 1/s, 1/s].
        fuzzy_e_max: Position-error scaling of the fuzzy controller [m].
        fuzzy_de_max: Velocity-error scaling [m/s].
        fuzzy_u_max: Output scaling [m/s²].
        fuzzy_resolution: Nodes per axis of the compiled fuzzy lookup table.
        arm_damping: Null-space command of the arm joints, ``u_N,arm = −arm_damping · θ̇_arm``
            [1/s]; the paper sets the arm's null-space inputs to zero (0).
        damping_threshold: Relative singular-value threshold of the damped pseudo-inverse.
        ee_x0, ee_speed, ee_y0, ee_amplitude, ee_omega, platform_speed, platform_y: The
            trajectory of eq. 23 (:class:`mobman_pin.trajectory.PaperTrajectory`).
        initial_pose: Platform ``(x, y, φ)`` at t = 0 [m, m, rad] (paper: (0, 0, π/2)).
        initial_arm: Arm angles at t = 0 [rad] (paper: (π/4, −π/2)); ``None`` for the robot's default.
        payload: Mass added at the end effector [kg] (a point mass on the last link).
    """

    robot: str = "paper"
    weighting: str = "inertia"
    control_law: str = "eq17"
    jbar_dot: bool = True
    duration: float = 20.0
    dt: float = 1e-3
    plant_substeps: int = 1
    tau_limits: float | tuple[float, ...] | None = None
    limits: str | None = None
    limits_fallback: str = "raise"
    k1: float = BacksteppingGains.k1
    k2: float = BacksteppingGains.k2
    k3: float = BacksteppingGains.k3
    K_pv: float = BacksteppingGains.K_pv
    K_pw: float = BacksteppingGains.K_pw
    fuzzy_e_max: float = PAPER_FUZZY_SCALING.e_max
    fuzzy_de_max: float = PAPER_FUZZY_SCALING.de_max
    fuzzy_u_max: float = PAPER_FUZZY_SCALING.u_max
    fuzzy_resolution: int = DEFAULT_RESOLUTION
    arm_damping: float = 0.0
    damping_threshold: float = DEFAULT_DAMPING_THRESHOLD
    ee_x0: float = PaperTrajectory.ee_x0
    ee_speed: float = PaperTrajectory.ee_speed
    ee_y0: float = PaperTrajectory.ee_y0
    ee_amplitude: float = PaperTrajectory.ee_amplitude
    ee_omega: float = PaperTrajectory.ee_omega
    platform_speed: float = PaperTrajectory.platform_speed
    platform_y: float = PaperTrajectory.platform_y
    initial_pose: tuple[float, float, float] = (0.0, 0.0, math.pi / 2)
    initial_arm: tuple[float, ...] | None = PAPER_INITIAL_ARM
    payload: float = 0.0

    def __post_init__(self) -> None:
        choice(self.robot, ROBOTS, "robot")
        choice(self.weighting, WEIGHTINGS, "weighting")
        choice(self.control_law, CONTROL_LAWS, "control_law")
        if self.limits not in LIMIT_MECHANISMS:
            raise ConfigError(f"unknown limits {self.limits!r}; valid choices: None, 'qp', 'scale'")
        choice(self.limits_fallback, ("raise", "clip"), "limits_fallback")
        positive(self.duration, "duration", "s")
        positive(self.dt, "dt", "s")
        if self.dt > self.duration:
            raise ConfigError(f"dt ({self.dt} s) must not exceed duration ({self.duration} s)")
        if not isinstance(self.plant_substeps, int) or self.plant_substeps < 1:
            raise ConfigError(f"plant_substeps must be an integer ≥ 1, got {self.plant_substeps!r}")
        if self.tau_limits is not None:
            lims = (self.tau_limits,) if isinstance(self.tau_limits, (int, float)) else tuple(self.tau_limits)
            for v in lims:
                positive(v, "tau_limits", "N·m")
            object.__setattr__(
                self,
                "tau_limits",
                self.tau_limits
                if isinstance(self.tau_limits, (int, float))
                else tuple(float(v) for v in lims),
            )
        self.gains()  # validates the backstepping gains
        self.fuzzy_scaling()  # validates the fuzzy scalings
        if not isinstance(self.fuzzy_resolution, int) or self.fuzzy_resolution < 2:
            raise ConfigError(f"fuzzy_resolution must be an integer ≥ 2, got {self.fuzzy_resolution!r}")
        if not (math.isfinite(self.arm_damping) and self.arm_damping >= 0):
            raise ConfigError(f"arm_damping must be a finite number ≥ 0 [1/s], got {self.arm_damping!r}")
        positive(self.damping_threshold, "damping_threshold")
        self.trajectory()  # validates the trajectory numbers
        pose = tuple(float(v) for v in self.initial_pose)
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ConfigError(
                f"initial_pose must be 3 finite numbers (x [m], y [m], φ [rad]), got {self.initial_pose!r}"
            )
        object.__setattr__(self, "initial_pose", pose)
        if self.initial_arm is not None:
            arm = tuple(float(v) for v in self.initial_arm)
            if not all(math.isfinite(v) for v in arm):
                raise ConfigError(f"initial_arm must be finite angles [rad], got {self.initial_arm!r}")
            object.__setattr__(self, "initial_arm", arm)
        if not (math.isfinite(self.payload) and self.payload >= 0):
            raise ConfigError(f"payload must be a finite mass ≥ 0 [kg], got {self.payload!r}")

    # ---------------------------------------------------------------- derived objects
    def gains(self) -> BacksteppingGains:
        """The backstepping gains of eqs. 20 and 22."""
        return BacksteppingGains(self.k1, self.k2, self.k3, self.K_pv, self.K_pw)

    def fuzzy_scaling(self) -> FuzzyScaling:
        """The fuzzy controller's scalings."""
        return FuzzyScaling(self.fuzzy_e_max, self.fuzzy_de_max, self.fuzzy_u_max)

    def trajectory(self) -> PaperTrajectory:
        """The reference trajectory of eq. 23."""
        return PaperTrajectory(
            ee_x0=self.ee_x0,
            ee_speed=self.ee_speed,
            ee_y0=self.ee_y0,
            ee_amplitude=self.ee_amplitude,
            ee_omega=self.ee_omega,
            platform_speed=self.platform_speed,
            platform_y=self.platform_y,
        )

    @property
    def n_steps(self) -> int:
        """Number of control periods, ``round(duration / dt)``."""
        return round(self.duration / self.dt)

    def replace(self, **overrides) -> Scenario:
        """A copy with fields replaced by name (unknown names raise :class:`ConfigError`)."""
        _check_names(overrides)
        return dataclasses.replace(self, **overrides)

    def to_dict(self) -> dict:
        """The fields as a JSON-serializable dict."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if not f.name.startswith("_")}

    def to_json(self) -> str:
        """The fields as JSON (the inverse of :meth:`from_json`)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        """A scenario from :meth:`to_json`'s output."""
        d = json.loads(text)
        _check_names(d)
        for k in ("initial_pose", "initial_arm", "tau_limits"):
            if isinstance(d.get(k), list):
                d[k] = tuple(d[k])
        return cls(**d)


def field_names() -> tuple[str, ...]:
    """Names of the public fields of :class:`Scenario`."""
    return tuple(f.name for f in dataclasses.fields(Scenario) if not f.name.startswith("_"))


def _check_names(overrides: dict) -> None:
    unknown = sorted(set(overrides) - set(field_names()))
    if unknown:
        raise ConfigError(f"unknown scenario option(s) {unknown}; valid names: {', '.join(field_names())}")


def paper_scenario(weighting: str = "inertia", **overrides: Any) -> Scenario:
    """The simulation of the paper's Sec. 4, with any field overridden by name.

    Trajectory of eq. 23 for 20 s; platform starts at (0, 0, π/2), arm at (π/4, −π/2), at
    rest; controller at 1 kHz with zero-order hold, plant integrated with RK4 at the same
    period. The gains and fuzzy scalings are this package's choices (the paper gives none).

    Args:
        weighting: ``"identity"``, ``"inertia"``, ``"paper"`` or ``"torque"``.
        **overrides: Any :class:`Scenario` field, e.g. ``duration=5.0``, ``tau_limits=8.0``.

    Raises:
        ConfigError: For an unknown option name or an invalid value.
    """
    _check_names(overrides)
    return Scenario(weighting=weighting, **overrides)

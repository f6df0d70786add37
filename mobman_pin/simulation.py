"""Closed-loop simulation of a scenario (paper Sec. 4) and its recorded result."""

from __future__ import annotations

import csv
import functools
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._io import atomic_write
from .control.controller import PaperController
from .errors import ConfigError, InputError, SimulationError
from .plant import rk4_step
from .robot import MobileManipulator
from .robots import load_paper_robot, load_tiago
from .scenario import PAPER_INITIAL_ARM, Scenario

__all__ = ["SimulationResult", "load_robot", "simulate"]

#: Default arm configuration of TIAGo scenarios [rad] (the paper's values are for its 2-link arm).
TIAGO_INITIAL_ARM = (0.2, -1.3, -0.2, 1.9, -1.57, 1.2, 0.0)


@functools.lru_cache(maxsize=8)
def load_robot(name: str, payload: float = 0.0) -> MobileManipulator:
    """The robot a scenario names, loaded once per process (without meshes), with its payload."""
    if name == "paper":
        robot = load_paper_robot(load_geometry=False)
    elif name == "tiago":
        robot = load_tiago(load_geometry=False)
    else:
        raise ConfigError(f"unknown robot {name!r}; valid choices: 'paper', 'tiago'")
    return robot.with_payload(payload) if payload else robot


def tau_limits_of(scenario: Scenario, robot: MobileManipulator) -> np.ndarray:
    """The torque limits (h,) [N·m] of a scenario: its own, or the URDF's."""
    if scenario.tau_limits is None:
        lim = robot.tau_limits
    elif isinstance(scenario.tau_limits, (int, float)):
        lim = np.full(robot.h, float(scenario.tau_limits))
    else:
        lim = np.asarray(scenario.tau_limits, dtype=float)
        if lim.shape != (robot.h,):
            raise ConfigError(
                f"tau_limits must be one number or {robot.h} numbers (one per joint "
                f"{list(robot.coordinate_names[3:])}), got {len(lim)}"
            )
    if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
        raise ConfigError(f"tau_limits must be positive and finite [N·m], got {lim.tolist()}")
    return lim


def initial_state(scenario: Scenario, robot: MobileManipulator) -> tuple[np.ndarray, np.ndarray]:
    """``(q, ż)`` at t = 0: the scenario's pose and arm angles, wheels at 0, at rest."""
    arm = scenario.initial_arm
    if arm is None:
        arm = TIAGO_INITIAL_ARM if scenario.robot == "tiago" else PAPER_INITIAL_ARM
    if len(arm) != robot.n_arm:
        raise ConfigError(
            f"initial_arm must have {robot.n_arm} angles for robot {scenario.robot!r}, got {len(arm)}"
        )
    q = np.concatenate([scenario.initial_pose, [0.0, 0.0], arm])
    return q, np.zeros(robot.h)


_ARRAYS = (
    "t",
    "q",
    "dz",
    "tau",
    "tau_unlimited",
    "ee",
    "ee_desired",
    "ee_error",
    "platform_error",
    "heading_error",
    "u_T",
    "damping",
    "limit_active",
    "task_error",
    "tau_limits",
)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """What a simulation recorded, at every control step ``t_i = i·dt``, i = 0 … N−1.

    Attributes:
        t: Times (N,) [s].
        q: Configurations (N, 5 + n) ``[x, y, φ, θ_R, θ_L, θ_1 … θ_n]``.
        dz: Feasible velocities (N, h) [rad/s].
        tau: Torques applied over ``[t_i, t_{i+1})`` (N, h) [N·m].
        tau_unlimited: Torques of the control law before a limit mechanism (N, h) [N·m].
        ee: End-effector position (N, 2) [m].
        ee_desired: Desired end-effector position (N, 2) [m].
        ee_error: ``x_d − x_ee`` (N, 2) [m].
        platform_error: ``(x_P^d − x_P, y_P^d − y_P)`` (N, 2) [m], world frame.
        heading_error: ``e_3`` of eq. 21 (N,) [rad].
        u_T: Task acceleration commands (N, 2) [m/s²].
        damping: ``λ²`` of the damped pseudo-inverse (N,).
        limit_active: Whether the limit mechanism changed the torque (N,) bool.
        task_error: Task-acceleration error the applied torque introduces (N,) [m/s²].
        tau_limits: Torque limits (h,) [N·m].
        scenario: The scenario that was run.
        wall_time: Seconds the run took.
    """

    t: np.ndarray
    q: np.ndarray
    dz: np.ndarray
    tau: np.ndarray
    tau_unlimited: np.ndarray
    ee: np.ndarray
    ee_desired: np.ndarray
    ee_error: np.ndarray
    platform_error: np.ndarray
    heading_error: np.ndarray
    u_T: np.ndarray
    damping: np.ndarray
    limit_active: np.ndarray
    task_error: np.ndarray
    tau_limits: np.ndarray
    scenario: Scenario
    wall_time: float = 0.0

    @property
    def torque_ratio(self) -> np.ndarray:
        """``|τ_i| / τ_i^lim`` (N, h)."""
        return np.abs(self.tau) / self.tau_limits

    def save(self, path: str | os.PathLike) -> Path:
        """Write the result as ``.npz`` (arrays under their names, the scenario as JSON).

        Written to a temporary file in the same folder, then renamed: a failed write leaves
        no partial file.
        """
        path = Path(path)
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        arrays["scenario"] = np.array(self.scenario.to_json())
        arrays["wall_time"] = np.array(self.wall_time)

        def write(tmp: str) -> None:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **arrays)

        return atomic_write(path, write)

    @classmethod
    def load(cls, path: str | os.PathLike) -> SimulationResult:
        """Read a result written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"no result file at {str(path)!r}")
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in (*_ARRAYS, "scenario") if k not in z.files]
            if missing:
                raise InputError(f"{str(path)!r} is not a mobman_pin result: missing {missing}")
            kw = {k: z[k] for k in _ARRAYS}
            scenario = Scenario.from_json(str(z["scenario"]))
            wall = float(z["wall_time"]) if "wall_time" in z.files else 0.0
        return cls(**kw, scenario=scenario, wall_time=wall)

    def to_csv(self, path: str | os.PathLike, coordinate_names: tuple[str, ...] | None = None) -> Path:
        """Write the time series as CSV, one row per control step (atomic)."""
        nq = self.q.shape[1]
        qn = (
            list(coordinate_names)
            if coordinate_names
            else ["x", "y", "phi"] + [f"q{k}" for k in range(3, nq)]
        )
        zn = qn[3:]
        header = (
            ["t"]
            + [f"q_{n}" for n in qn]
            + [f"dz_{n}" for n in zn]
            + [f"tau_{n}" for n in zn]
            + ["ee_x", "ee_y", "ee_x_desired", "ee_y_desired", "ee_error_x", "ee_error_y"]
            + ["platform_error_x", "platform_error_y", "heading_error", "limit_active", "task_error"]
        )
        cols = np.column_stack(
            [
                self.t,
                self.q,
                self.dz,
                self.tau,
                self.ee,
                self.ee_desired,
                self.ee_error,
                self.platform_error,
                self.heading_error,
                self.limit_active.astype(float),
                self.task_error,
            ]
        )

        def write(tmp: str) -> None:
            with open(tmp, "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(header)
                w.writerows(np.char.mod("%.10g", cols).tolist())

        return atomic_write(path, write)

    def metrics(self, settle_tol: float = 0.01) -> dict[str, float]:
        """Summary numbers: peaks, RMS and final errors, settling time, constraint drift.

        Args:
            settle_tol: Error norm [m] below which the end effector counts as settled.
        """
        ee = np.linalg.norm(self.ee_error, axis=1)
        pl = np.linalg.norm(self.platform_error, axis=1)
        outside = np.flatnonzero(ee > settle_tol)
        settle = (
            0.0
            if outside.size == 0
            else (float(self.t[outside[-1] + 1]) if outside[-1] + 1 < ee.size else math.inf)
        )
        ratio = self.torque_ratio
        return {
            "max_torque_ratio": float(ratio.max()),
            "max_abs_tau": float(np.abs(self.tau).max()),
            "ee_rms_error": float(np.sqrt(np.mean(ee**2))),
            "ee_final_error": float(ee[-1]),
            "ee_peak_error_after_1s": float(ee[self.t >= 1.0].max()) if np.any(self.t >= 1.0) else math.nan,
            "platform_rms_error": float(np.sqrt(np.mean(pl**2))),
            "platform_final_error": float(pl[-1]),
            "settling_time": settle,
            "limit_active_fraction": float(np.mean(self.limit_active)),
            "wall_time": float(self.wall_time),
        }


def simulate(
    scenario: Scenario,
    *,
    robot: MobileManipulator | None = None,
    progress: bool = False,
) -> SimulationResult:
    """Run a scenario: the controller at ``1/dt`` with zero-order hold, RK4 on the reduced dynamics.

    Args:
        scenario: What to simulate (:func:`mobman_pin.paper_scenario`).
        robot: The robot to use instead of the one the scenario names (e.g. a custom URDF).
        progress: Show a progress bar (tqdm) on standard error.

    Returns:
        The recorded :class:`SimulationResult`.

    Raises:
        SimulationError: If the state becomes non-finite (the message names the time).
        ConfigError: If the scenario does not fit the robot.
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            f"simulate() takes a Scenario (see mobman_pin.paper_scenario), got {type(scenario).__name__}"
        )
    if robot is None:
        robot = load_robot(scenario.robot, scenario.payload)
    lim = tau_limits_of(scenario, robot)
    controller = PaperController(robot, scenario, lim)
    q, dz = initial_state(scenario, robot)
    traj = controller.trajectory
    n = scenario.n_steps + 1
    dt, sub = scenario.dt, scenario.plant_substeps
    h = dt / sub
    rec = {
        "q": np.empty((n, robot.nq)),
        "dz": np.empty((n, robot.h)),
        "tau": np.empty((n, robot.h)),
        "tau_unlimited": np.empty((n, robot.h)),
        "ee": np.empty((n, 2)),
        "ee_error": np.empty((n, 2)),
        "heading_error": np.empty(n),
        "u_T": np.empty((n, 2)),
        "damping": np.empty(n),
        "limit_active": np.zeros(n, dtype=bool),
        "task_error": np.empty(n),
    }
    t_arr = dt * np.arange(n)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=n, unit="step", desc=f"{scenario.robot}/{scenario.weighting}", leave=False, mininterval=0.5
        )
    start = time.perf_counter()
    # Divergence is detected below and reported with its time; numpy's overflow warnings on
    # the way there would only add noise.
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for i in range(n):
                t = float(t_arr[i])
                try:
                    out = controller(t, q, dz)
                except np.linalg.LinAlgError as exc:
                    raise SimulationError(
                        f"the controller failed at t = {t:.4f} s: {exc} (the state diverged?)"
                    ) from exc
                tau = out.tau
                if not math.isfinite(float(tau.sum())):
                    raise SimulationError(f"the controller's torque became non-finite at t = {t:.4f} s")
                rec["q"][i], rec["dz"][i] = q, dz
                rec["tau"][i], rec["tau_unlimited"][i] = tau, out.tau_unlimited
                rec["ee"][i], rec["ee_error"][i], rec["u_T"][i] = out.ee, out.ee_error, out.u_T
                rec["heading_error"][i], rec["damping"][i] = out.platform_e[2], out.damping
                rec["limit_active"][i], rec["task_error"][i] = out.limit_active, out.task_error
                if i == n - 1:
                    break
                for k in range(sub):
                    q, dz = rk4_step(robot, q, dz, tau, h, out.ddz if k == 0 else None)
                if not math.isfinite(float(q.sum() + dz.sum())):
                    raise SimulationError(
                        f"the state became non-finite at t = {t + dt:.4f} s (step {i + 1} of {n - 1}); "
                        "try a smaller dt or lower gains"
                    )
                if bar is not None and i % 500 == 499:
                    bar.update(500)
            if bar is not None:
                bar.update(n - bar.n)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    ee_des = traj.task(t_arr).x
    plat_des = traj.platform_path(t_arr)
    return SimulationResult(
        t=t_arr,
        q=rec["q"],
        dz=rec["dz"],
        tau=rec["tau"],
        tau_unlimited=rec["tau_unlimited"],
        ee=rec["ee"],
        ee_desired=ee_des,
        ee_error=rec["ee_error"],
        platform_error=plat_des - rec["q"][:, :2],
        heading_error=rec["heading_error"],
        u_T=rec["u_T"],
        damping=rec["damping"],
        limit_active=rec["limit_active"],
        task_error=rec["task_error"],
        tau_limits=lim,
        scenario=scenario,
        wall_time=wall,
    )

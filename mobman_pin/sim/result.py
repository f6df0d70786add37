"""What a simulation recorded: :class:`SimulationResult`, its metrics, and its files (.npz, .csv)."""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError, MobmanError
from ..files import atomic_write
from ..model.bases import ground_model
from ..model.registry import remember_robot, robot_from_source
from ..model.robot import MobileManipulator
from ..model.source import RobotSource, SourceKind
from ..version import __version__
from .result_codec import pack, unpack
from .scenario import Scenario
from .step_record import STEP_SIGNALS

__all__ = ["FORMAT_VERSION", "RUN_METRICS", "SELF_DISTANCE_STRIDE", "SimulationResult"]

#: For a run without the self-collision limit, its distances are computed at every k-th step.
SELF_DISTANCE_STRIDE = 20

#: Version of the ``.npz`` result format :meth:`SimulationResult.save` writes (``format_version``
#: in the file). 1: the files before the field existed; 2: ``format_version``,
#: ``package_version`` and ``engine`` added; 3: the time series packed losslessly
#: (:mod:`~mobman_pin.sim.result_codec`, about half the size); 4: packed arrays xz-compressed, and
#: optionally rounded within a relative bound. :meth:`SimulationResult.load` reads every version
#: up to this one.
FORMAT_VERSION = 4

#: The recorded arrays, in the order of the .npz file: the time, each step's signals
#: (:data:`~mobman_pin.sim.step_record.STEP_SIGNALS`), and what is derived from them and the scenario.
ARRAYS = ("t", *(s.name for s in STEP_SIGNALS), "ee_desired", "platform_error", "tau_limits")
_DIAG = "diagnostics/"


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """What a simulation recorded, at every control step ``t_i = i·dt``, i = 0 … N−1.

    Attributes:
        t: Times (N,) [s].
        q: Configurations (N, 5 + n) ``[x, y, φ, θ_R, θ_L, θ_1 … θ_n]``.
        dz: Feasible velocities (N, h) [rad/s].
        tau: Torques applied over ``[t_i, t_{i+1})`` (N, h) [N·m].
        tau_unlimited: Torques of the control law before a limit mechanism (N, h) [N·m].
        ee: End-effector task coordinates (N, m) [m].
        ee_desired: Desired end-effector task coordinates (N, m) [m].
        ee_error: ``x_d − x_ee`` (N, m) [m].
        platform_error: ``(x_P^d − x_P, y_P^d − y_P)`` (N, 2) [m], world frame.
        heading_error: ``e_3`` of eq. 21 (N,) [rad].
        u_T: Task acceleration commands (N, m) [m/s²].
        damping: ``λ²`` of the damped pseudo-inverse (N,).
        limit_active: Whether the limit mechanism changed the torque (N,) bool.
        task_error: Task-acceleration error the applied torque introduces (N,) [m/s²].
        tau_limits: Torque limits (h,) [N·m].
        scenario: The scenario that was run.
        wall_time: Seconds the run took.
        robot_source: How to build the robot again (registry name or URDF, payload); ``None``
            for a robot built in code.
        diagnostics: What the plant reported at every step (``Plant.diagnostics``), name → (N, …).
        robot: The robot the run used (in memory only: not saved; see :meth:`resolve_robot`).
        engine: The engine that ran the step: ``"reference"``, ``"vm"`` or ``"compiled"`` (the
            whole loop compiled or on the VM), ``"compiled+python"`` or ``"vm+python"`` (the
            command compiled, the limiter or the plant a Python call at every step:
            :attr:`engine_note` says why) (``""``: not recorded, a file of format 1).
        engine_note: Why the run was not on the compiled loop (``""``: it was, or the reference
            was asked for).
        floor_wrench: The floor's wrench on the robot (N, 6) ``[Σ F, Σ (p − o) × F]`` [N, N·m]
            in the platform frame, as the fast engine computed it with the run (the ideal model's,
            under each step's torque); in memory only, ``None`` otherwise.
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
    robot_source: RobotSource | None = None
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    robot: MobileManipulator | None = field(default=None, repr=False)
    floor_wrench: np.ndarray | None = field(default=None, repr=False)
    engine: str = ""
    engine_note: str = ""

    @functools.cached_property
    def ground_forces(self) -> np.ndarray:
        """The floor's forces on the driven wheels (N, n_w, 3): ``[longitudinal, lateral, normal]``
        [N] per wheel (right, left on a differential drive), in the platform frame.

        Measured by the plant when it reports them (``diagnostics["ground_forces"]``, e.g. MuJoCo's
        contact forces); otherwise those the ideal model needs for the recorded motion (the base
        kind's :func:`~mobman_pin.model.bases.ground_model`, at each step's state and torque),
        computed on first use — from :attr:`floor_wrench` when the fast engine computed it.
        """
        if "ground_forces" in self.diagnostics:
            return self.diagnostics["ground_forces"]
        ground = ground_model(self.resolve_robot())
        return ground.run_forces(self.q, self.dz, self.tau, self.floor_wrench)

    @property
    def friction_required(self) -> np.ndarray:
        """``max over wheels ‖F_tangential‖ / F_normal`` (N,): the friction coefficient the motion
        needs (inf where a wheel carries no load)."""
        g = self.ground_forces
        t = np.hypot(g[..., 0], g[..., 1])
        n = g[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(n > 0.0, t / np.where(n > 0.0, n, 1.0), np.inf)
        return ratio.max(axis=1)

    @functools.cached_property
    def _joint_limits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """The robot's URDF ranges and velocity limits of its actuated joints and their rates'
        map from ``ż``, resolved once (a loaded result builds its robot again for them)."""
        robot = self.resolve_robot()
        return (*robot.joint_ranges, robot.velocity_limits, robot.joint_rate_map)

    @property
    def position_violation(self) -> np.ndarray:
        """How far each actuated joint is outside its URDF range (N, n_act) [rad or m]; 0 inside
        it and for joints without one."""
        lower, upper, _, _ = self._joint_limits
        z = self.q[:, 3:]
        with np.errstate(invalid="ignore"):
            out = np.maximum(np.maximum(z - upper, lower - z), 0.0)
        return np.nan_to_num(out, nan=0.0, posinf=0.0)

    @property
    def velocity_ratio(self) -> np.ndarray:
        """``|v_k| / v^lim_k`` (N, n_act) of the actuated joints' rates (``ż``, or the wheel rates
        a holonomic base's twist gives) and the URDF's velocity limits (0 for joints without one)."""
        _, _, vlim, rate_map = self._joint_limits
        rates = self.dz if rate_map is None else self.dz @ rate_map.T
        return np.abs(rates) / vlim

    @functools.cached_property
    def ee_error_norm(self) -> np.ndarray:
        """``‖x_d − x_ee‖`` at each step (N,) [m] (the metrics read it once)."""
        return np.linalg.norm(self.ee_error, axis=1)

    @functools.cached_property
    def platform_error_norm(self) -> np.ndarray:
        """``‖(x_P^d − x_P, y_P^d − y_P)‖`` at each step (N,) [m]."""
        return np.linalg.norm(self.platform_error, axis=1)

    @functools.cached_property
    def world_distance(self) -> np.ndarray:
        """The robot's smallest distance to the scenario's obstacles at each step (N,) [m]: what
        the world-collision limit measured, or, for a run without it, the same hulls' distances
        at every :data:`SELF_DISTANCE_STRIDE`-th step (the others NaN); ``inf`` without obstacles."""
        if "min_world_distance" in self.diagnostics:
            return self.diagnostics["min_world_distance"]
        obstacles = self.scenario.world.obstacles
        out = np.full(self.t.size, np.inf if not obstacles else np.nan)
        if obstacles:
            from ..control.world_collision import collision_limit

            limit = collision_limit(self.resolve_robot(), 0.0, obstacles, self_collision=False)
            for i in range(0, self.t.size, SELF_DISTANCE_STRIDE):
                out[i] = limit.distances(self.q[i]).min()
        return out

    @functools.cached_property
    def self_distance(self) -> np.ndarray:
        """The arm's smallest distance to base, torso and head at each step (N,) [m]: what the
        self-collision limit measured, or, for a run without it, the same hulls' distances at
        every :data:`SELF_DISTANCE_STRIDE`-th step (the others NaN); ``inf`` for a robot whose
        collision pairs are not known."""
        if "min_self_distance" in self.diagnostics:
            return self.diagnostics["min_self_distance"]
        from ..control.self_collision import self_collision_limit

        limit = self_collision_limit(self.resolve_robot(), 0.0, self.scenario.dt)
        out = np.full(self.t.size, np.inf if limit is None else np.nan)
        if limit is not None:
            for i in range(0, self.t.size, SELF_DISTANCE_STRIDE):
                out[i] = limit.distances(self.q[i]).min()
        return out

    @property
    def torque_ratio(self) -> np.ndarray:
        """``|τ_i| / τ_i^lim`` (N, h)."""
        return np.abs(self.tau) / self.tau_limits

    def resolve_robot(self, *, visuals: bool = False) -> MobileManipulator:
        """The robot of this run: the one it ran on, or built again from :attr:`robot_source`.

        Args:
            visuals: The robot must have its visual geometry (to animate it).

        Raises:
            ConfigError: If the run's robot was built in code and is no longer in memory.
        """
        robot = self.robot
        if robot is not None and (not visuals or robot.visual_model is not None):
            return robot
        if self.robot_source is None:
            if robot is not None:
                return robot
            raise ConfigError(
                "this result's robot was built in code (it has no registry name or URDF): pass robot="
            )
        return robot_from_source(self.robot_source, load_geometry=visuals)

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike, packed: bool = True, precision: float | None = None) -> Path:
        """Write the result as ``.npz``: the scenario and robot as JSON, the time series packed
        (:mod:`~mobman_pin.sim.result_codec`), or with ``packed=False`` each array under its own
        name, as ``np.load`` reads it directly (format 2's layout).

        Args:
            packed: Pack the time series: losslessly by default (about half the size;
                :meth:`load` gives back every bit).
            precision: A relative bound p: each float column comes back within ``p`` times its
                largest magnitude (p = 1e-9: about a fifth of the size of lossless). None:
                every bit.

        Written to a temporary file in the same folder, then renamed: a failed write leaves
        no partial file.
        """
        path = Path(path)
        arrays: dict[str, Any] = {k: getattr(self, k) for k in ARRAYS}
        arrays["scenario"] = np.array(self.scenario.to_json())
        arrays["wall_time"] = np.array(self.wall_time)
        arrays["format_version"] = np.array(FORMAT_VERSION)
        arrays["package_version"] = np.array(_package_version())
        arrays["engine"] = np.array(self.engine)
        arrays["engine_note"] = np.array(self.engine_note)
        if self.robot_source is not None:
            arrays["robot_source"] = np.array(self.robot_source.to_json())
        for k, v in self.diagnostics.items():
            arrays[_DIAG + k] = np.asarray(v)
        entries = pack(arrays, self.scenario.dt, precision) if packed else arrays

        def write(tmp: str) -> None:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **entries)

        return atomic_write(path, write)

    @classmethod
    def load(cls, path: str | os.PathLike) -> SimulationResult:
        """Read a result written by :meth:`save`, checking what it holds.

        Raises:
            InputError: If the file is missing, is not a readable ``.npz``, lacks an array, holds
                arrays whose shapes or values do not fit each other and the scenario, or its
                scenario is not valid (the message names the file and what is wrong).
        """
        path = Path(path)
        where = repr(str(path))
        if not path.is_file():
            raise InputError(f"no result file at {where}")
        try:
            with np.load(path, allow_pickle=False) as npz:
                z = _Entries(npz)
                version = int(z["format_version"]) if "format_version" in z.files else 1
                if version > FORMAT_VERSION:
                    by = str(z["package_version"]) if "package_version" in z.files else "a newer version"
                    raise InputError(
                        f"{where} is a result of format {version}, written by mobman_pin {by}; this "
                        f"mobman_pin ({_package_version()}) reads formats 1 to {FORMAT_VERSION}: upgrade it"
                    )
                missing = [k for k in (*ARRAYS, "scenario") if k not in z.files]
                if missing:
                    raise InputError(f"{where} is not a mobman_pin result: missing {missing}")
                arrays = {k: z[k] for k in ARRAYS}
                scenario_text = str(z["scenario"])
                wall = float(z["wall_time"]) if "wall_time" in z.files else 0.0
                source_text = str(z["robot_source"]) if "robot_source" in z.files else None
                engine = str(z["engine"]) if "engine" in z.files else ""
                note = str(z["engine_note"]) if "engine_note" in z.files else ""
                diag = {k[len(_DIAG) :]: z[k] for k in z.files if k.startswith(_DIAG)}
        except InputError:
            raise
        except ValueError:  # numpy's "pickled data" guess for anything that is not an archive
            raise InputError(
                f"{where} is not a readable mobman_pin result (not an .npz archive of arrays)"
            ) from None
        except (OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
            raise InputError(f"{where} is not a readable mobman_pin result (.npz): {exc}") from None
        try:
            source = None if source_text is None else RobotSource.from_json(source_text)
            if source is not None and source.kind is SourceKind.MOUNT:  # known here too from now on
                remember_robot(
                    str(json.loads(scenario_text).get("robot")),
                    source.with_payload(0.0).with_wheel_armature(0.0),
                )
            scenario = Scenario.from_json(scenario_text)
        except (MobmanError, ValueError, AttributeError) as exc:  # AttributeError: not a JSON object
            raise InputError(f"{where} holds an invalid scenario or robot record: {exc}") from None
        _check_arrays(arrays, scenario, where)
        return cls(
            **arrays,
            scenario=scenario,
            wall_time=wall if math.isfinite(wall) else 0.0,
            robot_source=source,
            diagnostics=diag,
            engine=engine,
            engine_note=note,
        )

    def to_csv(self, path: str | os.PathLike, coordinate_names: tuple[str, ...] | None = None) -> Path:
        """Write the time series as CSV, one row per control step (atomic).

        Args:
            path: The file.
            coordinate_names: Names of the entries of ``q`` (default: the robot's, if known).
        """
        nq = self.q.shape[1]
        if coordinate_names is None and self.robot is not None:
            coordinate_names = self.robot.coordinate_names
        qn = (
            list(coordinate_names)
            if coordinate_names
            else ["x", "y", "phi"] + [f"q{k}" for k in range(3, nq)]
        )
        zn = qn[3:]
        axes = ("x", "y", "z", "rx", "ry", "rz")[: self.ee.shape[1]]
        header = (
            ["t"]
            + [f"q_{n}" for n in qn]
            + [f"dz_{n}" for n in zn]
            + [f"tau_{n}" for n in zn]
            + [f"ee_{a}" for a in axes]
            + [f"ee_{a}_desired" for a in axes]
            + [f"ee_error_{a}" for a in axes]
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

    # ------------------------------------------------------------------ metrics
    def metrics(self, settle_tol: float = 0.01) -> dict[str, float]:
        """Summary numbers (:data:`RUN_METRICS`): peaks, RMS and final errors, settling time,
        limit activity.

        Args:
            settle_tol: Error norm [m] below which the end effector counts as settled.
        """
        return {name: float(value(self, settle_tol)) for name, value in RUN_METRICS.items()}


def _settling_time(r: SimulationResult, tol: float) -> float:
    """The first time after which the end effector stays within ``tol`` [s] (inf: never)."""
    outside = np.flatnonzero(r.ee_error_norm > tol)
    if outside.size == 0:
        return 0.0
    return float(r.t[outside[-1] + 1]) if outside[-1] + 1 < r.t.size else math.inf


def _of_the_robot(value: Callable[[SimulationResult], float]) -> Callable[[SimulationResult, float], float]:
    """A metric that needs the run's robot: NaN for a robot built in code and no longer in memory."""

    def metric(r: SimulationResult, tol: float) -> float:
        try:
            return value(r)
        except ConfigError:
            return math.nan

    return metric


def _relaxed_steps(r: SimulationResult, tol: float) -> float:
    relaxed = r.diagnostics.get("limit_relaxed")
    return float(np.count_nonzero(relaxed > 0)) if relaxed is not None else 0.0


#: Each summary number of a run (:meth:`SimulationResult.metrics`), in order: its name → its value
#: of ``(result, settle_tol)``. The one declaration of their names (a sweep's columns follow it).
RUN_METRICS: dict[str, Callable[[SimulationResult, float], float]] = {
    "max_torque_ratio": lambda r, tol: r.torque_ratio.max(),
    "max_abs_tau": lambda r, tol: np.abs(r.tau).max(),
    "max_torque_rate": lambda r, tol: (
        np.abs(np.diff(r.tau, axis=0)).max() / r.scenario.dt if r.t.size > 1 else 0.0
    ),
    "ee_rms_error": lambda r, tol: np.sqrt(np.mean(r.ee_error_norm**2)),
    "ee_final_error": lambda r, tol: r.ee_error_norm[-1],
    "ee_peak_error_after_1s": lambda r, tol: (
        r.ee_error_norm[r.t >= 1.0].max() if np.any(r.t >= 1.0) else math.nan
    ),
    "ee_max_error_last_1s": lambda r, tol: r.ee_error_norm[r.t >= r.t[-1] - 1.0].max(),
    "platform_rms_error": lambda r, tol: np.sqrt(np.mean(r.platform_error_norm**2)),
    "platform_final_error": lambda r, tol: r.platform_error_norm[-1],
    "settling_time": _settling_time,
    "limit_active_fraction": lambda r, tol: np.mean(r.limit_active),
    "peak_friction_required": lambda r, tol: r.friction_required.max(),
    "max_position_violation": _of_the_robot(lambda r: r.position_violation.max()),
    "peak_velocity_ratio": _of_the_robot(lambda r: np.nanmax(r.velocity_ratio)),
    "min_self_distance": _of_the_robot(lambda r: np.nanmin(r.self_distance)),
    "min_world_distance": _of_the_robot(lambda r: np.nanmin(r.world_distance)),
    "relaxed_steps": _relaxed_steps,
    "wall_time": lambda r, tol: r.wall_time,
}


def _package_version() -> str:
    return __version__


class _Entries:
    """A result file's arrays by name, the packed ones unpacked (:mod:`~mobman_pin.sim.result_codec`)."""

    def __init__(self, npz) -> None:
        packed = "packing" in npz.files
        try:
            self._arrays = unpack({k: npz[k] for k in npz.files}) if packed else None
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            raise InputError(f"{npz.fid.name!r} holds a packed array that does not unpack: {exc}") from None
        self._npz = npz
        self.files = list(self._arrays) if packed else npz.files

    def __getitem__(self, key: str) -> np.ndarray:
        return self._arrays[key] if self._arrays is not None else self._npz[key]


def _check_arrays(a: dict[str, np.ndarray], scenario: Scenario, where: str) -> None:
    """Shapes and values of loaded arrays against each other and the scenario (InputError otherwise)."""

    def bad(msg: str) -> InputError:
        return InputError(f"{where} is not a consistent mobman_pin result: {msg}")

    for k, v in a.items():
        kinds = "b" if k == "limit_active" else "iuf"
        if v.dtype.kind not in kinds:
            raise bad(f"{k} has dtype {v.dtype}")
    t = a["t"]
    if t.ndim != 1 or t.size < 1:
        raise bad(f"t must be a non-empty vector, has shape {t.shape}")
    n = t.size
    if n != scenario.n_steps + 1:
        raise bad(f"it holds {n} steps, its scenario has {scenario.n_steps + 1}")
    lim = a["tau_limits"]
    if lim.ndim != 1 or lim.size < 3:
        raise bad(f"tau_limits must be a vector of n_act ≥ 3 limits, has shape {lim.shape}")
    n_act = lim.size  # the actuated joints; ż has h ≤ n_act entries (fewer on an over-actuated base)
    h = a["dz"].shape[1] if a["dz"].ndim == 2 and 3 <= a["dz"].shape[1] <= n_act else n_act
    m = a["ee"].shape[1] if a["ee"].ndim == 2 else -1
    if m < 1:
        raise bad(f"ee must be (N, m), has shape {a['ee'].shape}")
    shapes = {
        "q": (n, n_act + 3),
        "dz": (n, h),
        "tau": (n, n_act),
        "tau_unlimited": (n, n_act),
        "ee": (n, m),
        "ee_desired": (n, m),
        "ee_error": (n, m),
        "u_T": (n, m),
        "platform_error": (n, 2),
        "heading_error": (n,),
        "damping": (n,),
        "limit_active": (n,),
        "task_error": (n,),
    }
    for k, shape in shapes.items():
        if a[k].shape != shape:
            raise bad(
                f"{k} has shape {a[k].shape}, expected {shape} (N = {n} steps, h = {h}, "
                f"{n_act} torques, m = {m})"
            )
    for k, v in a.items():
        if k != "limit_active" and not np.all(np.isfinite(v)):
            raise bad(f"{k} holds non-finite values")
    if np.any(lim <= 0):
        raise bad("tau_limits must be positive")
    if not np.allclose(t, scenario.dt * np.arange(n), rtol=0, atol=1e-9 * max(1.0, scenario.duration)):
        raise bad(f"t is not i·dt with the scenario's dt = {scenario.dt} s")

"""Parameter studies at scale: many scenarios on any ``concurrent.futures`` executor.

:func:`sweep` runs a list of :class:`~mobman_pin.scenario.Scenario` objects and returns one
table row per scenario, in input order: the scenario's parameters and the run's metrics.
The runs go to any :class:`concurrent.futures.Executor` — by default a local process pool
over all cores (:func:`local_executor`), or a Dask cluster through
``dask.distributed.Client(address).get_executor()``. Each run is one call of the module-level
(hence picklable) worker :func:`run_scenario`; a worker builds its robot once
(:func:`mobman_pin.simulation.load_robot` is cached per process).

With ``out_dir`` the sweep is persistent and resumable::

    out_dir/
        runs/<run id>.npz         one finished run (SimulationResult.save), run id = run_id(scenario)
        runs/<run id>.error.json  one failed run: its scenario, error type and message
        <name>.csv                the table (and <name>.parquet when pyarrow is installed)

A run whose ``.npz`` exists is not run again: its metrics are recomputed from the saved
arrays (so they always follow the current metric definitions). A run that failed with a
:class:`~mobman_pin.errors.MobmanError` (it diverged, its limits are infeasible, its
configuration does not fit the robot) is deterministic — the same scenario fails the same
way — so its failure is remembered in ``.error.json`` and not retried unless
``retry_errors=True``. Any other failure (a lost worker, a bug, out of memory) is reported in
the table but not remembered, so the next sweep runs it again.

Built-in studies (:data:`STUDIES`, :func:`run_study`, ``mobman-pin sweep STUDY``): ``payload``,
``torque_limits`` and ``speed``, each for the ``inertia`` and ``torque`` weightings and the
limit mechanisms ``None``, ``"scale"`` and ``"qp"`` (docs/studies.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._io import atomic_write as _atomic_write
from .errors import ConfigError, MobmanError
from .robot import MobileManipulator
from .scenario import Scenario, paper_scenario
from .simulation import SimulationResult, load_robot, simulate, tau_limits_of
from .trajectory import PaperTrajectory

if TYPE_CHECKING:  # pandas is imported when a table is built, not with the package
    import pandas as pd

__all__ = [
    "METRIC_COLUMNS",
    "STUDIES",
    "RunOutcome",
    "constraint_drift",
    "local_executor",
    "payload_study",
    "plot_study",
    "result_metrics",
    "run_id",
    "run_scenario",
    "run_study",
    "scenario_columns",
    "speed_study",
    "sweep",
    "torque_limits_study",
]

#: Metric columns of a sweep table, in order (NaN where a failed run has no value).
METRIC_COLUMNS: tuple[str, ...] = (
    "max_torque_ratio",
    "max_abs_tau",
    "ee_rms_error",
    "ee_final_error",
    "ee_peak_error_after_1s",
    "platform_rms_error",
    "platform_final_error",
    "settling_time",
    "limit_active_fraction",
    "constraint_drift",
    "heading_drift",
    "tau_limit_min",
    "tau_limit_max",
    "wall_time",
)
#: Columns after the metrics: the outcome of each run.
STATUS_COLUMNS: tuple[str, ...] = ("status", "error", "error_type", "resumed")

#: Scenario fields that hold a tuple (or a number or None): written as JSON text in the table.
_JSON_FIELDS: frozenset[str] = frozenset(
    f.name for f in dataclasses.fields(Scenario) if "tuple" in str(f.type)
)
#: Parameter columns of a sweep table: the scenario's fields, in their order.
_PARAMETERS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(Scenario) if not f.name.startswith("_")
)
_RUNS = "runs"
_PREFERRED_START_METHODS = ("forkserver", "spawn")


# ----------------------------------------------------------------------------- one run
def run_id(scenario: Scenario) -> str:
    """The stable identity of a scenario: the first 16 hex digits of sha256(``scenario.to_json()``).

    It names the run's files under ``out_dir/runs``; equal scenarios have equal ids in every
    process and on every machine.
    """
    return hashlib.sha256(scenario.to_json().encode("utf-8")).hexdigest()[:16]


def scenario_columns(scenario: Scenario) -> dict[str, Any]:
    """The scenario's parameters as flat table cells, one per field.

    Numbers, booleans and strings are kept as they are; ``limits=None`` becomes the string
    ``"none"`` (as on the command line); the tuple-valued fields (``tau_limits``,
    ``initial_pose``, ``initial_arm``) are JSON text, e.g. ``"[0.0, 0.0, 1.5707963267948966]"``,
    ``"10.0"`` or ``"null"`` — lossless, and the same type in every row whatever the robot.
    The effective torque limits are also numeric metric columns (``tau_limit_min``, ``tau_limit_max``).
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(scenario):
        if f.name.startswith("_"):
            continue
        value = getattr(scenario, f.name)
        if f.name in _JSON_FIELDS:
            value = json.dumps(value)
        elif f.name == "limits" and value is None:
            value = "none"
        out[f.name] = value
    return out


def constraint_drift(result: SimulationResult, robot: MobileManipulator | None = None) -> dict[str, float]:
    """How far the recorded motion is from the nonholonomic constraints ``A(q) q̇ = 0`` (eq. 2).

    Two measures:

    * ``constraint_drift`` [m/s]: ``max_i ‖A(q_i) q̇_i‖`` with ``q̇_i`` the second-order central
      differences of the recorded ``q`` (second-order one-sided at both ends). The plant
      integrates ``q̇ = S(q) ż`` with ``A S = 0``, so the continuous motion has no drift; this
      measures the slip of the *discrete* trajectory, and includes the finite-difference error
      ``O(dt² ‖q⃛‖)`` — it is an upper bound on the integrator's slip, small when both are.
    * ``heading_drift`` [rad]: ``max_i |(φ_i − B₃·θ_w,i) − (φ_0 − B₃·θ_w,0)|``. The heading
      row of the constraints, ``φ̇ = B₃ · (θ̇_R, θ̇_L)``, is integrable, so this is an exact
      position-level invariant: RK4 keeps it to round-off, and anything more is a bug.

    Args:
        result: A simulation result.
        robot: Its robot (for the wheel geometry); by default the one the scenario names.

    Returns:
        ``{"constraint_drift": ..., "heading_drift": ...}`` (NaN for a run of one sample).
    """
    if robot is None:
        robot = load_robot(result.scenario.robot)
    g = robot.geometry
    q = np.asarray(result.q, dtype=float)
    n = q.shape[0]
    if n < 2:
        return {"constraint_drift": math.nan, "heading_drift": math.nan}
    dt = float(result.t[1] - result.t[0])
    dq = np.gradient(q, dt, axis=0, edge_order=2 if n >= 3 else 1)
    phi = q[:, 2]
    c, s = np.cos(phi), np.sin(phi)
    forward = c * dq[:, 0] + s * dq[:, 1]
    residual = np.stack(
        [
            -s * dq[:, 0] + c * dq[:, 1] + g.x_axle * dq[:, 2],
            forward - g.y_right * dq[:, 2] - g.s_right * g.r * dq[:, 3],
            forward - g.y_left * dq[:, 2] - g.s_left * g.r * dq[:, 4],
        ],
        axis=1,
    )
    b3 = g.body_twist_map()[2]
    invariant = phi - q[:, 3:5] @ b3
    return {
        "constraint_drift": float(np.linalg.norm(residual, axis=1).max()),
        "heading_drift": float(np.abs(invariant - invariant[0]).max()),
    }


def _limit_range(scenario: Scenario, robot: MobileManipulator | None) -> dict[str, float]:
    if robot is None:
        return {"tau_limit_min": math.nan, "tau_limit_max": math.nan}
    try:
        lim = tau_limits_of(scenario, robot)
    except MobmanError:
        return {"tau_limit_min": math.nan, "tau_limit_max": math.nan}
    return {"tau_limit_min": float(lim.min()), "tau_limit_max": float(lim.max())}


def result_metrics(result: SimulationResult, robot: MobileManipulator | None = None) -> dict[str, float]:
    """The metric columns of one finished run (:data:`METRIC_COLUMNS`, plus any further
    :meth:`SimulationResult.metrics` keys).

    ``wall_time`` is the simulation loop's time [s] as recorded in the result.
    """
    if robot is None:
        robot = load_robot(result.scenario.robot, result.scenario.payload)
    m = {k: float(v) for k, v in result.metrics().items()}
    m.update(constraint_drift(result, robot))
    lim = np.asarray(result.tau_limits, dtype=float)
    m["tau_limit_min"], m["tau_limit_max"] = float(lim.min()), float(lim.max())
    m["wall_time"] = float(result.wall_time)
    return m


@dataclass(frozen=True)
class RunOutcome:
    """What one run of a sweep produced (what :func:`run_scenario` returns).

    Attributes:
        run_id: :func:`run_id` of the scenario.
        status: ``"ok"`` or ``"error"``.
        metrics: Metric columns (those a failed run has: ``wall_time``, ``tau_limit_min/max``).
        error: The error message (``""`` when ok).
        error_type: The exception's class name (``""`` when ok).
        remember: Whether a failure is a property of the scenario (a :class:`MobmanError`), to be
            remembered for resume; other failures (lost worker, bug) are retried next time.
        result: The recorded result when asked for (to save it), else ``None``.
        resumed: Whether the outcome was read from ``out_dir`` instead of being run.
    """

    run_id: str
    status: str
    metrics: dict[str, float] = field(default_factory=dict)
    error: str = ""
    error_type: str = ""
    remember: bool = False
    result: SimulationResult | None = None
    resumed: bool = False


def _failure(rid: str, exc: BaseException, metrics: dict[str, float], remember: bool) -> RunOutcome:
    msg = str(exc) or repr(exc)
    return RunOutcome(rid, "error", metrics, msg, type(exc).__name__, remember)


def run_scenario(scenario: Scenario, keep_result: bool = False) -> RunOutcome:
    """Run one scenario and measure it: the worker function of :func:`sweep` (module-level, picklable).

    Never raises for a failing run: a :class:`MobmanError` (diverged, infeasible limits, a
    configuration that does not fit the robot) or any other exception becomes an outcome with
    ``status="error"``.

    Args:
        scenario: What to run.
        keep_result: Return the :class:`SimulationResult` too (the sweep saves it).

    Returns:
        The run's :class:`RunOutcome`.
    """
    rid = run_id(scenario)
    start = time.perf_counter()
    robot = None
    try:
        robot = load_robot(scenario.robot, scenario.payload)
        result = simulate(scenario, robot=robot)
        metrics = result_metrics(result, robot)
    except Exception as exc:
        # A MobmanError is the scenario's (remembered); anything else, a bug or a resource
        # problem, is reported but not remembered.
        partial = {**_limit_range(scenario, robot), "wall_time": time.perf_counter() - start}
        return _failure(rid, exc, partial, remember=isinstance(exc, MobmanError))
    return RunOutcome(rid, "ok", metrics, result=result if keep_result else None)


# ----------------------------------------------------------------------------- files
def _error_record_path(runs: Path, rid: str) -> Path:
    return runs / f"{rid}.error.json"


def _persist(outcome: RunOutcome, scenario: Scenario, runs: Path) -> None:
    """Save a finished run's result, or remember a deterministic failure."""
    if outcome.status == "ok" and outcome.result is not None:
        outcome.result.save(runs / f"{outcome.run_id}.npz")
        _error_record_path(runs, outcome.run_id).unlink(missing_ok=True)
    elif outcome.status == "error" and outcome.remember:
        record = {
            "run_id": outcome.run_id,
            "scenario": scenario.to_json(),
            "error_type": outcome.error_type,
            "error": outcome.error,
            "metrics": outcome.metrics,
        }
        text = json.dumps(record, indent=1, sort_keys=True)
        path = _error_record_path(runs, outcome.run_id)
        _atomic_write(path, lambda p: Path(p).write_text(text, encoding="utf-8"))


def _resume(scenario: Scenario, rid: str, runs: Path, retry_errors: bool) -> RunOutcome | None:
    """The outcome stored for a run under ``runs``, or ``None`` if it has to be run."""
    npz = runs / f"{rid}.npz"
    if npz.is_file():
        try:
            result = SimulationResult.load(npz)
            if result.scenario.to_json() != scenario.to_json():
                raise ValueError("the file holds another scenario")
            return RunOutcome(rid, "ok", result_metrics(result), resumed=True)
        except Exception as exc:  # a damaged or foreign file: run again and overwrite it
            warnings.warn(
                f"cannot reuse {str(npz)!r} ({exc}); running it again", RuntimeWarning, stacklevel=3
            )
    err = _error_record_path(runs, rid)
    if err.is_file() and not retry_errors:
        try:
            rec = json.loads(err.read_text(encoding="utf-8"))
            if rec["scenario"] != scenario.to_json():
                raise ValueError("the record is of another scenario")
            metrics = {k: float(v) for k, v in rec.get("metrics", {}).items()}
            return RunOutcome(
                rid, "error", metrics, str(rec["error"]), str(rec["error_type"]), remember=True, resumed=True
            )
        except Exception as exc:
            warnings.warn(
                f"cannot reuse {str(err)!r} ({exc}); running it again", RuntimeWarning, stacklevel=3
            )
    return None


def _write_table(table: pd.DataFrame, out: Path, name: str) -> list[Path]:
    """``name.csv`` (and ``name.parquet`` with pyarrow) in ``out``, each written atomically."""
    written = [out / f"{name}.csv"]
    _atomic_write(written[0], lambda p: table.to_csv(p, index=False))
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return written
    written.append(out / f"{name}.parquet")
    _atomic_write(written[1], lambda p: table.to_parquet(p, index=False, engine="pyarrow"))
    return written


# ----------------------------------------------------------------------------- the sweep
def local_executor(workers: int | None = None) -> ProcessPoolExecutor:
    """A local process pool for :func:`sweep`.

    Workers are started with the ``forkserver`` method (``spawn`` where it does not exist),
    with :mod:`mobman_pin.simulation` preloaded in the fork server so a worker starts in
    milliseconds. ``fork`` works with Pinocchio itself, but it is unsafe from a multi-threaded
    parent (a Dask client, tqdm's monitor thread, BLAS threads), which a sweep often is.

    Args:
        workers: Number of worker processes (default: all cores available to this process).

    Raises:
        ConfigError: If ``workers`` is not a positive integer.
    """
    workers = _cores() if workers is None else _check_workers(workers)
    method = next(m for m in _PREFERRED_START_METHODS if m in multiprocessing.get_all_start_methods())
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["mobman_pin.simulation"])
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx)


def _check_workers(workers: int) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    return workers


def _cores() -> int:
    """Cores available to this process."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def sweep(
    scenarios: Iterable[Scenario],
    executor: Executor | None = None,
    out_dir: str | os.PathLike | None = None,
    progress: bool = False,
    *,
    workers: int | None = None,
    name: str = "sweep",
    retry_errors: bool = False,
) -> pd.DataFrame:
    """Run many scenarios, in parallel, and tabulate them: one row per scenario, in input order.

    Columns: ``run_id``; every scenario field (:func:`scenario_columns`: tuples as JSON text,
    ``limits=None`` as ``"none"``); the metrics of :data:`METRIC_COLUMNS` — those of
    :meth:`SimulationResult.metrics`, ``constraint_drift`` and ``heading_drift``
    (:func:`constraint_drift`), the effective torque limits ``tau_limit_min``/``tau_limit_max``
    [N·m] and ``wall_time`` (seconds of the simulation loop; for a failed run, until the
    failure) — then ``status`` (``"ok"``/``"error"``), ``error`` (the message, ``""`` if ok),
    ``error_type`` (the exception class) and ``resumed`` (read from ``out_dir``, not run).
    A failed run is a row, never an exception; its metrics are NaN. Equal scenarios are run once.

    Args:
        scenarios: The scenarios (:func:`mobman_pin.paper_scenario`, :meth:`Scenario.replace`).
        executor: Any :class:`concurrent.futures.Executor`, e.g. a
            ``dask.distributed.Client(...).get_executor()``; it is used, not shut down. By
            default a :func:`local_executor` over ``workers`` processes, closed at the end.
        out_dir: Folder for the per-run results and the table (module docstring); finished
            runs found there are not run again. ``None``: nothing is written.
        progress: Show a tqdm bar over the runs on standard error.
        workers: Processes of the default executor (default: all cores); ignored with ``executor``.
        name: Base name of the table files in ``out_dir`` (``name.csv``, ``name.parquet``).
        retry_errors: Run again the failures remembered in ``out_dir``.

    Returns:
        The table as a :class:`pandas.DataFrame`.

    Raises:
        ConfigError: If an item is not a :class:`Scenario`, or ``workers`` is invalid.
        MobmanError: If ``out_dir`` cannot be written.
    """
    import pandas as pd

    scenarios = list(scenarios)
    for i, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise ConfigError(
                "sweep() takes Scenario objects (see mobman_pin.paper_scenario); "
                f"item {i} is {type(s).__name__}"
            )
    if workers is not None:
        _check_workers(workers)
    ids = [run_id(s) for s in scenarios]
    unique: dict[str, Scenario] = dict(zip(ids, scenarios, strict=True))
    runs: Path | None = None
    if out_dir is not None:
        runs = Path(out_dir) / _RUNS
        try:
            runs.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MobmanError(f"cannot create the sweep folder {str(runs)!r}: {exc.strerror or exc}") from exc

    from tqdm import tqdm

    bar = tqdm(
        total=len(unique), desc=name, unit="run", disable=not progress, file=sys.stderr, dynamic_ncols=True
    )
    outcomes: dict[str, RunOutcome] = {}
    if runs is not None:
        for rid, s in unique.items():
            found = _resume(s, rid, runs, retry_errors)
            if found is not None:
                outcomes[rid] = found
                bar.update(1)
    todo = {rid: s for rid, s in unique.items() if rid not in outcomes}
    own = executor is None and bool(todo)
    if own:  # no more processes than runs
        executor = local_executor(workers if workers is not None else min(_cores(), len(todo)))
    pending: dict[Future, str] = {}
    failed = sum(o.status != "ok" for o in outcomes.values())
    clean = False
    try:
        keep = runs is not None
        for rid, s in todo.items():
            pending[executor.submit(run_scenario, s, keep)] = rid
        for fut in as_completed(list(pending)):
            rid = pending.pop(fut)
            try:
                outcome = fut.result()
            except Exception as exc:  # the executor lost the run (worker died, cancelled, ...)
                outcome = _failure(rid, exc, {"wall_time": math.nan}, remember=False)
            if runs is not None:
                try:
                    _persist(outcome, unique[rid], runs)
                except OSError as exc:
                    raise MobmanError(
                        f"cannot write run {rid} into {str(runs)!r}: {exc.strerror or exc}"
                    ) from exc
            outcomes[rid] = dataclasses.replace(outcome, result=None)
            failed += outcome.status != "ok"
            bar.update(1)
            if failed:
                bar.set_postfix(errors=failed, refresh=False)
        clean = True
    finally:
        bar.close()
        if not clean:
            for fut in pending:
                fut.cancel()
        if own:
            executor.shutdown(wait=clean, cancel_futures=not clean)

    # Metrics that SimulationResult.metrics() may gain later follow the known ones (in input order).
    seen = dict.fromkeys(k for rid in unique for k in outcomes[rid].metrics)
    extra = [k for k in seen if k not in METRIC_COLUMNS]
    metric_columns = [*METRIC_COLUMNS, *extra]
    rows = []
    for rid, s in zip(ids, scenarios, strict=True):
        o = outcomes[rid]
        rows.append(
            {
                "run_id": rid,
                **scenario_columns(s),
                **{k: float(o.metrics.get(k, math.nan)) for k in metric_columns},
                "status": o.status,
                "error": o.error,
                "error_type": o.error_type,
                "resumed": o.resumed,
            }
        )
    columns = ["run_id", *_PARAMETERS, *metric_columns, *STATUS_COLUMNS]
    table = pd.DataFrame(rows, columns=columns)
    table[metric_columns] = table[metric_columns].astype(float)
    if out_dir is not None:
        try:
            _write_table(table, Path(out_dir), name)
        except OSError as exc:
            raise MobmanError(
                f"cannot write the sweep table into {str(out_dir)!r}: {exc.strerror or exc}"
            ) from exc
    return table


# ----------------------------------------------------------------------------- studies
#: The weightings and limit mechanisms every built-in study compares.
STUDY_WEIGHTINGS: tuple[str, ...] = ("inertia", "torque")
STUDY_LIMITS: tuple[str | None, ...] = (None, "scale", "qp")
PAYLOADS: tuple[float, ...] = (0.0, 1.25, 2.5, 3.75, 5.0)  # [kg]
TORQUE_LIMITS: tuple[float, ...] = (5.0, 7.5, 10.0, 15.0, 20.0)  # [N·m], the arm joints
WHEEL_LIMITS: tuple[float, float] = (10.0, 10.0)  # [N·m], the URDF's, in the torque_limits study
SPEED_FACTORS: tuple[float, ...] = (0.5, 0.75, 1.0, 1.5, 2.0)  # × eq. 23's speeds and ω


def _grid(duration: float | None, values: Iterable[float], make: Callable[[float], dict]) -> list[Scenario]:
    over = {} if duration is None else {"duration": float(duration)}
    return [
        paper_scenario(w, limits=lim, **over, **make(v))
        for v in values
        for w in STUDY_WEIGHTINGS
        for lim in STUDY_LIMITS
    ]


def payload_study(duration: float | None = None) -> list[Scenario]:
    """Payload at the end effector 0–5 kg × {inertia, torque} × {None, scale, qp}: 30 runs.

    Args:
        duration: Simulated time of each run [s] (default: the paper's 20 s).
    """
    return _grid(duration, PAYLOADS, lambda m: {"payload": m})


def torque_limits_study(duration: float | None = None) -> list[Scenario]:
    """Arm-joint torque limits 5–20 N·m × {inertia, torque} × {None, scale, qp}: 30 runs.

    The two arm joints get the limit, the wheels keep the URDF's 10 N·m (paper robot:
    ``tau_limits = (10, 10, L, L)``). The limits are the bounds of the hard mechanisms and
    ``L`` of the torque weighting (eq. 13). One limit for every joint would not change any
    weighting: ``L = c·I`` cancels out of the weighted pseudo-inverse. The inertia weighting
    without hard limits does not depend on the limits at all (only its torque ratio does).

    Args:
        duration: Simulated time of each run [s] (default: the paper's 20 s).
    """
    return _grid(duration, TORQUE_LIMITS, lambda lim: {"tau_limits": (*WHEEL_LIMITS, lim, lim)})


def speed_study(duration: float | None = None) -> list[Scenario]:
    """Trajectory speed 0.5–2× × {inertia, torque} × {None, scale, qp}: 30 runs.

    The factor multiplies the end effector's and the platform's forward speeds and the
    sinusoid's angular frequency of eq. 23 together: the same path, traversed faster.

    Args:
        duration: Simulated time of each run [s] (default: the paper's 20 s).
    """
    base = PaperTrajectory()

    def make(k: float) -> dict:
        return {
            "ee_speed": base.ee_speed * k,
            "platform_speed": base.platform_speed * k,
            "ee_omega": base.ee_omega * k,
        }

    return _grid(duration, SPEED_FACTORS, make)


#: Built-in studies: name → function(duration) returning the list of scenarios.
STUDIES: dict[str, Callable[[float | None], list[Scenario]]] = {
    "payload": payload_study,
    "torque_limits": torque_limits_study,
    "speed": speed_study,
}


def _last_limit(cell: str) -> float:
    """The last joint's torque limit of a ``tau_limits`` table cell (JSON: a list or a number)."""
    v = json.loads(cell)
    return float(v[-1] if isinstance(v, list) else v) if v is not None else math.nan


#: Each study's x axis: label and the column (computed from the table) it plots against.
_STUDY_AXES: dict[str, tuple[str, Callable[[pd.DataFrame], Any]]] = {
    "payload": ("payload at the end effector [kg]", lambda t: t["payload"]),
    "torque_limits": (
        "torque limit of the arm joints [N·m] (wheels: 10)",
        lambda t: t["tau_limits"].map(_last_limit),
    ),
    "speed": ("trajectory speed (× eq. 23)", lambda t: t["ee_speed"] / PaperTrajectory.ee_speed),
}


def plot_study(table: pd.DataFrame, study: str, path: str | os.PathLike) -> Path:
    """The figure of a study: peak torque ratio, end-effector RMS error, settling time and the
    fraction of steps the hard limit acted, against the swept parameter, one line per
    weighting × limit mechanism; failed runs are crosses on the x axis.

    Written atomically (a temporary file, then renamed), with matplotlib's Agg backend.

    Args:
        table: The study's table (:func:`sweep`).
        study: A name of :data:`STUDIES` (it fixes the x axis).
        path: The PNG file to write.
    """
    if study not in _STUDY_AXES:
        raise ConfigError(f"unknown study {study!r}; valid choices: {', '.join(sorted(STUDIES))}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    xlabel, xof = _STUDY_AXES[study]
    t = table.assign(_x=xof(table))
    never = ~np.isfinite(t["settling_time"].to_numpy(dtype=float)) & (t["status"] == "ok").to_numpy()
    t.loc[never, "settling_time"] = t.loc[never, "duration"]  # never settled: drawn at the end of the run
    panels = (
        ("max_torque_ratio", "peak |τ| / τ_lim"),
        ("ee_rms_error", "end-effector RMS error [m]"),
        ("settling_time", "settling time (error < 1 cm for good) [s]\n(never: at the duration)"),
        ("limit_active_fraction", "fraction of steps the hard limit acted"),
    )
    colors = {"none": "C0", "scale": "C1", "qp": "C2"}
    styles = {"inertia": "-", "torque": "--"}
    fig, grid = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    axes = grid.ravel()
    for ax, (col, ylabel) in zip(axes, panels, strict=True):
        for (w, lim), g in t.groupby(["weighting", "limits"], sort=False):
            g = g.sort_values("_x")
            ok = g[g["status"] == "ok"]
            ax.plot(
                ok["_x"],
                ok[col],
                styles.get(w, ":"),
                marker="o",
                ms=4,
                color=colors.get(lim, "C3"),
                label=f"{w} / {lim}",
            )
            bad = g[g["status"] != "ok"]
            if len(bad):
                ax.plot(
                    bad["_x"],
                    np.zeros(len(bad)),
                    "x",
                    color=colors.get(lim, "C3"),
                    ms=9,
                    mew=2,
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                )
        vals = t.loc[t["status"] == "ok", col].to_numpy(dtype=float)
        vals = vals[np.isfinite(vals) & (vals > 0)]
        if vals.size and vals.max() / vals.min() > 30:
            ax.set_yscale("log")
        if col == "max_torque_ratio":
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    n_bad = int((t["status"] != "ok").sum())
    axes[0].legend(fontsize=8, title="weighting / limits", title_fontsize=8)
    dur = ", ".join(f"{d:g}" for d in sorted(t["duration"].unique()))
    fig.suptitle(f"study {study!r}: {len(t)} runs of {dur} s" + (f", {n_bad} failed (×)" if n_bad else ""))
    try:
        _atomic_write(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    finally:
        plt.close(fig)
    return path


def _dask_executor(address: str):
    """A ``concurrent.futures`` executor on the Dask scheduler at ``address``, and its client."""
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise MobmanError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from exc
    return client.get_executor(), client


def run_study(
    study: str,
    out_dir: str | os.PathLike,
    scheduler: str | None = None,
    workers: int | None = None,
    duration: float | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Run a built-in study into ``out_dir``: the runs, ``{study}.csv`` (and ``.parquet``) and
    the figure ``{study}.png``. Finished runs already in ``out_dir`` are not run again.

    Args:
        study: A name of :data:`STUDIES`: ``payload``, ``torque_limits`` or ``speed``.
        out_dir: Output folder (created if missing).
        scheduler: Address of a Dask scheduler (``tcp://host:port``); default: a local pool.
        workers: Local worker processes (default: all cores); not with ``scheduler``.
        duration: Simulated time of each run [s] (default: the paper's 20 s).
        progress: Show a progress bar over the runs.

    Returns:
        The study's table (:func:`sweep`).

    Raises:
        ConfigError: For an unknown study, or ``workers`` together with ``scheduler``.
        MobmanError: If the scheduler cannot be reached or ``out_dir`` cannot be written.
    """
    if study not in STUDIES:
        raise ConfigError(f"unknown study {study!r}; valid choices: {', '.join(sorted(STUDIES))}")
    if scheduler is not None and workers is not None:
        raise ConfigError(
            "workers sets the size of the local pool; with a Dask scheduler, size the cluster instead"
        )
    scenarios = STUDIES[study](duration)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MobmanError(f"cannot create the output folder {str(out)!r}: {exc.strerror or exc}") from exc
    executor, client = (None, None) if scheduler is None else _dask_executor(scheduler)
    try:
        table = sweep(scenarios, executor, out, progress, workers=workers, name=study)
    finally:
        if client is not None:
            client.close()
    plot_study(table, study, out / f"{study}.png")
    return table

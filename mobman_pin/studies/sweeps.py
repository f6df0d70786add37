"""Parameter studies at scale: many scenarios on any ``concurrent.futures`` executor.

:func:`sweep` runs a list of :class:`~mobman_pin.sim.scenario.Scenario` objects and returns one
table row per scenario, in input order: the scenario's parameters (flat names) and the run's
metrics. The runs go to any :class:`concurrent.futures.Executor` — by default a local process
pool over all cores (:func:`~mobman_pin.studies.executors.local_executor`, whose workers die with
their parent), or a Dask cluster through ``dask.distributed.Client(address).get_executor()``. Each
run is one call of the module-level (hence picklable) worker :func:`run_scenario`; a worker builds
its robot once (the registry caches it per process).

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

A script that calls :func:`sweep` with the default pool needs ``if __name__ == "__main__":``
(each worker imports the script again); without it, :func:`sweep` says so before starting.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
import warnings
from collections.abc import Iterable
from concurrent.futures import Executor, Future, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError, EngineNotice, MobmanError
from ..files import atomic_write
from ..model.robot import MobileManipulator
from ..progress import Progress
from ..sim.assembly import scenario_robot, torque_limits
from ..sim.engine import Engine, default_engine
from ..sim.prepare import prepare
from ..sim.result import SimulationResult
from ..sim.scenario import FLAT_FIELDS, Scenario
from ..sim.simulate import simulate
from ..validation import integer, parse_enum
from .executors import check_main_guard, cores, local_executor, stop_workers
from .metrics import METRIC_COLUMNS, result_metrics

if TYPE_CHECKING:  # pandas is imported when a table is built, not with the package
    import pandas as pd

__all__ = ["RunOutcome", "run_id", "run_scenario", "scenario_columns", "sweep"]

#: Columns after the metrics: the outcome of each run.
STATUS_COLUMNS: tuple[str, ...] = ("status", "error", "error_type", "resumed")
#: Flat parameters that hold a tuple (or a number or None): written as JSON text in the table.
_JSON_FIELDS: frozenset[str] = frozenset(("tau_limits", "initial_pose", "initial_arm", "ee_orientation"))
_RUNS = "runs"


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
    for name, value in scenario.to_dict().items():
        if name in _JSON_FIELDS:
            value = json.dumps(value)
        elif name == "limits" and value is None:
            value = "none"
        out[name] = value
    return out


def _limit_range(scenario: Scenario, robot: MobileManipulator | None) -> dict[str, float]:
    if robot is None:
        return {"tau_limit_min": math.nan, "tau_limit_max": math.nan}
    try:
        lim = torque_limits(scenario, robot)
    except MobmanError:
        return {"tau_limit_min": math.nan, "tau_limit_max": math.nan}
    return {"tau_limit_min": float(lim.min()), "tau_limit_max": float(lim.max())}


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
        engine: What ran it (:attr:`~mobman_pin.SimulationResult.engine`, with its note when it
            was not the compiled loop; ``""``: not run here).
    """

    run_id: str
    status: str
    metrics: dict[str, float] = field(default_factory=dict)
    error: str = ""
    error_type: str = ""
    remember: bool = False
    result: SimulationResult | None = None
    resumed: bool = False
    engine: str = ""


def _failure(rid: str, exc: BaseException, metrics: dict[str, float], remember: bool) -> RunOutcome:
    msg = str(exc) or repr(exc)
    return RunOutcome(rid, "error", metrics, msg, type(exc).__name__, remember)


def run_scenario(
    scenario: Scenario, keep_result: bool = False, engine: Engine | str | None = None
) -> RunOutcome:
    """Run one scenario and measure it: the worker function of :func:`sweep` (module-level, picklable).

    Never raises for a failing run: a :class:`MobmanError` (diverged, infeasible limits, a
    configuration that does not fit the robot) or any other exception becomes an outcome with
    ``status="error"``.

    Args:
        scenario: What to run.
        keep_result: Return the :class:`SimulationResult` too (the sweep saves it).
        engine: The simulation engine (:func:`mobman_pin.simulate`).

    Returns:
        The run's :class:`RunOutcome`.
    """
    rid = run_id(scenario)
    start = time.perf_counter()
    robot = None
    try:
        robot = scenario_robot(scenario)
        result = simulate(scenario, robot=robot, engine=engine)
        metrics = result_metrics(result, robot)
    except Exception as exc:
        # A MobmanError is the scenario's (remembered); anything else, a bug or a resource
        # problem, is reported but not remembered.
        partial = {**_limit_range(scenario, robot), "wall_time": time.perf_counter() - start}
        return _failure(rid, exc, partial, remember=isinstance(exc, MobmanError))
    how = result.engine + (f": {result.engine_note}" if result.engine_note else "")
    return RunOutcome(rid, "ok", metrics, result=result if keep_result else None, engine=how)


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
        atomic_write(path, lambda p: Path(p).write_text(text, encoding="utf-8"))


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
    atomic_write(written[0], lambda p: table.to_csv(p, index=False))
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return written
    written.append(out / f"{name}.parquet")
    atomic_write(written[1], lambda p: table.to_parquet(p, index=False, engine="pyarrow"))
    return written


# ----------------------------------------------------------------------------- the sweep
def sweep(
    scenarios: Iterable[Scenario],
    executor: Executor | None = None,
    out_dir: str | os.PathLike | None = None,
    progress: bool = False,
    *,
    workers: int | None = None,
    name: str = "sweep",
    retry_errors: bool = False,
    engine: Engine | str | None = None,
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
        engine: The simulation engine of every run (:func:`mobman_pin.simulate`): ``"fast"``
            (the default, or ``$MOBMAN_PIN_ENGINE``), ``"compiled"``, ``"vm"`` or
            ``"reference"``. Each worker compiles a robot's step at most once; the compiled
            library is shared through the user's cache folder.

    Returns:
        The table as a :class:`pandas.DataFrame`.

    Raises:
        ConfigError: If an item is not a :class:`Scenario`, ``workers`` is invalid, or the default
            pool is started from a script without ``if __name__ == "__main__":``.
        MobmanError: If ``out_dir`` cannot be written.
    """
    import pandas as pd

    if isinstance(scenarios, Scenario):
        raise ConfigError("sweep() takes an iterable of Scenario objects; for one scenario pass [scenario]")
    try:
        scenarios = list(scenarios)
    except TypeError:
        raise ConfigError(
            f"sweep() takes an iterable of Scenario objects, got {type(scenarios).__name__}"
        ) from None
    for i, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise ConfigError(
                "sweep() takes Scenario objects (see mobman_pin.paper_scenario); "
                f"item {i} is {type(s).__name__}"
            )
    if workers is not None:
        integer(workers, "workers", 1)
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise ConfigError(
            "executor must be a concurrent.futures.Executor (with submit(fn, *args)), e.g. "
            f"dask.distributed.Client(...).get_executor(); got {type(executor).__name__}"
        )
    engine = default_engine() if engine is None else parse_enum(Engine, engine, "engine")
    ids = [run_id(s) for s in scenarios]
    unique: dict[str, Scenario] = dict(zip(ids, scenarios, strict=True))
    runs: Path | None = None
    if out_dir is not None:
        runs = Path(out_dir) / _RUNS
        try:
            runs.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MobmanError(f"cannot create the sweep folder {str(runs)!r}: {exc.strerror or exc}") from exc

    bar = Progress(len(unique), name, "run", enabled=progress)
    outcomes: dict[str, RunOutcome] = {}
    if runs is not None:
        for rid, s in unique.items():
            found = _resume(s, rid, runs, retry_errors)
            if found is not None:
                outcomes[rid] = found
                bar.update(1)
    todo = {rid: s for rid, s in unique.items() if rid not in outcomes}
    own = executor is None and bool(todo)
    if own and engine is Engine.FAST:  # the new structures compiled on every core, before the workers start
        prepare(todo.values(), engine=engine, wait=True).close()
    if own:  # no more processes than runs
        check_main_guard()
        executor = local_executor(workers if workers is not None else min(cores(), len(todo)))
    pending: dict[Future, str] = {}
    failed = sum(o.status != "ok" for o in outcomes.values())
    clean = False
    try:
        keep = runs is not None
        for rid, s in todo.items():
            pending[executor.submit(run_scenario, s, keep, engine)] = rid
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
                bar.set_postfix(errors=failed)
        clean = True
    finally:
        bar.close()
        if own:
            if not clean:  # interrupted or failed: end the workers now, not when they finish a run
                stop_workers(executor)  # (the pool then fails its pending runs itself: none is cancelled)
            executor.shutdown(wait=True)
        elif not clean:
            for fut in pending:
                fut.cancel()

    _say_not_compiled(outcomes, engine)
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
    columns = ["run_id", *FLAT_FIELDS, *metric_columns, *STATUS_COLUMNS]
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


def _say_not_compiled(outcomes: dict[str, RunOutcome], engine: Engine) -> None:
    """One warning naming the runs of this sweep that ``engine="fast"`` did not run compiled."""
    if engine is not Engine.FAST:
        return
    slow = [f"{rid} ({o.engine})" for rid, o in outcomes.items() if o.engine and o.engine != "compiled"]
    if slow:
        ran = sum(bool(o.engine) for o in outcomes.values())
        warnings.warn(
            f"{len(slow)} of {ran} runs did not run compiled: {'; '.join(slow)}",
            EngineNotice,
            stacklevel=3,
        )

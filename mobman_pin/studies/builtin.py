"""The built-in parameter studies (``mobman-pin sweep STUDY``): payload, torque_limits, speed,
friction, robustness.

The first three compare the ``inertia`` and ``torque`` weightings with the limit mechanisms
``None``, ``"scale"`` and ``"qp"`` over five values of one parameter (30 runs) on the ideal
plant; ``friction`` runs the MuJoCo plant over six ground frictions, without limits, with ``qp``
and with ``qp`` plus traction limits (36 runs); ``robustness`` puts a plant that differs from the
model under the paper's controller, one with a disturbance observer and one that also finds the
joints' friction, on TIAGo and the paper robot (60 runs, :mod:`mobman_pin.studies.robustness`).
:func:`run_study` runs one into a folder, with its table and figure (docs/studies.md,
docs/robustness.md).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from ..control.trajectory import PaperTrajectory
from ..errors import ConfigError, MobmanError
from ..sim.engine import Engine
from ..sim.presets import paper_scenario
from ..sim.scenario import Scenario
from ..viz.figures import STUDY_PANELS, SURVIVAL, plot_study
from .executors import dask_executor
from .robustness import plot_robustness_study, robustness_case, robustness_study
from .sweeps import sweep

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "STUDIES",
    "Study",
    "friction_study",
    "payload_study",
    "run_study",
    "speed_study",
    "study_named",
    "torque_limits_study",
]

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


#: Ground friction coefficients of the friction study (MuJoCo plant).
GROUND_FRICTIONS: tuple[float, ...] = (0.3, 0.5, 0.8, 1.0, 1.5, 2.0)
#: The traction limit the friction study's traction runs use: this fraction of the ground's μ.
TRACTION_SHARE = 0.8


def friction_study(duration: float | None = None) -> list[Scenario]:
    """Ground friction μ 0.3–2 on the MuJoCo plant × {inertia, torque} × {no limits, qp, qp + traction
    limit 0.8 μ} (acceleration-resolved law): 36 runs. Where does each controller survive on a
    real floor, and what do the traction limits cost in tracking?

    Args:
        duration: Simulated time of each run [s] (default: the paper's 20 s).
    """
    over = {} if duration is None else {"duration": float(duration)}
    variants = ({"limits": None}, {"limits": "qp"}, {"limits": "qp", "traction": True})
    out = []
    for mu in GROUND_FRICTIONS:
        for w in STUDY_WEIGHTINGS:
            for v in variants:
                traction = {"traction_limit": TRACTION_SHARE * mu} if v.get("traction") else {}
                out.append(
                    paper_scenario(
                        w,
                        plant="mujoco",
                        ground_friction=mu,
                        control_law="acceleration",
                        limits=v["limits"],
                        **traction,
                        **over,
                    )
                )
    return out


def _last_limit(cell: str) -> float:
    """The last joint's torque limit of a ``tau_limits`` table cell (JSON: a list or a number)."""
    v = json.loads(cell)
    return float(v[-1] if isinstance(v, list) else v) if v is not None else math.nan


class Study(NamedTuple):
    """A built-in study: its scenarios, and the x axis of its figure.

    Attributes:
        scenarios: ``scenarios(duration)`` → the list of scenarios (duration [s] or None: 20 s).
        xlabel: Label of the swept parameter.
        x: The swept parameter of each row of the study's table.
    """

    scenarios: Callable[[float | None], list[Scenario]]
    xlabel: str
    x: Callable[[pd.DataFrame], Any]
    panels: tuple[tuple[str, str], ...] = STUDY_PANELS
    #: ``plot(table, path, title)`` instead of the line plot over ``x`` (e.g. categorical studies).
    plot: Callable[[pd.DataFrame, Path, str], Any] | None = None


#: Built-in studies by name.
STUDIES: dict[str, Study] = {
    "payload": Study(payload_study, "payload at the end effector [kg]", lambda t: t["payload"]),
    "torque_limits": Study(
        torque_limits_study,
        "torque limit of the arm joints [N·m] (wheels: 10)",
        lambda t: t["tau_limits"].map(_last_limit),
    ),
    "speed": Study(
        speed_study, "trajectory speed (× eq. 23)", lambda t: t["ee_speed"] / PaperTrajectory.ee_speed
    ),
    "friction": Study(
        friction_study,
        "ground friction μ (MuJoCo; traction runs limited to 0.8 μ)",
        lambda t: t["ground_friction"],
        (
            (SURVIVAL, "which runs finished (●) and which diverged or were infeasible (×)"),
            ("ee_rms_error", "end-effector RMS error [m]"),
            ("peak_friction_required", "peak friction used (MuJoCo's contact forces)"),
            ("max_torque_ratio", "peak |τ| / τ_lim"),
        ),
    ),
    "robustness": Study(
        robustness_study,
        "perturbation",
        lambda t: t.apply(robustness_case, axis=1),
        plot=plot_robustness_study,
    ),
}


def study_named(name: str) -> Study:
    """The built-in study ``name``; :class:`ConfigError` listing the valid names otherwise."""
    if name not in STUDIES:
        raise ConfigError(f"unknown study {name!r}; valid choices: {', '.join(sorted(STUDIES))}")
    return STUDIES[name]


def run_study(
    study: str,
    out_dir: str | os.PathLike,
    scheduler: str | None = None,
    workers: int | None = None,
    duration: float | None = None,
    progress: bool = True,
    engine: Engine | str | None = None,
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
        engine: The simulation engine (:func:`mobman_pin.simulate`).

    Returns:
        The study's table (:func:`sweep`).

    Raises:
        ConfigError: For an unknown study, or ``workers`` together with ``scheduler``.
        MobmanError: If the scheduler cannot be reached or ``out_dir`` cannot be written.
    """
    spec = study_named(study)
    if scheduler is not None and workers is not None:
        raise ConfigError(
            "workers sets the size of the local pool; with a Dask scheduler, size the cluster instead"
        )
    scenarios = spec.scenarios(duration)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MobmanError(f"cannot create the output folder {str(out)!r}: {exc.strerror or exc}") from exc
    executor, client = (None, None) if scheduler is None else dask_executor(scheduler)
    try:
        table = sweep(scenarios, executor, out, progress, workers=workers, name=study, engine=engine)
    finally:
        if client is not None:
            client.close()
    if spec.plot is not None:
        spec.plot(table, out, f"study {study!r}")
    else:
        plot_study(
            table,
            spec.x(table),
            spec.xlabel,
            out / f"{study}.png",
            title=f"study {study!r}",
            panels=spec.panels,
        )
    return table

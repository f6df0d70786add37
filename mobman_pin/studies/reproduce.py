"""The reproduction of the paper's Sec. 4: every weighting, the claims table, figures, animations.

The paper's three claims (Sec. 4):

(a) all tracking errors tend to zero;
(b) with the inertia-only weighting (eq. 8) the initial torques of joints 1 and 2 are about
    32 and 15 N·m (Fig. 10);
(c) with the inertia + torque-limit weighting (eq. 13) every torque stays under 10 N·m (Fig. 11).

:func:`reproduce` runs the paper scenario for each weighting (and control law, and limit
mechanism), measures what each claim is about, and writes the figures, a claims table
(Markdown and CSV), a metrics table and, optionally, the HTML animations. The runs are
:mod:`mobman_pin.studies.runs`, the claims :mod:`mobman_pin.studies.claims` (their names are
re-exported here).
"""

from __future__ import annotations

import csv
import io
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from .. import forked
from ..errors import InputError, SimulationError
from ..files import atomic_write
from ..sim.engine import Engine, default_engine
from ..sim.prepare import prepare
from ..sim.result import SimulationResult
from ..sim.result_codec import significant_bits
from ..sim.simulate import simulate
from ..validation import parse_enum
from ..version import __version__
from .claims import PAPER_DURATION, PAPER_INITIAL_TORQUES, claims_table, run_metrics
from .runs import (
    ANIMATED_TIAGO_RUNS,
    GROUND_RUNS,
    TIAGO_PRO_RUNS,
    TIAGO_TARGETS,
    Run,
    default_runs,
    run_folder,
)

__all__ = [
    "GROUND_RUNS",
    "PAPER_DURATION",
    "PAPER_INITIAL_TORQUES",
    "RESULT_PRECISION",
    "TIAGO_PRO_RUNS",
    "TIAGO_TARGETS",
    "Run",
    "claims_table",
    "default_runs",
    "reproduce",
    "run_folder",
    "run_metrics",
]

#: The bound within which the reproduction's ``result.npz`` keep each float column, relative to
#: its peak (:meth:`~mobman_pin.SimulationResult.save`): a nanometre of a metre-scale motion, a
#: nanonewton-metre of a newton-metre torque; the files are a quarter of lossless ones.
RESULT_PRECISION = 1e-9


def _write_atomic_text(path: Path, text: str) -> None:
    def write(tmp: str) -> None:
        Path(tmp).write_text(text, encoding="utf-8")

    atomic_write(path, write)


def _markdown(rows: list[dict[str, str]], columns: Sequence[str]) -> str:
    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(str(r[c]).replace("|", "\\|") for c in columns) + " |" for r in rows]
    return "\n".join(out) + "\n"


def _csv(rows: list[dict], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


class _RunWriter:
    """Writes a finished run's files (``result.npz``, its figures, its animation) in a child of
    the pool (:mod:`mobman_pin.forked`), while the next run goes on; what the children need
    (matplotlib, meshcat, each robot with its visuals) is loaded here once, before they fork."""

    def __init__(self, plots: bool, html: bool, precision: float | None) -> None:
        self.plots, self.html, self.precision = plots, html, precision
        self._visuals: dict[str, object] = {}  # robots with their visuals, by their source
        if plots:
            from ..viz import figures  # noqa: F401 - imported once, before the children fork
        if html:
            from ..viz import html as _html  # noqa: F401

    def job(self, res: SimulationResult, folder: Path, label: str) -> Callable[[Callable[..., None]], None]:
        robot = None
        if self.html and (res.scenario.robot.name == "paper" or label in ANIMATED_TIAGO_RUNS):
            key = res.robot_source.to_json() if res.robot_source is not None else ""
            if key not in self._visuals:
                self._visuals[key] = res.resolve_robot(visuals=True)
            robot = self._visuals[key]

        def write(send: Callable[..., None]) -> None:
            folder.mkdir(exist_ok=True)
            res.save(folder / "result.npz", precision=self.precision)
            if self.plots:
                from ..viz.figures import plot_result

                plot_result(res, folder, title=label)
            if robot is not None:
                from ..viz.html import animate_result

                animate_result(res, folder / "animation.html", robot=robot)

        return write


def reproduce(
    out_dir: str | os.PathLike,
    *,
    runs: Sequence[Run] | None = None,
    html: bool = True,
    plots: bool = True,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    engine: Engine | str | None = None,
    precision: float | None = RESULT_PRECISION,
) -> dict[str, dict[str, float]]:
    """Run the reproduction and write its files into ``out_dir``.

    Files: ``claims.md``, ``claims.csv``, ``metrics.csv``, ``torques_by_weighting.png``,
    ``torques_with_limits.png``, ``overview.png``, and per finished run a folder
    (:func:`run_folder`: ``inertia_eq17`` …) with ``result.npz``, its four figures
    (:data:`~mobman_pin.viz.figures.FIGURE_FILES`, with ``plots``) and ``animation.html``
    (with ``html``).

    Args:
        out_dir: Output folder (created if missing).
        runs: The runs (default: :func:`default_runs`).
        html: Write the HTML animations.
        plots: Write the PNG figures.
        progress: Show progress bars.
        log: Called with one line per finished run.
        engine: The simulation engine (:func:`mobman_pin.simulate`).
        precision: Each ``result.npz``'s float columns rounded within this bound relative to
            their peak (:meth:`~mobman_pin.SimulationResult.save`); None keeps every bit. The
            metrics and claims are measured before rounding.

    Returns:
        The metrics of each run, keyed by label (a run that diverged has ``status`` = error).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise InputError(f"cannot write into {str(out)!r}")
    if precision is not None:
        significant_bits(precision)  # a bad bound fails here, not in a writer
    runs = list(runs) if runs is not None else default_runs()
    ahead = prepare([run.scenario for run in runs], engine=engine, log=log)  # every core compiles, ahead
    pool = forked.pool()
    writer = _RunWriter(plots, html, precision)
    writes: list[forked.Task] = []
    results: dict[str, SimulationResult] = {}
    metrics: dict[str, dict[str, float]] = {}
    slow: list[str] = []  # the runs that did not run compiled, and why
    for run in runs:
        try:
            res = simulate(run.scenario, progress=progress, engine=engine)
        except SimulationError as exc:
            metrics[run.label] = {"status": f"error: {exc}"}
            if log:
                log(f"{run.scenario.label}: {exc}")
            continue
        results[run.label] = res
        if res.engine != "compiled":
            slow.append(f"{run.label} ({res.engine}{': ' + res.engine_note if res.engine_note else ''})")
        m = metrics[run.label] = run_metrics(res)
        writes.append(
            pool.submit(
                writer.job(res, out / run_folder(run.label), run.label), f"write {run.label}", 1, here=True
            )
        )
        if log:
            log(
                f"{run.scenario.label}: max |τ| {m['max_abs_tau']:.3g} N·m, "
                f"final ee error {m['ee_final_error']:.2e} m, "
                f"{res.wall_time:.1f} s"
            )
    if log:
        log(
            f"every run compiled ({len(results)} of {len(runs)} finished)"
            if not slow
            else f"{len(slow)} of {len(results)} runs did not run compiled: {'; '.join(slow)}"
        )
    failed = [f"{t.label}: {t.error}" for t in writes if pool.wait(t).error]
    ahead.close()
    if failed:
        raise SimulationError(f"writing a run's files failed: {'; '.join(failed)}")
    if plots:
        from ..viz.figures import plot_overview, plot_torque_comparison

        sel = {k: v for k, v in results.items() if k in ("inertia/eq17", "paper/eq17", "torque/eq17")}
        if sel:
            plot_torque_comparison(
                sel,
                out / "torques_by_weighting.png",
                zoom=0.15,
                title="Arm torques: inertia (Fig. 10) vs eq. 13 (Fig. 11); paper = inertia exactly",
            )
        sel = {
            k: v
            for k, v in results.items()
            if (k.count("/") == 2 and not k.startswith("tiago/")) or k == "inertia/acceleration"
        }
        if sel:
            plot_torque_comparison(
                sel,
                out / "torques_with_limits.png",
                zoom=0.3,
                title="Arm torques with hard limits (this package), first 0.3 s",
            )
        if "inertia/eq17" in results:
            sel = {
                k: results[k]
                for k in ("inertia/eq17", "paper/eq17", "torque/eq17", "inertia/acceleration/qp")
                if k in results
            }
            plot_overview(results["inertia/eq17"], sel, out / "overview.png")
    duration = runs[0].scenario.duration if runs else PAPER_DURATION
    rows = claims_table({k: v for k, v in metrics.items() if "status" not in v}, duration)
    rows += [
        {"claim": f"run {label}", "paper": "—", "measured": v["status"], "verdict": "run stopped"}
        for label, v in metrics.items()
        if "status" in v
    ]
    cols = ("claim", "paper", "measured", "verdict")
    used = default_engine() if engine is None else parse_enum(Engine, engine, "engine")
    heading = (
        "# The paper's claims against what mobman_pin measures\n\n"
        f"Runs of {duration:g} s (the paper: {PAPER_DURATION:g} s) on the `{used.value}` engine, "
        f"mobman_pin {__version__}, {time.strftime('%Y-%m-%d %H:%M')}. `docs/reproduction.md` "
        "discusses each claim.\n\n"
    )
    _write_atomic_text(out / "claims.md", heading + _markdown(rows, cols))
    _write_atomic_text(out / "claims.csv", _csv(rows, cols))
    keys = sorted({k for m in metrics.values() for k in m})
    table = [{"run": label, **m} for label, m in metrics.items()]
    _write_atomic_text(out / "metrics.csv", _csv(table, ["run", *keys]))
    return metrics

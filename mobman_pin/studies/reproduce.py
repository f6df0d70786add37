"""The reproduction of the paper's Sec. 4: every weighting, the claims table, figures, animations.

The paper's three claims (Sec. 4):

(a) all tracking errors tend to zero;
(b) with the inertia-only weighting (eq. 8) the initial torques of joints 1 and 2 are about
    32 and 15 N·m (Fig. 10);
(c) with the inertia + torque-limit weighting (eq. 13) every torque stays under 10 N·m (Fig. 11).

:func:`reproduce` runs the paper scenario for each weighting (and control law, and limit
mechanism), measures what each claim is about, and writes the figures, a claims table
(Markdown and CSV), a metrics table and, optionally, the HTML animations.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.redundancy import WEIGHTINGS
from ..errors import InputError, SimulationError
from ..files import atomic_write
from ..sim.engine import Engine, default_engine
from ..sim.presets import paper_scenario, tiago_pro_scenario, tiago_scenario
from ..sim.result import SimulationResult
from ..sim.scenario import Scenario
from ..sim.simulate import simulate
from ..validation import parse_enum
from ..version import __version__

__all__ = [
    "GROUND_RUNS",
    "TIAGO_PRO_RUNS",
    "TIAGO_TARGETS",
    "Run",
    "claims_table",
    "default_runs",
    "reproduce",
    "run_folder",
    "run_metrics",
]

#: Claim (b) of the paper: initial torques of joints 1 and 2 with the inertia weighting [N·m].
PAPER_INITIAL_TORQUES = (32.0, 15.0)


@dataclass(frozen=True)
class Run:
    """One run of the reproduction: a label and its scenario."""

    label: str
    scenario: Scenario


#: TIAGo's hand targets that the joint ranges and self-collision limits must hold against:
#: label → overrides of tiago_scenario (section "Every limit" of docs/reproduction.md).
TIAGO_TARGETS: dict[str, dict] = {
    "out_of_reach": {"ee_amplitude": 2.0},  # ±2 m sideways: the arm cannot follow
    "inside_torso": {"ee_x0": 0.05, "ee_y0": 0.0},  # the hand asked into the torso
}

#: The TIAGo runs that get an animation (18 MB each with the meshes).
ANIMATED_TIAGO_RUNS = ("tiago/inertia", "tiago_pro/inertia/qp")

#: TIAGo Pro's sideways runs (docs/tiago_pro.md): label → overrides of ``tiago_pro_scenario("inertia")``.
TIAGO_PRO_RUNS: dict[str, dict] = {
    "tiago_pro/inertia/qp": {"limits": "qp"},
    "tiago_pro/inertia/qp+traction0.1": {"limits": "qp", "traction_limit": 0.1},
    "tiago_pro/inertia/qp/mujoco": {"limits": "qp", "plant": "mujoco"},
}

#: The runs of the section "On real ground": label → overrides of the inertia/eq17 scenario.
GROUND_RUNS: dict[str, dict] = {
    "ground/ideal-qp-traction0.8": {"limits": "qp", "traction_limit": 0.8},
    "ground/mujoco-mu100": {"plant": "mujoco", "ground_friction": 100.0},
    "ground/mujoco-mu1": {"plant": "mujoco", "ground_friction": 1.0},
    "ground/mujoco-mu1-qp": {"plant": "mujoco", "ground_friction": 1.0, "limits": "qp"},
    "ground/mujoco-mu1-qp-traction0.8": {
        "plant": "mujoco",
        "ground_friction": 1.0,
        "limits": "qp",
        "traction_limit": 0.8,
    },
    # finite-width tyres that scrub, on the paper's bare wheels (0.0002 kg·m²): a wheel that
    # leaves the ground for a millisecond spins up, and the traction limit relaxes
    "ground/mujoco-mu1-qp-traction0.8-cylinder": {
        "plant": "mujoco",
        "ground_friction": 1.0,
        "limits": "qp",
        "traction_limit": 0.8,
        "mujoco_tyre": "cylinder",
    },
    # the same wheels with their drive's inertia in both models (about a 26:1 gearbox on a
    # 1.34e-5 kg·m² rotor: 1.34e-5 × 26² ≈ 0.009): docs/reproduction.md, "Every limit"
    "ground/mujoco-mu1-qp-traction0.8-cylinder-drive": {
        "plant": "mujoco",
        "ground_friction": 1.0,
        "limits": "qp",
        "traction_limit": 0.8,
        "mujoco_tyre": "cylinder",
        "wheel_armature": 0.01,
    },
}


def mujoco_available() -> bool:
    """Whether the MuJoCo plant can run here (the ``mujoco`` extra is installed)."""
    import importlib.util

    return importlib.util.find_spec("mujoco") is not None


def default_runs(
    duration: float | None = None,
    limits: Sequence[str] = ("scale", "qp"),
    ground: bool = True,
    tiago: bool = True,
    tiago_pro: bool = True,
) -> list[Run]:
    """The runs of the reproduction: each weighting with eq. 17 and with the acceleration-resolved
    law, then the hard-limit mechanisms with the acceleration-resolved law, then (``tiago``)
    TIAGo's 3D scenario for each weighting without and with ``qp`` limits
    (:func:`~mobman_pin.sim.presets.tiago_scenario`), then (``ground``) the runs "on real ground"
    (:data:`GROUND_RUNS`; the MuJoCo ones only where MuJoCo is installed), then (``tiago_pro``)
    TIAGo Pro driving sideways (:data:`TIAGO_PRO_RUNS`)."""
    over = {} if duration is None else {"duration": duration}
    runs = [Run(f"{w}/eq17", paper_scenario(w, control_law="eq17", **over)) for w in WEIGHTINGS]
    runs += [
        Run(f"{w}/acceleration", paper_scenario(w, control_law="acceleration", **over)) for w in WEIGHTINGS
    ]
    for mech in limits:
        for w in ("inertia", "torque"):
            runs.append(
                Run(
                    f"{w}/acceleration/{mech}",
                    paper_scenario(w, control_law="acceleration", limits=mech, **over),
                )
            )
    if tiago:
        for w in WEIGHTINGS:
            runs.append(Run(f"tiago/{w}", tiago_scenario(w, **over)))
            runs.append(Run(f"tiago/{w}/qp", tiago_scenario(w, limits="qp", **over)))
        for label, kw in TIAGO_TARGETS.items():
            runs.append(
                Run(f"tiago/inertia/qp/{label}", tiago_scenario("inertia", limits="qp", **kw, **over))
            )
    if ground:
        has_mujoco = mujoco_available()
        for label, kw in GROUND_RUNS.items():
            if kw.get("plant") != "mujoco" or has_mujoco:
                runs.append(Run(label, paper_scenario("inertia", **kw, **over)))
    if tiago_pro:
        for label, kw in TIAGO_PRO_RUNS.items():
            if kw.get("plant") != "mujoco" or mujoco_available():
                runs.append(Run(label, tiago_pro_scenario("inertia", **kw, **over)))
    return runs


def run_folder(label: str) -> str:
    """The folder of a run: its label with ``/`` as ``_`` (``inertia/eq17`` → ``inertia_eq17``)."""
    return label.replace("/", "_").replace(" ", "_")


def _first_time(t: np.ndarray, mask: np.ndarray) -> float:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else math.nan


def run_metrics(res: SimulationResult) -> dict[str, float]:
    """What the claims are about, measured on one run.

    Returns peak torques per joint and when they occur, the initial torques, the settling
    time (end-effector error below 1 cm for good), final errors, and the first time after 1 s
    at which any torque exceeds twice its limit (a late burst: the instability of
    minimum-torque-norm schemes, Hollerbach & Suh 1987).
    """
    m = res.metrics()
    ratio = res.torque_ratio
    peak_k = np.abs(res.tau).argmax(axis=0)
    h = res.tau.shape[1]
    out: dict[str, float] = {}
    for k in range(h):
        out[f"tau0_{k}"] = float(res.tau[0, k])
        out[f"peak_{k}"] = float(np.abs(res.tau[peak_k[k], k]))
        out[f"peak_time_{k}"] = float(res.t[peak_k[k]])
    late = res.t > 1.0
    out["late_burst_time"] = _first_time(res.t[late], ratio[late].max(axis=1) > 2.0)
    out["late_peak_ratio"] = float(ratio[late].max()) if np.any(late) else math.nan
    out["late_peak_time"] = float(res.t[late][ratio[late].max(axis=1).argmax()]) if np.any(late) else math.nan
    ee = np.linalg.norm(res.ee_error, axis=1)
    tail = res.t >= res.t[-1] - 2.0
    out["ee_max_error_last_2s"] = float(ee[tail].max())
    out["platform_travel"] = float(np.linalg.norm(res.q[-1, :2] - res.q[0, :2]))
    out["max_heading_error"] = float(np.abs(res.heading_error).max())
    d = res.diagnostics
    if "slip" in d:  # a plant that can slip
        out["max_slip"] = float(np.abs(d["slip"]).max())
        out["lift_off_fraction"] = float(np.mean(d["lift_off"].max(axis=1)))
        out["max_tilt_deg"] = float(np.degrees(d["tilt"].max()))
    out.update(m)
    return out


#: The paper's simulated time [s] (Sec. 4): claim (a) is about where the errors go over it.
PAPER_DURATION = 20.0


def claims_table(
    metrics: dict[str, dict[str, float]], duration: float = PAPER_DURATION
) -> list[dict[str, str]]:
    """Rows ``claim, paper, measured, verdict`` from the metrics of the runs (keyed by label).

    Args:
        metrics: :func:`run_metrics` of each run, by label.
        duration: The runs' simulated time [s]; shorter than the paper's 20 s, a claim (a) that
            does not hold says that the run was cut short instead of judging it.
    """
    rows = []
    short = duration < PAPER_DURATION - 1e-9
    eq17 = {k: v for k, v in metrics.items() if k.endswith("/eq17")}

    def fmt(x, unit=""):
        return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}{unit}"

    # (a)
    for label, m in eq17.items():
        ok = (
            m["ee_final_error"] < 1e-3
            and m["platform_final_error"] < 1e-2
            and math.isnan(m["late_burst_time"])
        )
        rows.append(
            {
                "claim": f"(a) tracking errors tend to zero — {label}",
                "paper": "all errors → 0 (Figs. 8-9)",
                "measured": (
                    f"final ‖e_ee‖ = {fmt(m['ee_final_error'], ' m')}, final ‖e_P‖ = "
                    f"{fmt(m['platform_final_error'], ' m')}, settling (1 cm) {fmt(m['settling_time'], ' s')}"
                ),
                "verdict": "holds"
                if ok
                else (
                    f"not judged: the run is {duration:g} s, the paper's {PAPER_DURATION:g} s"
                    if short
                    else "does not hold"
                ),
            }
        )
    # (b)
    if "inertia/eq17" in metrics:
        m = metrics["inertia/eq17"]
        t1, t2 = abs(m["tau0_2"]), abs(m["tau0_3"])
        near = abs(t1 - 32) <= 0.15 * 32 and abs(t2 - 15) <= 0.15 * 15
        rows.append(
            {
                "claim": "(b) inertia weighting: initial torques of joints 1, 2",
                "paper": "≈ 32 and 15 N·m (Fig. 10)",
                "measured": (
                    f"|τ₁(0)| = {t1:.3g}, |τ₂(0)| = {t2:.3g} N·m; peaks {m['peak_2']:.3g} N·m at "
                    f"{m['peak_time_2']:.3g} s and {m['peak_3']:.3g} N·m at {m['peak_time_3']:.3g} s"
                ),
                "verdict": "holds approximately (with the gains of the paper scenario)"
                if near
                else "does not hold",
            }
        )
    # (c)
    for label in ("paper/eq17", "torque/eq17", "paper/acceleration", "torque/acceleration"):
        if label in metrics:
            m = metrics[label]
            ok = m["max_torque_ratio"] <= 1.0
            burst = (
                ""
                if math.isnan(m["late_burst_time"])
                else (
                    f"; late burst from {m['late_burst_time']:.3g} s, "
                    f"peak {m['late_peak_ratio']:.3g}× the limit "
                    f"at {m['late_peak_time']:.3g} s"
                )
            )
            rows.append(
                {
                    "claim": f"(c) every |τ| ≤ 10 N·m — {label}",
                    "paper": "all torques < 10 N·m (Fig. 11)",
                    "measured": (
                        f"max |τ| = {m['max_abs_tau']:.3g} N·m "
                        f"({m['max_torque_ratio']:.3g}× the limit){burst}"
                    ),
                    "verdict": "holds" if ok else "does not hold",
                }
            )
    rows += _tiago_rows(metrics)
    rows += _tiago_pro_rows(metrics)
    rows += _ground_rows(metrics, fmt)
    for label, m in metrics.items():
        if label.count("/") == 2 and not label.startswith("tiago/"):
            rows.append(
                {
                    "claim": f"(c) every |τ| ≤ 10 N·m — {label} (hard limits, this package)",
                    "paper": "—",
                    "measured": (
                        f"max |τ|/τ_lim = {m['max_torque_ratio']:.6g}; "
                        f"limit active {100 * m['limit_active_fraction']:.3g}% of steps; "
                        f"ee RMS error {m['ee_rms_error']:.3g} m; settling {fmt(m['settling_time'], ' s')}"
                    ),
                    "verdict": "holds" if m["max_torque_ratio"] <= 1 + 1e-9 else "does not hold",
                }
            )
    return rows


def _tiago_rows(metrics: dict[str, dict[str, float]]) -> list[dict[str, str]]:
    """The rows of "TIAGo in 3D": does the hand follow its 3D path, within TIAGo's torque limits?"""
    rows = []
    for label, m in metrics.items():
        if not label.startswith("tiago/"):
            continue
        target = label.rsplit("/", 1)[-1] in TIAGO_TARGETS
        ok = m["ee_max_error_last_2s"] < 5e-3
        held = (
            m["max_position_violation"] <= 1e-3
            and m["peak_velocity_ratio"] <= 1.0
            and m["max_torque_ratio"] <= 1.0 + 1e-9
            and m["min_self_distance"] > 0.0
        )
        limits = (
            f"; joint-range excess {m['max_position_violation']:.3g} rad, peak velocity "
            f"{m['peak_velocity_ratio']:.3g}× its limit, closest arm–body distance "
            f"{m['min_self_distance'] * 1e3:.3g} mm, {m['relaxed_steps']:.0f} steps relaxed"
        )
        if target:
            verdict = "every limit holds" if held else "a limit is broken"
        else:
            verdict = ("tracks (< 5 mm)" if ok else "does not track") + (
                "; every limit holds" if held else "; a limit is broken"
            )
        rows.append(
            {
                "claim": f"TIAGo in 3D — {label.removeprefix('tiago/')} (this package)",
                "paper": "—",
                "measured": (
                    f"ee RMS {m['ee_rms_error'] * 1e3:.3g} mm, max ‖e_ee‖ over the last 2 s "
                    f"{m['ee_max_error_last_2s'] * 1e3:.2g} mm, max |τ|/τ_lim {m['max_torque_ratio']:.3g}, "
                    f"limit active {100 * m['limit_active_fraction']:.3g}% of steps{limits}"
                ),
                "verdict": verdict,
            }
        )
    return rows


def _tiago_pro_rows(metrics: dict[str, dict[str, float]]) -> list[dict[str, str]]:
    """The rows of "TIAGo Pro, sideways" (issue 21): 0.9 m sideways or more, the heading within
    0.01 rad, the hand within 5 mm (1 cm on MuJoCo) over the last second, every limit held."""
    rows = []
    for label, m in metrics.items():
        if not label.startswith("tiago_pro/"):
            continue
        bound = 1e-2 if label.endswith("mujoco") else 5e-3
        held = m["max_position_violation"] <= 1e-3 and m["max_torque_ratio"] <= 1.0 + 1e-9
        ok = (
            m["platform_travel"] >= 0.9
            and m["max_heading_error"] <= 0.01
            and m["ee_max_error_last_1s"] < bound
        )
        rows.append(
            {
                "claim": f"TIAGo Pro sideways — {label.removeprefix('tiago_pro/')} (this package)",
                "paper": "—",
                "measured": (
                    f"base {m['platform_travel']:.3g} m sideways, heading within "
                    f"{m['max_heading_error']:.2g} rad, max ‖e_ee‖ over the last 1 s "
                    f"{m['ee_max_error_last_1s'] * 1e3:.2g} mm, max |τ|/τ_lim {m['max_torque_ratio']:.3g}, "
                    f"joint-range excess {m['max_position_violation']:.2g} rad"
                ),
                "verdict": ("tracks" if ok else "does not track")
                + ("; every limit holds" if held else "; a limit is broken"),
            }
        )
    return rows


def _ground_rows(metrics: dict[str, dict[str, float]], fmt) -> list[dict[str, str]]:
    """The rows of "On real ground": what the paper's controller asks of the floor, and what happens
    on MuJoCo's floor without and with traction limits."""
    rows = []
    if "inertia/eq17" in metrics:
        m = metrics["inertia/eq17"]
        rows.append(
            {
                "claim": "on real ground — the friction the paper's controller needs (inertia/eq17)",
                "paper": "— (wheels never slip)",
                "measured": f"peak ‖F_t‖/F_n = {m['peak_friction_required']:.3g} over the wheels",
                "verdict": "more than a floor gives (μ ≈ 0.6–1)"
                if m["peak_friction_required"] > 1
                else "a floor with μ ≤ 1 suffices",
            }
        )
    for label, m in metrics.items():
        if not label.startswith("ground/"):
            continue
        slip = (
            ""
            if "max_slip" not in m
            else (
                f"; max slip {m['max_slip']:.3g} m/s, a wheel off the ground "
                f"{100 * m['lift_off_fraction']:.3g}% of steps, tilt ≤ {m['max_tilt_deg']:.2g}°"
            )
        )
        ok = m["ee_max_error_last_2s"] < 0.01
        rows.append(
            {
                "claim": f"on real ground — {label.removeprefix('ground/')} (inertia/eq17)",
                "paper": "—",
                "measured": (
                    f"ee RMS {m['ee_rms_error']:.4g} m, max ‖e_ee‖ over the last 2 s "
                    f"{m['ee_max_error_last_2s']:.2g} m, "
                    f"peak friction used {fmt(m['peak_friction_required'])}"
                    + (" (∞: a wheel left the ground)" if math.isinf(m["peak_friction_required"]) else "")
                    + ", max |τ|/τ_lim "
                    f"{m['max_torque_ratio']:.3g}{slip}"
                ),
                "verdict": "tracks (< 1 cm over the last 2 s)" if ok else "does not track",
            }
        )
    return rows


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


def reproduce(
    out_dir: str | os.PathLike,
    *,
    runs: Sequence[Run] | None = None,
    html: bool = True,
    plots: bool = True,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    engine: Engine | str | None = None,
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

    Returns:
        The metrics of each run, keyed by label (a run that diverged has ``status`` = error).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise InputError(f"cannot write into {str(out)!r}")
    runs = list(runs) if runs is not None else default_runs()
    visuals: dict[str, object] = {}  # robots with their visuals, loaded once for all the animations
    results: dict[str, SimulationResult] = {}
    metrics: dict[str, dict[str, float]] = {}
    for run in runs:
        try:
            res = simulate(run.scenario, progress=progress, engine=engine)
        except SimulationError as exc:
            metrics[run.label] = {"status": f"error: {exc}"}
            if log:
                log(f"{run.scenario.label}: {exc}")
            continue
        results[run.label] = res
        folder = out / run_folder(run.label)
        folder.mkdir(exist_ok=True)
        m = run_metrics(res)
        metrics[run.label] = m
        res.save(folder / "result.npz")
        if plots:
            from ..viz.figures import plot_result

            plot_result(res, folder, title=run.label)
        if html and (not run.label.startswith("tiago") or run.label in ANIMATED_TIAGO_RUNS):
            from ..viz.html import animate_result

            key = res.robot_source.to_json() if res.robot_source is not None else ""
            if key not in visuals:
                visuals[key] = res.resolve_robot(visuals=True)
            animate_result(res, folder / "animation.html", robot=visuals[key])
        if log:
            log(
                f"{run.scenario.label}: max |τ| {m['max_abs_tau']:.3g} N·m, "
                f"final ee error {m['ee_final_error']:.2e} m, "
                f"{res.wall_time:.1f} s"
            )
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

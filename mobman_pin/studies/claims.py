"""The paper's claims against what a run measures (:mod:`mobman_pin.studies.reproduce`): the
metrics each claim is about (:func:`run_metrics`) and the claims table (:func:`claims_table`),
with the rows this package adds (TIAGo in 3D, TIAGo Pro sideways, on real ground)."""

from __future__ import annotations

import math

import numpy as np

from ..control.self_collision import ACTIVATION_DISTANCE
from ..control.waypoints import Waypoints
from ..sim.result import SimulationResult
from .runs import TIAGO_TARGETS

__all__ = ["PAPER_DURATION", "PAPER_INITIAL_TORQUES", "claims_table", "run_metrics"]

#: Claim (b) of the paper: initial torques of joints 1 and 2 with the inertia weighting [N·m].
PAPER_INITIAL_TORQUES = (32.0, 15.0)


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
    out.update(_world_metrics(res))
    d = res.diagnostics
    if "slip" in d:  # a plant that can slip
        out["max_slip"] = float(np.abs(d["slip"]).max())
        out["lift_off_fraction"] = float(np.mean(d["lift_off"].max(axis=1)))
        out["max_tilt_deg"] = float(np.degrees(d["tilt"].max()))
    out.update(m)
    return out


#: The paper's simulated time [s] (Sec. 4): claim (a) is about where the errors go over it.
PAPER_DURATION = 20.0


def _world_metrics(res: SimulationResult) -> dict[str, float]:
    """A run among obstacles: the hand's largest error while it holds a waypoint (equal
    consecutive waypoints), its largest error from 2 s after the world-collision rows last acted,
    the robot's contacts with the obstacles on MuJoCo, and the margin kept."""
    out: dict[str, float] = {}
    ee = np.linalg.norm(res.ee_error, axis=1)
    w = res.scenario.trajectory
    if isinstance(w, Waypoints):
        holds = [
            k
            for k in range(w.t.size - 1)
            if np.array_equal(w.hand[k], w.hand[k + 1]) and w.t[k + 1] <= res.t[-1]
        ]  # (the holds the run reached)
        errs = [ee[(res.t >= w.t[k]) & (res.t <= w.t[k + 1])].max() for k in holds]
        out["hold_error"] = float(max(errs)) if errs else math.nan
    if res.scenario.world.obstacles:
        margin = res.scenario.limits.collision_margin
        out["collision_margin"] = margin
        near = np.flatnonzero(res.world_distance < margin + ACTIVATION_DISTANCE)
        if near.size:
            after = res.t >= res.t[near[-1]] + 2.0
            out["return_error"] = float(ee[after].max()) if after.any() else math.nan
        if "world_contacts" in res.diagnostics:
            out["world_contacts"] = float(np.max(res.diagnostics["world_contacts"]))
    return out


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
    rows += _world_rows(metrics)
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


def _world_rows(metrics: dict[str, dict[str, float]]) -> list[dict[str, str]]:
    """The rows of "A world to work in" (docs/world.md): the hand at its waypoints or back on its
    path, the obstacles kept at ``collision_margin`` (1 mm of tolerance), no contact, every
    other limit held."""
    rows = []
    for label, m in metrics.items():
        if not label.startswith("world/") or "min_world_distance" not in m:
            continue
        kept = m["min_world_distance"] >= m["collision_margin"] - 1e-3
        held = (
            m["max_position_violation"] <= 1e-3
            and m["peak_velocity_ratio"] <= 1.0
            and m["max_torque_ratio"] <= 1.0 + 1e-9
            and not m["min_self_distance"] <= 0.0
            and m.get("world_contacts", 0.0) == 0.0
        )
        if "hold_error" in m:
            ok = m["hold_error"] < 1e-3
            task = f"hand within {m['hold_error'] * 1e3:.2g} mm of each held waypoint"
        else:
            back = m.get("return_error", math.nan)
            ok = back < 1e-3
            task = f"hand within {back * 1e3:.2g} mm of its path from 2 s after the obstacle"
        contacts = f", {m['world_contacts']:.0f} contacts with the obstacles" if "world_contacts" in m else ""
        rows.append(
            {
                "claim": f"A world — {label.removeprefix('world/')} (this package)",
                "paper": "—",
                "measured": (
                    f"{task}; closest robot–obstacle distance {m['min_world_distance'] * 1e3:.3g} mm "
                    f"(margin {m['collision_margin'] * 1e3:.3g} mm){contacts}; max |τ|/τ_lim "
                    f"{m['max_torque_ratio']:.3g}, peak velocity {m['peak_velocity_ratio']:.3g}× its limit, "
                    f"{m['relaxed_steps']:.0f} steps relaxed"
                ),
                "verdict": ("meets its task" if ok else "misses its task")
                + ("; keeps the margin" if kept else "; inside the margin")
                + ("; every other limit holds" if held else "; a limit is broken"),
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
